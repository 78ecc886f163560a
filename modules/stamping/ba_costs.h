#pragma once
// Ceres cost functors shared by the stamping methods (internal to modules/stamping).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace touchdown::stamping {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

// Normalised-coordinate reprojection of landmark X in camera (q, p) = world_from_cam.
struct Reprojection {
  Eigen::Vector2d xy;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* p, const T* X, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Vec3<T> d(X[0] - p[0], X[1] - p[1], X[2] - p[2]);
    const Vec3<T> c = qwc.conjugate() * d;
    // Never fail an evaluation (Ceres gives up at a failing initial point): a
    // point that crosses behind the camera gets a large, smooth residual.
    const T z = c.z() > T(1e-3) ? c.z() : T(1e-3);
    r[0] = (c.x() / z - T(xy.x())) * T(inv_sigma);
    r[1] = (c.y() / z - T(xy.y())) * T(inv_sigma);
    return true;
  }
};

// GPS/INS body position: p + R_wc t_cb = measured.
struct PositionPrior {
  Eigen::Vector3d meas, t_cb;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* p, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Vec3<T> b = Vec3<T>(p[0], p[1], p[2]) + qwc * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (b[i] - T(meas[i])) * T(inv_sigma);
    return true;
  }
};

// GPS/INS attitude: R_wc R_cb = measured world_from_body.
struct AttitudePrior {
  Eigen::Quaterniond meas_inv, q_cb;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    Eigen::Quaternion<T> e = meas_inv.cast<T>() * qwc * q_cb.cast<T>();
    const T s = e.w() < T(0) ? T(-2) : T(2);
    r[0] = s * e.x() * T(inv_sigma);
    r[1] = s * e.y() * T(inv_sigma);
    r[2] = s * e.z() * T(inv_sigma);
    return true;
  }
};

}  // namespace touchdown::stamping
