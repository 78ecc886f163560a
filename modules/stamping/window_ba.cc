#include "modules/stamping/window_ba.h"

#include <utility>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <glog/logging.h>

#include "modules/common/stats.h"
#include "modules/stamping/ba_costs.h"
#include "modules/stamping/marginal_prior.h"

namespace touchdown::stamping {
namespace {

// Agreeing IMU pairs that must follow a disagreement before the IMU is used again.
constexpr int kImuProbationPairs = 5;
// Frames back the IMU's rotation is also checked over (2 s at 2.5 frames/s).
constexpr size_t kImuCheckFrames = 5;

// An anchor held at its final pose.
struct PosePrior {
  Eigen::Quaterniond q0_inv;
  Eigen::Vector3d p0;
  double inv_p, inv_r;
  template <typename T>
  bool operator()(const T* q, const T* p, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Eigen::Quaternion<T> e = q0_inv.cast<T>() * qwc;
    const T s = e.w() < T(0) ? T(-2) : T(2);
    for (int i = 0; i < 3; ++i) r[i] = (p[i] - T(p0[i])) * T(inv_p);
    r[3] = s * e.x() * T(inv_r);
    r[4] = s * e.y() * T(inv_r);
    r[5] = s * e.z() * T(inv_r);
    return true;
  }
};

// Body displacement between two frames, as the GPS/INS velocities
// integrate it: (p_b + R_b t_cb) - (p_a + R_a t_cb) = d.
struct DisplacementPrior {
  Eigen::Vector3d d, t_cb;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* qb, const T* pb, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Ra(qa), Rb(qb);
    const Vec3<T> ba = Vec3<T>(pa[0], pa[1], pa[2]) + Ra * t_cb.cast<T>();
    const Vec3<T> bb = Vec3<T>(pb[0], pb[1], pb[2]) + Rb * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (bb[i] - ba[i] - T(d[i])) * T(inv_sigma);
    return true;
  }
};

// The GPS/INS priors with the camera-to-GPS/INS time offset td as a state:
// a frame stamped t was taken at t - td, where the GPS/INS reads (to first
// order in td) position meas - td v and attitude meas Exp(-td w), w the body rate.
struct TimedPositionPrior {
  Eigen::Vector3d meas, t_cb, v;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* p, const T* td, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Vec3<T> b = Vec3<T>(p[0], p[1], p[2]) + qwc * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (b[i] - T(meas[i]) + td[0] * T(v[i])) * T(inv_sigma);
    return true;
  }
};

// The position priors with the GPS bias b: p + R t_cb + b = meas (- td v).
struct BiasedPositionPrior {
  Eigen::Vector3d meas, t_cb;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* p, const T* b, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Vec3<T> c = Vec3<T>(p[0], p[1], p[2]) + qwc * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (c[i] + b[i] - T(meas[i])) * T(inv_sigma);
    return true;
  }
};
struct TimedBiasedPositionPrior {
  Eigen::Vector3d meas, t_cb, v;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* p, const T* td, const T* b, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    const Vec3<T> c = Vec3<T>(p[0], p[1], p[2]) + qwc * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (c[i] + b[i] - T(meas[i]) + td[0] * T(v[i])) * T(inv_sigma);
    return true;
  }
};
// The Gauss-Markov process between consecutive frames' biases: b_b = a b_a + w.
struct BiasProcess {
  double a, inv_sigma;
  template <typename T>
  bool operator()(const T* ba, const T* bb, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = (bb[i] - T(a) * ba[i]) * T(inv_sigma);
    return true;
  }
};
// The bias's steady state, on the first frame.
struct BiasPrior {
  double inv_sigma;
  template <typename T>
  bool operator()(const T* b, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = b[i] * T(inv_sigma);
    return true;
  }
};

// The GPS/INS attitude without the INS attitude bias b (body axes): R = meas Exp(-b).
Eigen::Quaterniond Unbiased(const Eigen::Quaterniond& meas, const double* b) {
  const Eigen::Vector3d v(-b[0], -b[1], -b[2]);
  return v.norm() > 0 ? Eigen::Quaterniond(meas * Eigen::AngleAxisd(v.norm(), v.normalized())) : meas;
}

// The attitude prior at the frame time moved by td (meas Exp(-td w), w the
// body rate) when td is given, with the INS attitude bias b (body axes: the
// unit reads R Exp(b)) when b is given.
struct BiasedAttitudePrior {
  Eigen::Quaterniond meas_inv, q_cb;
  Eigen::Vector3d w;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* td, const T* b, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qwc(q);
    // Exp(td w) and Exp(b), to second order (a few milliradians each).
    const Vec3<T> h = w.cast<T>() * ((td ? td[0] : T(0)) * T(0.5));
    const Eigen::Quaternion<T> shift(T(1) - T(0.5) * h.squaredNorm(), h.x(), h.y(), h.z());
    const Vec3<T> hb = b ? Vec3<T>(b[0] * T(0.5), b[1] * T(0.5), b[2] * T(0.5)) : Vec3<T>::Zero();
    const Eigen::Quaternion<T> drift(T(1) - T(0.5) * hb.squaredNorm(), hb.x(), hb.y(), hb.z());
    Eigen::Quaternion<T> e = shift * meas_inv.cast<T>() * qwc * q_cb.cast<T>() * drift;
    const T s = e.w() < T(0) ? T(-2) : T(2);
    r[0] = s * e.x() * T(inv_sigma);
    r[1] = s * e.y() * T(inv_sigma);
    r[2] = s * e.z() * T(inv_sigma);
    return true;
  }
};
struct TimedAttitudePrior {
  BiasedAttitudePrior f;
  template <typename T>
  bool operator()(const T* q, const T* td, T* r) const {
    return f(q, td, static_cast<const T*>(nullptr), r);
  }
};
struct UntimedBiasedAttitudePrior {
  BiasedAttitudePrior f;
  template <typename T>
  bool operator()(const T* q, const T* b, T* r) const {
    return f(q, static_cast<const T*>(nullptr), b, r);
  }
};

// DisplacementPrior over [ta - td, tb - td]: d - td (v_b - v_a).
struct TimedDisplacementPrior {
  Eigen::Vector3d d, dv, t_cb;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* qb, const T* pb, const T* td, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Ra(qa), Rb(qb);
    const Vec3<T> ba = Vec3<T>(pa[0], pa[1], pa[2]) + Ra * t_cb.cast<T>();
    const Vec3<T> bb = Vec3<T>(pb[0], pb[1], pb[2]) + Rb * t_cb.cast<T>();
    for (int i = 0; i < 3; ++i) r[i] = (bb[i] - ba[i] - T(d[i]) + td[0] * T(dv[i])) * T(inv_sigma);
    return true;
  }
};

// With the GPS/INS velocity bias bv a state (the velocities read v + bv):
// the displacement they integrate to is d - bv dt, the velocity v + bv.
struct BiasedDisplacementPrior {
  Eigen::Vector3d d, dv, t_cb;
  double dt, inv_sigma;
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* qb, const T* pb, const T* td, const T* bv, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Ra(qa), Rb(qb);
    const Vec3<T> ba = Vec3<T>(pa[0], pa[1], pa[2]) + Ra * t_cb.cast<T>();
    const Vec3<T> bb = Vec3<T>(pb[0], pb[1], pb[2]) + Rb * t_cb.cast<T>();
    const T shift = td ? td[0] : T(0);
    for (int i = 0; i < 3; ++i) r[i] = (bb[i] - ba[i] - T(d[i]) + shift * T(dv[i]) + bv[i] * T(dt)) * T(inv_sigma);
    return true;
  }
};
struct UntimedBiasedDisplacementPrior {
  BiasedDisplacementPrior f;
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* qb, const T* pb, const T* bv, T* r) const {
    return f(qa, pa, qb, pb, static_cast<const T*>(nullptr), bv, r);
  }
};
struct BiasedVelocityPrior {
  Eigen::Vector3d meas;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* v, const T* bv, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = (v[i] + bv[i] - T(meas[i])) * T(inv_sigma);
    return true;
  }
};

struct OffsetPrior {
  double mean, inv_sigma;
  template <typename T>
  bool operator()(const T* td, T* r) const {
    r[0] = (td[0] - T(mean)) * T(inv_sigma);
    return true;
  }
};

// The preintegrated IMU between two frames (Forster et al. 2017, eq. 45),
// on the camera states (the body pose is R_wc R_cb, p + R_wc t_cb), the
// velocities and frame a's biases, whitened by the preintegration's
// covariance; the bias change from the linearisation point enters to first
// order (eq. 44). With the time offset td a state, the span [ta - td, tb - td]
// moves with it from the one integrated (td0), to first order in
// D = td - td0 (the span D earlier): dR' = Exp(w_a D) dR Exp(-w_b D), dv' = dv + D ddv,
// dp' = dp + D ddp (w, f the bias-corrected gyro and accelerometer at the
// span's ends; ddv = f_a - dR f_b + w_a x dv, ddp = f_a dt - dv + w_a x dp).
struct ImuFactor {
  Eigen::Quaterniond dR_inv, q_cb;
  Eigen::Vector3d dv, dp, bg0, ba0, t_cb;
  Eigen::Matrix3d JRg, Jvg, Jva, Jpg, Jpa;
  double dt;
  Eigen::Matrix<double, 9, 9> sqrt_info;
  double td0 = 0;
  Eigen::Vector3d wa = Eigen::Vector3d::Zero(), wb = Eigen::Vector3d::Zero();
  Eigen::Vector3d ddv = Eigen::Vector3d::Zero(), ddp = Eigen::Vector3d::Zero();

  template <typename T>
  static Eigen::Quaternion<T> SmallExp(const Vec3<T>& w) {  // to second order
    const Vec3<T> h = w * T(0.5);
    return Eigen::Quaternion<T>(T(1) - T(0.5) * h.squaredNorm(), h.x(), h.y(), h.z());
  }
  template <typename T>
  bool Evaluate(const T* qa, const T* pa, const T* va, const T* bga, const T* baa, const T* qb, const T* pb, const T* vb, const T* td,
                T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Qa(qa), Qb(qb);
    const Eigen::Quaternion<T> Ra = Qa * q_cb.cast<T>(), Rb = Qb * q_cb.cast<T>();
    const Vec3<T> pa_b = Vec3<T>(pa[0], pa[1], pa[2]) + Qa * t_cb.cast<T>();
    const Vec3<T> pb_b = Vec3<T>(pb[0], pb[1], pb[2]) + Qb * t_cb.cast<T>();
    const Vec3<T> Va(va[0], va[1], va[2]), Vb(vb[0], vb[1], vb[2]);
    const Vec3<T> dbg = Vec3<T>(bga[0], bga[1], bga[2]) - bg0.cast<T>();
    const Vec3<T> dba = Vec3<T>(baa[0], baa[1], baa[2]) - ba0.cast<T>();
    const T D = td ? td[0] - T(td0) : T(0);
    // (Exp(w_a D) dR Exp(-w_b D) Exp(JRg dbg))^-1 Ra^-1 Rb.
    const Eigen::Quaternion<T> corr = SmallExp<T>(JRg.cast<T>() * dbg);
    const Eigen::Quaternion<T> e = corr.conjugate() * SmallExp<T>(wb.cast<T>() * D) * dR_inv.cast<T>() *
                                   SmallExp<T>(wa.cast<T>() * (-D)) * Ra.conjugate() * Rb;
    const T s = e.w() < T(0) ? T(-2) : T(2);
    Eigen::Matrix<T, 9, 1> res;
    res[0] = s * e.x();
    res[1] = s * e.y();
    res[2] = s * e.z();
    const Vec3<T> g(T(0), T(0), T(-kGravity));
    const Eigen::Quaternion<T> Ra_inv = Ra.conjugate();
    res.template segment<3>(3) =
        Ra_inv * (Vb - Va - g * T(dt)) - (dv.cast<T>() + ddv.cast<T>() * D + Jvg.cast<T>() * dbg + Jva.cast<T>() * dba);
    res.template tail<3>() = Ra_inv * (pb_b - pa_b - Va * T(dt) - g * T(0.5 * dt * dt)) -
                             (dp.cast<T>() + ddp.cast<T>() * D + Jpg.cast<T>() * dbg + Jpa.cast<T>() * dba);
    Eigen::Map<Eigen::Matrix<T, 9, 1>> out(r);
    out = sqrt_info.cast<T>() * res;
    return true;
  }
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* va, const T* bga, const T* baa, const T* qb, const T* pb, const T* vb, T* r) const {
    return Evaluate<T>(qa, pa, va, bga, baa, qb, pb, vb, nullptr, r);
  }
};
struct TimedImuFactor {
  ImuFactor f;
  template <typename T>
  bool operator()(const T* qa, const T* pa, const T* va, const T* bga, const T* baa, const T* qb, const T* pb, const T* vb, const T* td,
                  T* r) const {
    return f.Evaluate<T>(qa, pa, va, bga, baa, qb, pb, vb, td, r);
  }
};

// The IMU biases' random walk between consecutive frames (gyro, accelerometer).
struct ImuBiasWalk {
  double inv_g, inv_a;
  template <typename T>
  bool operator()(const T* bga, const T* baa, const T* bgb, const T* bab, T* r) const {
    for (int i = 0; i < 3; ++i) {
      r[i] = (bgb[i] - bga[i]) * T(inv_g);
      r[3 + i] = (bab[i] - baa[i]) * T(inv_a);
    }
    return true;
  }
};

// The turn-on biases' prior (zero mean), on the oldest frame until a marginal prior carries it.
struct ImuBiasPrior {
  double inv_g, inv_a;
  template <typename T>
  bool operator()(const T* bg, const T* ba, T* r) const {
    for (int i = 0; i < 3; ++i) {
      r[i] = bg[i] * T(inv_g);
      r[3 + i] = ba[i] * T(inv_a);
    }
    return true;
  }
};

// The GPS/INS velocity on a frame's velocity state.
struct VelocityPrior {
  Eigen::Vector3d meas;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* v, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = (v[i] - T(meas[i])) * T(inv_sigma);
    return true;
  }
};

// White acceleration / angular acceleration over three consecutive frames.
struct SmoothMotion {
  double dt1, dt2, inv_pos, inv_rot;
  template <typename T>
  bool operator()(const T* q1, const T* p1, const T* q2, const T* p2, const T* q3, const T* p3, T* r) const {
    const double mid = 0.5 * (dt1 + dt2);
    for (int i = 0; i < 3; ++i) {
      const T a = ((p3[i] - p2[i]) / T(dt2) - (p2[i] - p1[i]) / T(dt1)) / T(mid);
      r[i] = a * T(std::sqrt(mid) * inv_pos);
    }
    const Eigen::Map<const Eigen::Quaternion<T>> a(q1), b(q2), c(q3);
    auto omega = [](const Eigen::Quaternion<T>& x, const Eigen::Quaternion<T>& y, double dt) {
      Eigen::Quaternion<T> d = x.conjugate() * y;
      const T s = d.w() < T(0) ? T(-2) : T(2);
      return Vec3<T>(s * d.x() / T(dt), s * d.y() / T(dt), s * d.z() / T(dt));
    };
    const Vec3<T> w1 = omega(a, b, dt1), w2 = omega(b, c, dt2);
    for (int i = 0; i < 3; ++i) r[3 + i] = (w2[i] - w1[i]) / T(mid) * T(std::sqrt(mid) * inv_rot);
    return true;
  }
};

}  // namespace

Status WindowImuOptions::Validate() const {
  TD_RETURN_IF_ERROR(noise.Validate());
  for (const auto& [name, v] : {std::pair<const char*, double>{"gyro_bias_walk", gyro_bias_walk}, {"accel_bias_walk", accel_bias_walk},
                                 {"gyro_bias_sigma", gyro_bias_sigma}, {"accel_bias_sigma", accel_bias_sigma}}) {
    if (!(v > 0 && v <= 10)) return Status::Error(std::string("window.imu.") + name + " must be in (0, 10]" + Got(v));
  }
  if (!(max_gap_s > 0 && max_gap_s <= 1)) return Status::Error("window.imu.max_gap_s must be in (0, 1]" + Got(max_gap_s));
  if (!(max_disagreement_sigmas >= 1 && max_disagreement_sigmas <= 1000)) {
    return Status::Error("window.imu.max_disagreement_sigmas must be in [1, 1000]" + Got(max_disagreement_sigmas));
  }
  return Status::Ok();
}

Status WindowOptions::Validate() const {
  if (window_frames < 3 || window_frames > 200) return Status::Error("window.window_frames must be in [3, 200]" + Got(window_frames));
  if (fixed_frames < 1 || fixed_frames > 20) return Status::Error("window.fixed_frames must be in [1, 20]" + Got(fixed_frames));
  for (const auto& [name, v] : {std::pair<const char*, double>{"pixel_sigma", pixel_sigma}, {"huber_sigmas", huber_sigmas},
                                 {"gps_outlier_m", gps_outlier_m}, {"gps_position_sigma_m", gps_position_sigma_m},
                                 {"gps_attitude_sigma_rad", gps_attitude_sigma_rad}, {"gps_window_s", gps_window_s},
                                 {"accel_sigma", accel_sigma}, {"angular_accel_sigma", angular_accel_sigma},
                                 {"anchor_position_sigma_m", anchor_position_sigma_m},
                                 {"anchor_rotation_sigma_rad", anchor_rotation_sigma_rad}}) {
    if (!(v > 0 && std::isfinite(v))) return Status::Error(std::string("window.") + name + " must be > 0 and finite" + Got(v));
  }
  if (!(gps_velocity_sigma_mps >= 0 && gps_velocity_sigma_mps <= 100)) {
    return Status::Error("window.gps_velocity_sigma_mps must be in [0, 100] (0 = velocities unused)" + Got(gps_velocity_sigma_mps));
  }
  TD_RETURN_IF_ERROR(InRange("window.gps_window_s", gps_window_s, 0, 10));
  TD_RETURN_IF_ERROR(InRange("window.gps_position_sigma_m", gps_position_sigma_m, 0, 1000));
  TD_RETURN_IF_ERROR(InRange("window.gps_attitude_sigma_rad", gps_attitude_sigma_rad, 0, 1));
  if (!(min_parallax_deg > 0 && min_parallax_deg < 45)) return Status::Error("window.min_parallax_deg must be in (0, 45)" + Got(min_parallax_deg));
  if (max_iterations < 1 || max_iterations > 100) return Status::Error("window.max_iterations must be in [1, 100]" + Got(max_iterations));
  if (max_landmarks < 10) return Status::Error("window.max_landmarks must be >= 10" + Got(max_landmarks));
  if (!(max_time_offset_s > 0 && max_time_offset_s <= 10)) {
    return Status::Error("window.max_time_offset_s must be in (0, 10]" + Got(max_time_offset_s));
  }
  if (!(std::abs(time_offset_prior_s) < max_time_offset_s)) {
    return Status::Error("window.time_offset_prior_s must lie within +-window.max_time_offset_s" + Got(time_offset_prior_s));
  }
  if (!(gps_bias_sigma_m >= 0 && gps_bias_sigma_m <= 100)) {
    return Status::Error("window.gps_bias_sigma_m must be in [0, 100] (0 = no bias state)" + Got(gps_bias_sigma_m));
  }
  if (!(gps_bias_tau_s >= 1 && gps_bias_tau_s <= 1e5)) return Status::Error("window.gps_bias_tau_s must be in [1, 1e5]" + Got(gps_bias_tau_s));
  if (!(gps_attitude_walk_rad_per_sqrt_s >= 0 && gps_attitude_walk_rad_per_sqrt_s <= 0.1)) {
    return Status::Error("window.gps_attitude_walk_rad_per_sqrt_s must be in [0, 0.1] (0 = no attitude bias state)" +
                         Got(gps_attitude_walk_rad_per_sqrt_s));
  }
  if (!(gps_attitude_bias_sigma_rad > 0 && gps_attitude_bias_sigma_rad <= 0.5)) {
    return Status::Error("window.gps_attitude_bias_sigma_rad must be in (0, 0.5]" + Got(gps_attitude_bias_sigma_rad));
  }
  if (!(gps_velocity_bias_sigma_mps >= 0 && gps_velocity_bias_sigma_mps <= 10)) {
    return Status::Error("window.gps_velocity_bias_sigma_mps must be in [0, 10] (0 = no velocity bias state)" +
                         Got(gps_velocity_bias_sigma_mps));
  }
  if (!(time_offset_sigma_s > 0 && time_offset_sigma_s <= 1)) {
    return Status::Error("window.time_offset_sigma_s must be in (0, 1]" + Got(time_offset_sigma_s));
  }
  if (chain.enabled) TD_RETURN_IF_ERROR(chain.Validate());
  if (imu.enabled) TD_RETURN_IF_ERROR(imu.Validate());
  return Status::Ok();
}

WindowStamper::WindowStamper(const WindowOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                             const LocalFrame& frame)
    : o_(options),
      camera_(camera),
      cam_from_body_(cam_from_body),
      gps_(frame),
      huber_(std::make_unique<ceres::HuberLoss>(options.huber_sigmas)),
      chain_(options.chain, camera.fx(), cam_from_body) {
  offset_[0] = options.time_offset_prior_s;
}

WindowStamper::~WindowStamper() = default;

Rigid3d WindowStamper::Pose(const FrameState& f) {
  const Eigen::Quaterniond q(f.q[3], f.q[0], f.q[1], f.q[2]);
  return Rigid3d(q.normalized().toRotationMatrix(), Eigen::Vector3d(f.p[0], f.p[1], f.p[2]));
}

std::optional<TimeOffsetEstimate> WindowStamper::time_offset() const {
  if (!o_.estimate_time_offset) return std::nullopt;
  return TimeOffsetEstimate{offset_[0], offset_held_ ? NAN : offset_sigma_, offset_held_};
}

std::optional<Eigen::Vector3d> WindowStamper::gps_bias() const {
  if (!estimating_bias() || frames_.empty()) return std::nullopt;
  return Eigen::Vector3d(frames_.back().bias[0], frames_.back().bias[1], frames_.back().bias[2]);
}

std::optional<Eigen::Vector3d> WindowStamper::gps_attitude_bias() const {
  if (!estimating_abias()) return std::nullopt;
  return frames_.empty() ? last_abias_ : Eigen::Vector3d(frames_.back().abias[0], frames_.back().abias[1], frames_.back().abias[2]);
}

std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> WindowStamper::imu_bias() const {
  if (!using_imu_) return std::nullopt;
  return std::make_pair(last_bg_, last_ba_);
}

Status WindowStamper::AddImu(const ImuSample& s) {
  const double t = s.timestamp.seconds();
  auto reject = [&](const std::string& why) {
    ++imu_counters_.rejected;
    return Status::Error("IMU sample at " + std::to_string(t) + " s rejected: " + why);
  };
  if (!std::isfinite(t) || !s.gyro_radps.allFinite() || !s.accel_mps2.allFinite()) return reject("a field is not finite");
  if (!imu_samples_.empty() && !(t > imu_samples_.back().timestamp.seconds())) {
    return reject("not after the previous sample (" + std::to_string(imu_samples_.back().timestamp.seconds()) + " s)");
  }
  // Beyond any unit's full scale (2000 deg/s, 20 g): a corrupt sample.
  if (s.gyro_radps.norm() > 35) return reject("angular rate " + std::to_string(s.gyro_radps.norm()) + " rad/s is beyond 35 rad/s");
  if (s.accel_mps2.norm() > 200) return reject("specific force " + std::to_string(s.accel_mps2.norm()) + " m/s^2 is beyond 200 m/s^2");
  if (!o_.imu.enabled) return Status::Ok();
  imu_samples_.push_back(s);
  ++imu_counters_.accepted;
  if (!using_imu_) {
    // The window carries the IMU states from now on: the frames already in
    // it start at their GPS/INS velocity and zero biases.
    using_imu_ = true;
    for (FrameState& f : frames_) Eigen::Map<Eigen::Vector3d>(f.v) = f.gps_v;
  }
  // Bounded like the GPS/INS history (amortised: erased in halves).
  if (imu_samples_.size() > 8192) {
    const auto keep = std::lower_bound(imu_samples_.begin(), imu_samples_.end(), t - kGpsHistoryHorizonS,
                                       [](const ImuSample& a, double x) { return a.timestamp.seconds() < x; });
    if (keep - imu_samples_.begin() > static_cast<std::ptrdiff_t>(imu_samples_.size() / 2)) imu_samples_.erase(imu_samples_.begin(), keep);
  }
  return Status::Ok();
}

void WindowStamper::LinkImu(const FrameState& a, FrameState* b, double long_t0) {
  b->imu.reset();
  const double td = o_.estimate_time_offset ? offset_[0] : 0;
  const double t0 = a.t - td, t1 = b->t - td;
  // The samples over [t0, t1], with the last one at or before t0.
  const auto by_time = [](const ImuSample& x, double y) { return x.timestamp.seconds() < y; };
  auto lo = std::lower_bound(imu_samples_.begin(), imu_samples_.end(), t0, by_time);
  if (lo != imu_samples_.begin() && (lo == imu_samples_.end() || lo->timestamp.seconds() > t0)) --lo;
  const auto hi = std::lower_bound(lo, imu_samples_.end(), t1, by_time);
  const std::vector<ImuSample> span(lo, hi);
  const Eigen::Vector3d bg(a.bg[0], a.bg[1], a.bg[2]), ba(a.ba[0], a.ba[1], a.ba[2]);
  auto pre = std::make_shared<ImuPreintegration>(o_.imu.noise, bg, ba);
  const Status st = pre->IntegrateBetween(span, t0, t1, o_.imu.max_gap_s);
  if (!st.ok()) {
    b->imu_note = "IMU gap (GPS/INS only): " + st.message();
    return;
  }
  // Checked against the GPS/INS: its attitude change between the span's
  // ends (the samples interpolated there: a frame's prior is their mean over
  // +-gps_window_s, which lags a quick roll into a turn by a degree) and its
  // velocity change.
  const auto gps_a = gps_.WorldFromBodyAt(t0), gps_b = gps_.WorldFromBodyAt(t1);
  if (a.has_gps && b->has_gps && gps_a && gps_b) {
    const Eigen::Matrix3d dR_gps = gps_a->R.transpose() * gps_b->R;
    const double rot = LogSO3(pre->dR(bg).transpose() * dR_gps).norm();
    const double rot_max = o_.imu.max_disagreement_sigmas * std::sqrt(2.0) * o_.gps_attitude_sigma_rad + 0.1 * M_PI / 180;
    const Eigen::Vector3d dv_imu = a.gps_q * pre->dv(bg, ba) + Eigen::Vector3d(0, 0, -kGravity) * pre->dt();
    const double vel = (dv_imu - (b->gps_v - a.gps_v)).norm();
    const double vel_max = o_.imu.max_disagreement_sigmas * std::sqrt(2.0) * o_.gps_velocity_sigma_mps + 0.2;
    if (rot > rot_max || vel > vel_max) {
      b->imu_note = "IMU disagrees with GPS/INS (GPS/INS only): rotation " + std::to_string(rot * 180 / M_PI) + " deg, velocity " +
                    std::to_string(vel) + " m/s over " + std::to_string(pre->dt()) + " s";
      b->imu_disagreed = true;
      return;
    }
  }
  // And over a longer span (from long_t0, a few frames back): a clock that
  // slipped agrees now and then over one frame interval, but the rotation it
  // gets wrong grows with the span while the GPS/INS noise does not.
  if (std::isfinite(long_t0) && long_t0 < a.t) {
    const double l0 = long_t0 - td;
    auto llo = std::lower_bound(imu_samples_.begin(), imu_samples_.end(), l0, by_time);
    if (llo != imu_samples_.begin() && (llo == imu_samples_.end() || llo->timestamp.seconds() > l0)) --llo;
    ImuPreintegration whole(o_.imu.noise, bg, ba);
    const auto gps_l = gps_.WorldFromBodyAt(l0);
    if (gps_l && gps_b && whole.IntegrateBetween(std::vector<ImuSample>(llo, hi), l0, t1, o_.imu.max_gap_s).ok()) {
      const double rot = LogSO3(whole.dR(bg).transpose() * gps_l->R.transpose() * gps_b->R).norm();
      const double rot_max = o_.imu.max_disagreement_sigmas * std::sqrt(2.0) * o_.gps_attitude_sigma_rad + 0.1 * M_PI / 180 +
                             o_.imu.gyro_bias_sigma * whole.dt();
      if (rot > rot_max) {
        b->imu_note = "IMU disagrees with GPS/INS (GPS/INS only): rotation " + std::to_string(rot * 180 / M_PI) + " deg over " +
                      std::to_string(whole.dt()) + " s";
        b->imu_disagreed = true;
        return;
      }
    }
  }
  // The bias-corrected rate and specific force at the span's ends (how it moves with the time offset).
  const ImuSample& first = span.front();
  const ImuSample& last = span.back();
  b->imu_wa = first.gyro_radps - bg;
  b->imu_fa = first.accel_mps2 - ba;
  b->imu_wb = last.gyro_radps - bg;
  b->imu_fb = last.accel_mps2 - ba;
  b->imu = std::move(pre);
  b->imu_from = a.index;
  b->imu_offset = td;
  b->imu_note.clear();
}

std::optional<Rigid3d> WindowStamper::Latest() const {
  if (frames_.empty() || !frames_.back().estimated) return std::nullopt;
  return Pose(frames_.back());
}

std::optional<Rigid3d> WindowStamper::PredictPose(double t) const {
  const FrameState *a = nullptr, *b = nullptr;
  for (const FrameState& f : frames_) {
    if (!f.estimated) continue;
    a = b;
    b = &f;
  }
  if (!a || !b) return std::nullopt;
  const double k = (t - b->t) / std::max(b->t - a->t, 1e-3);
  const Rigid3d pa = Pose(*a), pb = Pose(*b);
  const Eigen::Quaterniond qa(pa.R), qb(pb.R);
  const Eigen::AngleAxisd aa(qa.conjugate() * qb);
  const Eigen::Quaterniond q = qb * Eigen::Quaterniond(Eigen::AngleAxisd(aa.angle() * k, aa.axis()));
  return Rigid3d(q.normalized().toRotationMatrix(), pb.t + k * (pb.t - pa.t));
}

std::optional<Eigen::Vector2d> WindowStamper::PredictPixel(uint64_t track_id, const Rigid3d& pose) const {
  const auto it = landmarks_.find(track_id);
  if (it == landmarks_.end() || !it->second.initialised) return std::nullopt;
  const Eigen::Vector3d X(it->second.X[0], it->second.X[1], it->second.X[2]);
  return camera_.Project(pose.Inverse() * X);
}

std::vector<Eigen::Vector3d> WindowStamper::Landmarks() const {
  std::vector<Eigen::Vector3d> out;
  for (const auto& [id, l] : landmarks_)
    if (l.initialised) out.emplace_back(l.X[0], l.X[1], l.X[2]);
  return out;
}

// The frame's GPS/INS prior: a local linear fit of the body positions and the
// mean attitude of the samples within gps_window_s, sigma / sqrt(n).
void WindowStamper::GpsPrior(FrameState* f) const {
  const auto s = gps_.Between(f->t - o_.gps_window_s, f->t + o_.gps_window_s);
  f->has_gps = !s.empty();
  if (s.empty()) return;
  const double n = static_cast<double>(s.size());
  // Position: least squares p(tau) = a + b (tau - t), evaluated at t.
  double st = 0, stt = 0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero(), stp = Eigen::Vector3d::Zero();
  for (const auto& e : s) {
    const double d = e.t - f->t;
    st += d;
    stt += d * d;
    sp += e.world_from_body.t;
    stp += d * e.world_from_body.t;
  }
  const double det = n * stt - st * st;
  f->gps_p = det > 1e-12 ? Eigen::Vector3d((stt * sp - st * stp) / det) : Eigen::Vector3d(sp / n);
  f->gps_p_sigma = o_.gps_position_sigma_m / std::sqrt(n);
  // Attitude: sign-aligned quaternion mean.
  const Eigen::Quaterniond q0(s[s.size() / 2].world_from_body.R);
  Eigen::Vector4d acc = Eigen::Vector4d::Zero();
  for (const auto& e : s) {
    Eigen::Quaterniond q(e.world_from_body.R);
    if (q.coeffs().dot(q0.coeffs()) < 0) q.coeffs() *= -1;
    acc += q.coeffs();
  }
  f->gps_q = Eigen::Quaterniond(acc.normalized());
  f->gps_q_sigma = o_.gps_attitude_sigma_rad / std::sqrt(n);
  // Velocity: the samples' mean, else the position fit's slope. Body rate:
  // the least-squares slope of the attitudes' rotation vectors about the
  // middle sample's (body axes).
  Eigen::Vector3d vs = Eigen::Vector3d::Zero();
  int nv = 0;
  for (const auto& e : s)
    if (e.has_vel) vs += e.vel_enu, ++nv;
  f->gps_v = nv > 0 ? Eigen::Vector3d(vs / nv) : det > 1e-12 ? Eigen::Vector3d((n * stp - st * sp) / det) : Eigen::Vector3d::Zero();
  const double tm = st / n;
  const Eigen::Matrix3d R0t = s[s.size() / 2].world_from_body.R.transpose();
  Eigen::Vector3d sw = Eigen::Vector3d::Zero();
  double sdd = 0;
  for (const auto& e : s) {
    const Eigen::AngleAxisd a(R0t * e.world_from_body.R);
    const double d = e.t - f->t - tm;
    sw += d * a.angle() * a.axis();
    sdd += d * d;
  }
  f->gps_w = sdd > 1e-9 ? Eigen::Vector3d(sw / sdd) : Eigen::Vector3d::Zero();
  // The mean attitude is the samples' at their mean time t + tm (up to half a
  // sample interval off the frame, more at a stream's start or a gap's
  // edge): carried back to t along the rate, the linear fit's value at t,
  // with its variance sigma^2 (1/n + tm^2 / sum d^2).
  const Eigen::Vector3d back = -tm * f->gps_w;
  if (sdd > 1e-9) f->gps_q_sigma = o_.gps_attitude_sigma_rad * std::sqrt(1 / n + tm * tm / sdd);
  if (back.norm() > 0) f->gps_q = f->gps_q * Eigen::Quaterniond(Eigen::AngleAxisd(back.norm(), back.normalized()));
}

void WindowStamper::Triangulate() {
  // First and last observation of every track in the window.
  std::map<uint64_t, std::pair<const FrameState*, Eigen::Vector2d>> first, last;
  for (const FrameState& f : frames_) {
    if (!f.estimated) continue;
    for (const auto& [id, xy] : f.obs) {
      if (!first.count(id)) first[id] = {&f, xy};
      last[id] = {&f, xy};
    }
  }
  const double min_cos = std::cos(o_.min_parallax_deg * M_PI / 180);
  for (const auto& [id, a] : first) {
    Landmark& l = landmarks_[id];
    if (l.initialised) continue;
    const auto& b = last[id];
    if (a.first == b.first) continue;
    const Rigid3d pa = Pose(*a.first), pb = Pose(*b.first);
    const Eigen::Vector3d da = pa.R * a.second.homogeneous(), db = pb.R * b.second.homogeneous();
    if (da.normalized().dot(db.normalized()) > min_cos) continue;  // too little parallax yet
    // Midpoint of the closest approach of the two rays.
    const Eigen::Vector3d w = pa.t - pb.t;
    const double A = da.dot(da), B = da.dot(db), C = db.dot(db), D = da.dot(w), E = db.dot(w);
    const double den = A * C - B * B;
    if (den < 1e-12) continue;
    const double sa = (B * E - C * D) / den, sb = (A * E - B * D) / den;
    if (sa <= 0 || sb <= 0) continue;
    const Eigen::Vector3d X = 0.5 * (pa.t + sa * da + pb.t + sb * db);
    l.X[0] = X.x();
    l.X[1] = X.y();
    l.X[2] = X.z();
    l.initialised = true;
  }
}

void WindowStamper::BuildFactors(const std::vector<FrameState*>& active, std::vector<OwnedFactor>* out) {
  const double inv_px = camera_.fx() / o_.pixel_sigma;
  const Eigen::Quaterniond q_cb(cam_from_body_.R);
  // cam_from_body maps body to camera; world_from_body = world_from_cam * cam_from_body.
  const Eigen::Vector3d t_cb = cam_from_body_.t;
  auto add = [out](ceres::CostFunction* c, bool robust, std::vector<double*> blocks) {
    out->push_back({std::unique_ptr<ceres::CostFunction>(c), robust, std::move(blocks)});
  };
  // Each frame's body rate for the time offset: the central difference of its
  // neighbours' current rotations (the tracks tie those to a fraction of a
  // milliradian; the GPS/INS attitudes' own slope is ten times noisier,
  // enough to bias the offset towards zero). At the window's ends, the
  // GPS/INS rate: a one-sided difference is the rate half a frame off,
  // and at the newest frame, every solve, that biased the offset by 11 ms
  // in a lawnmower's turns.
  std::vector<Eigen::Vector3d> rate(active.size());
  if (o_.estimate_time_offset) {
    for (size_t i = 0; i < active.size(); ++i) {
      const FrameState* a = i > 0 ? active[i - 1] : active[i];
      const FrameState* b = i + 1 < active.size() ? active[i + 1] : active[i];
      if (a == active[i] || b == active[i] || !(b->t - a->t > 1e-3)) {
        rate[i] = active[i]->gps_w;
        continue;
      }
      const Eigen::AngleAxisd d(Pose(*a).R.transpose() * Pose(*b).R);  // camera axes
      rate[i] = cam_from_body_.R.transpose() * (d.angle() * d.axis() / (b->t - a->t));
    }
  }
  for (size_t i = 0; i < active.size(); ++i) {
    FrameState* f = active[i];
    if (f->fixed) {
      const Eigen::Quaterniond q0(f->anchor_q[3], f->anchor_q[0], f->anchor_q[1], f->anchor_q[2]);
      add(new ceres::AutoDiffCostFunction<PosePrior, 6, 4, 3>(new PosePrior{
              q0.conjugate(), Eigen::Vector3d(f->anchor_p[0], f->anchor_p[1], f->anchor_p[2]), 1 / o_.anchor_position_sigma_m,
              1 / o_.anchor_rotation_sigma_rad}),
          false, {f->q, f->p});
      continue;
    }
    if (!f->has_gps || f->gps_outlier) continue;
    if (estimating_bias() && o_.estimate_time_offset) {
      add(new ceres::AutoDiffCostFunction<TimedBiasedPositionPrior, 3, 4, 3, 1, 3>(
              new TimedBiasedPositionPrior{f->gps_p, t_cb, f->gps_v, 1 / f->gps_p_sigma}),
          false, {f->q, f->p, offset_, f->bias});
    } else if (estimating_bias()) {
      add(new ceres::AutoDiffCostFunction<BiasedPositionPrior, 3, 4, 3, 3>(new BiasedPositionPrior{f->gps_p, t_cb, 1 / f->gps_p_sigma}),
          false, {f->q, f->p, f->bias});
    } else if (o_.estimate_time_offset) {
      add(new ceres::AutoDiffCostFunction<TimedPositionPrior, 3, 4, 3, 1>(
              new TimedPositionPrior{f->gps_p, t_cb, f->gps_v, 1 / f->gps_p_sigma}),
          false, {f->q, f->p, offset_});
    } else {
      add(new ceres::AutoDiffCostFunction<PositionPrior, 3, 4, 3>(new PositionPrior{f->gps_p, t_cb, 1 / f->gps_p_sigma}), false,
          {f->q, f->p});
    }
    const Eigen::Quaterniond meas_inv = f->gps_q.conjugate();
    const double inv_q = 1 / f->gps_q_sigma;
    if (estimating_abias() && o_.estimate_time_offset) {
      add(new ceres::AutoDiffCostFunction<BiasedAttitudePrior, 3, 4, 1, 3>(new BiasedAttitudePrior{meas_inv, q_cb, rate[i], inv_q}),
          false, {f->q, offset_, f->abias});
    } else if (estimating_abias()) {
      add(new ceres::AutoDiffCostFunction<UntimedBiasedAttitudePrior, 3, 4, 3>(
              new UntimedBiasedAttitudePrior{{meas_inv, q_cb, Eigen::Vector3d::Zero(), inv_q}}),
          false, {f->q, f->abias});
    } else if (o_.estimate_time_offset) {
      add(new ceres::AutoDiffCostFunction<TimedAttitudePrior, 3, 4, 1>(new TimedAttitudePrior{{meas_inv, q_cb, rate[i], inv_q}}), false,
          {f->q, offset_});
    } else {
      add(new ceres::AutoDiffCostFunction<AttitudePrior, 3, 4>(new AttitudePrior{meas_inv, q_cb, inv_q}), false, {f->q});
    }
  }
  if (estimating_bias() && !active.empty()) {
    // The bias chained frame to frame; its steady state on the oldest frame
    // until a marginal prior carries what the frames before it said.
    if (!prior_) {
      add(new ceres::AutoDiffCostFunction<BiasPrior, 3, 3>(new BiasPrior{1 / o_.gps_bias_sigma_m}), false, {active.front()->bias});
    }
    for (size_t i = 1; i < active.size(); ++i) {
      const double dt = std::max(active[i]->t - active[i - 1]->t, 1e-3), a = std::exp(-dt / o_.gps_bias_tau_s);
      const double sigma = o_.gps_bias_sigma_m * std::sqrt(std::max(1 - a * a, 1e-12));
      add(new ceres::AutoDiffCostFunction<BiasProcess, 3, 3, 3>(new BiasProcess{a, 1 / sigma}), false,
          {active[i - 1]->bias, active[i]->bias});
    }
  }
  if (estimating_abias() && !active.empty()) {
    // The attitude bias walks frame to frame; the unit's alignment on the
    // oldest frame until a marginal prior carries what came before.
    if (!prior_) {
      add(new ceres::AutoDiffCostFunction<BiasPrior, 3, 3>(new BiasPrior{1 / o_.gps_attitude_bias_sigma_rad}), false,
          {active.front()->abias});
    }
    for (size_t i = 1; i < active.size(); ++i) {
      const double dt = std::max(active[i]->t - active[i - 1]->t, 1e-3);
      add(new ceres::AutoDiffCostFunction<BiasProcess, 3, 3, 3>(
              new BiasProcess{1, 1 / (o_.gps_attitude_walk_rad_per_sqrt_s * std::sqrt(dt))}),
          false, {active[i - 1]->abias, active[i]->abias});
    }
  }
  if (estimating_vbias()) {  // zero mean; the marginal prior carries what the frames gone said as well
    add(new ceres::AutoDiffCostFunction<BiasPrior, 3, 3>(new BiasPrior{1 / o_.gps_velocity_bias_sigma_mps}), false, {vbias_});
  }
  if (o_.estimate_time_offset) {
    add(new ceres::AutoDiffCostFunction<OffsetPrior, 1, 1>(new OffsetPrior{o_.time_offset_prior_s, 1 / o_.time_offset_sigma_s}), false,
        {offset_});
  }
  for (FrameState* f : active) {
    for (const auto& [id, xy] : f->obs) {
      if (!used_.count(id)) continue;
      auto it = landmarks_.find(id);
      if (it == landmarks_.end()) continue;
      double* X = it->second.X;
      if ((Pose(*f).Inverse() * Eigen::Vector3d(X[0], X[1], X[2])).z() < 1.0) continue;  // behind this camera at the current estimate
      add(new ceres::AutoDiffCostFunction<Reprojection, 2, 4, 3, 3>(new Reprojection{xy, inv_px}), true, {f->q, f->p, X});
    }
  }
  if (o_.gps_velocity_sigma_mps > 0) {
    for (size_t i = 1; i < active.size(); ++i) {
      FrameState *a = active[i - 1], *b = active[i];
      if (a->fixed && b->fixed) continue;  // already in the anchors' priors
      if (!b->has_disp || b->disp_from != a->index) continue;
      const double sigma = o_.gps_velocity_sigma_mps * (b->t - a->t) / std::sqrt(std::max(1, b->disp_samples));
      if (estimating_vbias()) {
        const BiasedDisplacementPrior f{b->disp, b->disp_dv, t_cb, b->t - a->t, 1 / std::max(sigma, 1e-4)};
        if (o_.estimate_time_offset) {
          add(new ceres::AutoDiffCostFunction<BiasedDisplacementPrior, 3, 4, 3, 4, 3, 1, 3>(new BiasedDisplacementPrior(f)), false,
              {a->q, a->p, b->q, b->p, offset_, vbias_});
        } else {
          add(new ceres::AutoDiffCostFunction<UntimedBiasedDisplacementPrior, 3, 4, 3, 4, 3, 3>(new UntimedBiasedDisplacementPrior{f}),
              false, {a->q, a->p, b->q, b->p, vbias_});
        }
        continue;
      }
      if (o_.estimate_time_offset) {
        add(new ceres::AutoDiffCostFunction<TimedDisplacementPrior, 3, 4, 3, 4, 3, 1>(
                new TimedDisplacementPrior{b->disp, b->disp_dv, t_cb, 1 / std::max(sigma, 1e-4)}),
            false, {a->q, a->p, b->q, b->p, offset_});
        continue;
      }
      add(new ceres::AutoDiffCostFunction<DisplacementPrior, 3, 4, 3, 4, 3>(
              new DisplacementPrior{b->disp, t_cb, 1 / std::max(sigma, 1e-4)}),
          false, {a->q, a->p, b->q, b->p});
    }
  }
  // The IMU: preintegrated motion between linked frames, the velocities'
  // GPS/INS prior, the biases' random walk, and their turn-on prior on the
  // oldest frame until a marginal prior carries what came before.
  auto imu_linked = [](const FrameState* a, const FrameState* b) { return b->imu && b->imu_from == a->index; };
  if (using_imu_ && !active.empty()) {
    const WindowImuOptions& io = o_.imu;
    if (!prior_) {
      add(new ceres::AutoDiffCostFunction<ImuBiasPrior, 6, 3, 3>(new ImuBiasPrior{1 / io.gyro_bias_sigma, 1 / io.accel_bias_sigma}),
          false, {active.front()->bg, active.front()->ba});
    }
    const double v_sigma = o_.gps_velocity_sigma_mps > 0 ? o_.gps_velocity_sigma_mps : 0.5;
    for (FrameState* f : active) {
      if (!f->has_gps || f->gps_outlier) continue;
      if (estimating_vbias()) {
        add(new ceres::AutoDiffCostFunction<BiasedVelocityPrior, 3, 3, 3>(new BiasedVelocityPrior{f->gps_v, 1 / v_sigma}), false,
            {f->v, vbias_});
      } else {
        add(new ceres::AutoDiffCostFunction<VelocityPrior, 3, 3>(new VelocityPrior{f->gps_v, 1 / v_sigma}), false, {f->v});
      }
    }
    for (size_t i = 1; i < active.size(); ++i) {
      FrameState *a = active[i - 1], *b = active[i];
      const double dt = std::max(b->t - a->t, 1e-3);
      add(new ceres::AutoDiffCostFunction<ImuBiasWalk, 6, 3, 3, 3, 3>(
              new ImuBiasWalk{1 / (io.gyro_bias_walk * std::sqrt(dt)), 1 / (io.accel_bias_walk * std::sqrt(dt))}),
          false, {a->bg, a->ba, b->bg, b->ba});
      if (!imu_linked(a, b) || (a->fixed && b->fixed)) continue;
      const ImuPreintegration& m = *b->imu;
      // Whitening: r' = U r with U^T U the information (upper Cholesky), a
      // floor on the covariance's diagonal for a near-zero span.
      Eigen::Matrix<double, 9, 9> cov = m.covariance();
      cov.diagonal().array() += 1e-14;
      const Eigen::Matrix<double, 9, 9> info = cov.inverse();
      const Eigen::Matrix<double, 9, 9> U = info.llt().matrixU();
      ImuFactor f{Eigen::Quaterniond(m.dR()).conjugate(), q_cb, m.dv(), m.dp(), m.gyro_bias(), m.accel_bias(), t_cb, m.dR_dbg(),
                  m.dv_dbg(), m.dv_dba(), m.dp_dbg(), m.dp_dba(), m.dt(), U};
      if (o_.estimate_time_offset) {
        f.td0 = b->imu_offset;
        f.wa = b->imu_wa;
        f.wb = b->imu_wb;
        f.ddv = b->imu_fa - m.dR() * b->imu_fb + b->imu_wa.cross(m.dv());
        f.ddp = b->imu_fa * m.dt() - m.dv() + b->imu_wa.cross(m.dp());
        add(new ceres::AutoDiffCostFunction<TimedImuFactor, 9, 4, 3, 3, 3, 3, 4, 3, 3, 1>(new TimedImuFactor{f}), false,
            {a->q, a->p, a->v, a->bg, a->ba, b->q, b->p, b->v, offset_});
      } else {
        add(new ceres::AutoDiffCostFunction<ImuFactor, 9, 4, 3, 3, 3, 3, 4, 3, 3>(new ImuFactor(f)), false,
            {a->q, a->p, a->v, a->bg, a->ba, b->q, b->p, b->v});
      }
    }
  }
  for (size_t i = 2; i < active.size(); ++i) {
    FrameState *a = active[i - 2], *b = active[i - 1], *c = active[i];
    if (imu_linked(a, b) && imu_linked(b, c)) continue;  // the IMU holds the motion
    const double dt1 = std::max(b->t - a->t, 1e-3), dt2 = std::max(c->t - b->t, 1e-3);
    add(new ceres::AutoDiffCostFunction<SmoothMotion, 6, 4, 3, 4, 3, 4, 3>(
            new SmoothMotion{dt1, dt2, 1 / o_.accel_sigma, 1 / o_.angular_accel_sigma}),
        false, {a->q, a->p, b->q, b->p, c->q, c->p});
  }
  // What the frames already let go of left behind.
  if (prior_) {
    std::vector<double*> blocks;
    for (const auto& [index, which] : prior_keys_) {
      if (which == 2 || which == 8) {
        blocks.push_back(which == 2 ? offset_ : vbias_);
        continue;
      }
      FrameState* f = nullptr;
      for (FrameState* g : active)
        if (g->index == index) f = g;
      if (!f) return;  // cannot happen: a prior only spans frames still in the window
      double* const by_key[] = {f->q, f->p, nullptr, f->bias, f->v, f->bg, f->ba, f->abias};
      blocks.push_back(by_key[which]);
    }
    add(prior_->NewCost(), false, std::move(blocks));
  }
}

void WindowStamper::Solve() {
  const auto t0 = std::chrono::steady_clock::now();
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::EigenQuaternionManifold quat;
  std::vector<FrameState*> active;
  for (FrameState& f : frames_)
    if (f.estimated) active.push_back(&f);
  if (active.size() < 2) return;
  // GPS/INS outliers (jumps): a frame whose prior disagrees with the window's
  // consensus offset between priors and estimates (median per axis) by more
  // than 5 sigma + gps_outlier_m. Relative to the consensus, so a drifted
  // estimate is pulled back by all priors rather than rejecting them all.
  {
    std::vector<double> dx, dy, dz;
    for (FrameState* f : active) {
      if (f->fixed || !f->has_gps) continue;
      const Eigen::Vector3d d = f->gps_p - Eigen::Map<const Eigen::Vector3d>(f->bias) - (Pose(*f) * cam_from_body_).t;
      dx.push_back(d.x());
      dy.push_back(d.y());
      dz.push_back(d.z());
    }
    if (!dx.empty()) {
      Eigen::Vector3d c(Median(dx), Median(dy), Median(dz));
      // The whole window has slid away from the GPS/INS (vision pulled it off in
      // a hard turn or over bad tracks): reset the free frames to their priors
      // and start the structure again rather than follow it.
      double sigma = 0;
      for (FrameState* f : active)
        if (!f->fixed && f->has_gps) sigma = std::max(sigma, f->gps_p_sigma);
      if (c.norm() > 3 * std::sqrt(3.0) * sigma + o_.gps_outlier_m) {
        for (FrameState* f : active) {
          if (f->fixed || !f->has_gps) continue;
          const Rigid3d world_from_cam = Rigid3d(Unbiased(f->gps_q, f->abias).toRotationMatrix(), f->gps_p) * cam_from_body_.Inverse();
          Eigen::Map<Eigen::Vector4d>(f->q) = Eigen::Quaterniond(world_from_cam.R).coeffs();
          Eigen::Map<Eigen::Vector3d>(f->p) = world_from_cam.t;
          Eigen::Map<Eigen::Vector3d>(f->bias).setZero();
          Eigen::Map<Eigen::Vector3d>(f->v) = f->gps_v;
          f->status = "reset (window diverged from GPS/INS)";
        }
        landmarks_.clear();
        prior_.reset();  // its linearisation belongs to the abandoned estimate
        prior_keys_.clear();
        ++resets_;
        c.setZero();
      }
      for (FrameState* f : active) {
        if (f->fixed || !f->has_gps) continue;
        const Eigen::Vector3d d = f->gps_p - Eigen::Map<const Eigen::Vector3d>(f->bias) - (Pose(*f) * cam_from_body_).t;  // after any reset
        f->gps_outlier = (d - c).norm() > 5 * std::sqrt(3.0) * f->gps_p_sigma + o_.gps_outlier_m;
      }
    }
  }
  for (FrameState* f : active) {
    problem.AddParameterBlock(f->q, 4, &quat);
    problem.AddParameterBlock(f->p, 3);
    if (estimating_bias()) problem.AddParameterBlock(f->bias, 3);
    if (estimating_abias()) problem.AddParameterBlock(f->abias, 3);
    if (using_imu_) {
      problem.AddParameterBlock(f->v, 3);
      problem.AddParameterBlock(f->bg, 3);
      problem.AddParameterBlock(f->ba, 3);
    }
  }
  // The IMU spans follow the time offset, and the linearisation biases the
  // estimates, when either has moved (first-order corrections cover the rest).
  if (using_imu_) {
    for (size_t i = 1; i < active.size(); ++i) {
      FrameState *a = active[i - 1], *b = active[i];
      if (!b->imu || b->imu_from != a->index) continue;
      const double moved_td = o_.estimate_time_offset ? std::abs(offset_[0] - b->imu_offset) : 0;
      const double moved_bg = (Eigen::Map<const Eigen::Vector3d>(a->bg) - b->imu->gyro_bias()).norm();
      const double moved_ba = (Eigen::Map<const Eigen::Vector3d>(a->ba) - b->imu->accel_bias()).norm();
      if (moved_td > 2e-3 || moved_bg > 2e-4 || moved_ba > 0.02) {
        const auto keep = b->imu;
        LinkImu(*a, b);
        if (!b->imu) b->imu = keep, b->imu_note.clear();  // the samples were there before: keep the old span
      }
    }
  }
  if (o_.estimate_time_offset) {
    problem.AddParameterBlock(offset_, 1);
    if (offset_held_) problem.SetParameterBlockConstant(offset_);
  }
  if (estimating_vbias()) problem.AddParameterBlock(vbias_, 3);
  // Landmarks observed at least twice among the active frames.
  std::map<uint64_t, int> count;
  for (FrameState* f : active)
    for (const auto& [id, xy] : f->obs) ++count[id];
  // The best-observed landmarks, at most max_landmarks of them.
  // At most max_landmarks landmarks, chosen so that every frame is held:
  // newest to oldest, each frame gets its best-observed landmarks (the last
  // solve's first, so consecutive solves share their structure) until it
  // sees a third of the budget; the rest of the budget goes by observation
  // count. Ranking by count alone picks the oldest tracks, which have left
  // the newest frames' view.
  auto eligible = [&](uint64_t id) {
    const auto c = count.find(id);
    const auto it = landmarks_.find(id);
    return c != count.end() && c->second >= o_.min_observations && it != landmarks_.end() && it->second.initialised;
  };
  auto rank = [&](uint64_t id) { return count[id] + (o_.sticky_landmarks && used_.count(id) ? 1000000 : 0); };
  const auto best_first = [](const auto& a, const auto& b) { return a.first > b.first || (a.first == b.first && a.second < b.second); };
  std::set<uint64_t> chosen;
  const size_t budget = static_cast<size_t>(o_.max_landmarks);
  if (o_.batch) {
    for (const auto& [id, c] : count)
      if (eligible(id)) chosen.insert(id);
  } else {
    const size_t quota = std::max<size_t>(10, budget / 3);
    std::vector<std::pair<int, uint64_t>> cand;
    for (auto it = active.rbegin(); it != active.rend() && chosen.size() < budget; ++it) {
      size_t have = 0;
      cand.clear();
      for (const auto& [id, xy] : (*it)->obs) {
        if (chosen.count(id)) ++have;
        else if (eligible(id)) cand.emplace_back(rank(id), id);
      }
      std::sort(cand.begin(), cand.end(), best_first);
      for (size_t k = 0; k < cand.size() && have < quota && chosen.size() < budget; ++k, ++have) chosen.insert(cand[k].second);
    }
    cand.clear();
    for (const auto& [id, c] : count)
      if (!chosen.count(id) && eligible(id)) cand.emplace_back(rank(id), id);
    std::sort(cand.begin(), cand.end(), best_first);
    for (size_t k = 0; k < cand.size() && chosen.size() < budget; ++k) chosen.insert(cand[k].second);
  }
  used_ = std::move(chosen);
  std::vector<OwnedFactor> factors;
  BuildFactors(active, &factors);
  for (OwnedFactor& f : factors) problem.AddResidualBlock(f.cost.release(), f.robust ? huber_.get() : nullptr, f.blocks);
  ceres::Solver::Options so;
  so.linear_solver_type = (o_.sparse_schur || o_.batch || o_.window_frames > 30) &&
                                  ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
                              ? ceres::SPARSE_SCHUR
                              : ceres::DENSE_SCHUR;
  so.max_num_iterations = o_.batch ? std::max(o_.max_iterations, 50) : o_.max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  VLOG(2) << "window: solve to frame " << active.back()->index << ": " << summary.iterations.size() << " iterations, cost "
          << summary.initial_cost << " -> " << summary.final_cost;
  if (estimating_offset()) {
    if (!(std::abs(offset_[0]) <= o_.max_time_offset_s)) {
      LOG(WARNING) << "window: time offset estimate " << offset_[0] * 1e3 << " ms at frame " << active.back()->index << " is beyond +-"
                   << o_.max_time_offset_s * 1e3
                   << " ms: held at its prior (" << o_.time_offset_prior_s * 1e3 << " ms) from now on";
      offset_[0] = o_.time_offset_prior_s;
      offset_held_ = true;
      offset_sigma_ = NAN;
    } else if (o_.batch || offset_solves_++ % 10 == 0) {
      // Its sigma from the solve's covariance (the landmarks and poses
      // marginalised); every tenth solve, as it costs more than the solve.
      ceres::Covariance::Options co;
      co.num_threads = 1;
      ceres::Covariance cov(co);
      const std::vector<std::pair<const double*, const double*>> blocks = {{offset_, offset_}};
      double var = NAN;
      offset_sigma_ = cov.Compute(blocks, &problem) && cov.GetCovarianceBlock(offset_, offset_, &var) && var >= 0 ? std::sqrt(var) : NAN;
    }
  }
  if (using_imu_) {
    last_bg_ = Eigen::Map<const Eigen::Vector3d>(active.back()->bg);
    last_ba_ = Eigen::Map<const Eigen::Vector3d>(active.back()->ba);
  }
  if (estimating_abias()) last_abias_ = Eigen::Map<const Eigen::Vector3d>(active.back()->abias);
  last_solve_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// The oldest frame leaves: every factor on it, and on the landmarks it saw
// in the last solve (with all their observations), is linearised at the
// current estimate and reduced to a prior on the frames they also touch.
// Those landmarks' observations are spent: the tracks start again as new
// landmarks in the frames still to come.
void WindowStamper::Marginalize() {
  FrameState& g = frames_.front();
  std::vector<FrameState*> active;
  for (FrameState& f : frames_)
    if (f.estimated) active.push_back(&f);
  std::vector<OwnedFactor> all;
  BuildFactors(active, &all);
  std::set<const double*> touch = {g.q, g.p};
  std::vector<double*> drop = {g.q, g.p};
  if (estimating_bias()) {
    touch.insert(g.bias);
    drop.push_back(g.bias);
  }
  if (estimating_abias()) {
    touch.insert(g.abias);
    drop.push_back(g.abias);
  }
  if (using_imu_) {
    for (double* b : {g.v, g.bg, g.ba}) {
      touch.insert(b);
      drop.push_back(b);
    }
  }
  std::vector<double*> points;
  std::vector<uint64_t> spent;
  for (const auto& [id, xy] : g.obs) {
    if (!used_.count(id)) continue;
    const auto it = landmarks_.find(id);
    if (it == landmarks_.end()) continue;
    points.push_back(it->second.X);
    touch.insert(it->second.X);
    spent.push_back(id);
  }
  std::vector<MarginalPrior::Factor> factors;
  for (const OwnedFactor& f : all) {
    bool on = false;
    for (double* b : f.blocks) on |= touch.count(b) > 0;
    if (on) factors.push_back({f.cost.get(), f.robust ? huber_.get() : nullptr, f.blocks});
  }
  prior_ = MarginalPrior::Marginalize(factors, drop, points);
  prior_keys_.clear();
  if (prior_) {
    for (double* b : prior_->kept()) {
      if (b == offset_ || b == vbias_) {
        prior_keys_.emplace_back(0, b == offset_ ? 2 : 8);
        continue;
      }
      bool found = false;
      for (const FrameState& f : frames_) {
        if (&f == &g) continue;
        const double* const by_key[] = {f.q, f.p, nullptr, f.bias, f.v, f.bg, f.ba, f.abias};
        for (int which = 0; which < 8; ++which) {
          if (b != by_key[which]) continue;
          prior_keys_.emplace_back(f.index, which);
          found = true;
        }
      }
      if (!found) {  // cannot happen: only frames and spent landmarks are in the factors
        prior_.reset();
        prior_keys_.clear();
        break;
      }
    }
  }
  for (uint64_t id : spent) {
    landmarks_.erase(id);
    used_.erase(id);
    for (FrameState& f : frames_)
      f.obs.erase(std::remove_if(f.obs.begin(), f.obs.end(), [id](const auto& o) { return o.first == id; }), f.obs.end());
  }
}

StampResult WindowStamper::Result(const FrameState& f) const {
  StampResult r;
  r.frame_index = f.index;
  r.t_s = f.t;
  r.ok = f.estimated;
  r.outside_gps = !f.estimated;  // a window frame is estimated unless no GPS/INS has come yet
  if (f.estimated) r.world_from_cam = Pose(f);
  r.status = f.status.empty() ? "ok" : f.status;
  if (f.estimated && f.gps_outlier) r.status = "GPS outlier";
  if (f.estimated && r.status == "ok" && !f.imu_note.empty()) r.status = f.imu_note;
  if (f.estimated && offset_held_ && r.status == "ok") r.status = "time offset beyond its bound: held at its prior";
  return r;
}

void WindowStamper::KeepIncrement(const FrameState& a, FrameState* b) const {
  b->has_inc = a.estimated && b->estimated && b->imu && b->imu_from == a.index;
  if (b->has_inc) b->inc = Pose(a).Inverse() * Pose(*b);
}

StampResult WindowStamper::Final(const FrameState& f) {
  StampResult r = Result(f);
  if (!o_.chain.enabled || o_.batch || !r.ok) return r;
  ConsistentChain::Input in;
  in.index = f.index;
  in.t = f.t;
  in.stamp = r.world_from_cam;
  in.obs = &f.all_obs;
  in.has_disp = f.has_disp;
  in.disp_from = f.disp_from;
  in.disp = o_.estimate_time_offset ? Eigen::Vector3d(f.disp - offset_[0] * f.disp_dv) : f.disp;
  if (estimating_vbias()) in.disp -= Eigen::Map<const Eigen::Vector3d>(vbias_) * (f.t - f.disp_t0);
  in.has_increment = f.has_inc;
  in.increment_from = f.imu_from;
  in.increment = f.inc;
  const ConsistentChain::Output c = chain_.Add(in);
  VLOG_IF(1, !c.fitted) << "chain: frame " << f.index << " predicted: " << c.note;
  r.world_from_cam = c.pose;
  return r;
}

std::vector<StampResult> WindowStamper::AddFrame(const tracking::TrackedFrame& tf) {
  FrameState f;
  f.index = tf.frame_index;
  f.t = tf.timestamp.seconds();
  gps_.DropBefore(f.t - kGpsHistoryHorizonS);  // a long flight keeps only what stamping can still use
  f.features = static_cast<int>(tf.features.size());
  for (const auto& o : tf.features) f.obs.emplace_back(o.track_id, o.xy);
  if (o_.chain.enabled && !o_.batch) f.all_obs = f.obs;
  GpsPrior(&f);
  if (!frames_.empty() && o_.gps_velocity_sigma_mps > 0) {
    if (const auto d = gps_.DisplacementBetween(frames_.back().t, f.t)) {
      f.has_disp = true;
      f.disp_from = frames_.back().index;
      f.disp_t0 = frames_.back().t;
      f.disp = d->d;
      f.disp_samples = d->samples;
      if (f.has_gps && frames_.back().has_gps) f.disp_dv = f.gps_v - frames_.back().gps_v;
    }
  }
  // The bias carried on from the last frame (the process's mean); the GPS/INS
  // position the initial pose takes is corrected by it.
  if (estimating_bias() && !frames_.empty()) {
    const double a = std::exp(-std::max(f.t - frames_.back().t, 0.0) / o_.gps_bias_tau_s);
    for (int i = 0; i < 3; ++i) f.bias[i] = a * frames_.back().bias[i];
  }
  if (estimating_abias() && !frames_.empty()) std::copy(frames_.back().abias, frames_.back().abias + 3, f.abias);  // the walk's mean
  const Eigen::Quaterniond gps_q_raw = f.gps_q;
  f.gps_q = Unbiased(f.gps_q, f.abias);
  const Eigen::Vector3d gps_p_raw = f.gps_p;
  f.gps_p -= Eigen::Map<const Eigen::Vector3d>(f.bias);
  // Initial pose: constant velocity from the last two estimates, else GPS/INS.
  std::vector<const FrameState*> est;
  for (const FrameState& g : frames_)
    if (g.estimated) est.push_back(&g);
  if (est.size() >= 2 && !(o_.batch && f.has_gps)) {
    Rigid3d pred = *PredictPose(f.t);
    if (f.has_gps) {  // a prediction the GPS/INS contradicts (start-up, turns) yields to it
      const Rigid3d gps = Rigid3d(f.gps_q.toRotationMatrix(), f.gps_p) * cam_from_body_.Inverse();
      if ((pred.t - gps.t).norm() > 3 * std::sqrt(3.0) * f.gps_p_sigma + 2) pred.t = gps.t;
      if (RotationAngleDeg(pred.R, gps.R) > 3) pred.R = gps.R;
    }
    Eigen::Map<Eigen::Vector4d>(f.q) = Eigen::Quaterniond(pred.R).coeffs();
    Eigen::Map<Eigen::Vector3d>(f.p) = pred.t;
    f.estimated = true;
  } else if (f.has_gps) {
    const Rigid3d world_from_body(f.gps_q.toRotationMatrix(), f.gps_p);
    const Rigid3d world_from_cam = world_from_body * cam_from_body_.Inverse();
    Eigen::Map<Eigen::Vector4d>(f.q) = Eigen::Quaterniond(world_from_cam.R).coeffs();
    Eigen::Map<Eigen::Vector3d>(f.p) = world_from_cam.t;
    f.estimated = true;
  } else {
    f.status = "no GPS/INS yet";
  }
  f.gps_p = gps_p_raw;
  f.gps_q = gps_q_raw;
  if (using_imu_ && f.estimated) {
    // Velocity from the GPS/INS, the biases carried on; the IMU link from the previous frame.
    const FrameState* prev = frames_.empty() ? nullptr : &frames_.back();
    Eigen::Map<Eigen::Vector3d>(f.v) = f.has_gps || !prev ? f.gps_v : Eigen::Vector3d(prev->v[0], prev->v[1], prev->v[2]);
    if (prev) {
      std::copy(prev->bg, prev->bg + 3, f.bg);
      std::copy(prev->ba, prev->ba + 3, f.ba);
    }
    if (prev && prev->estimated) {
      const size_t back = std::min<size_t>(frames_.size(), kImuCheckFrames);
      LinkImu(*prev, &f, frames_[frames_.size() - back].t);
      // After a disagreement the IMU is on probation: the next pairs must
      // agree before one is used again (a clock that slipped agrees now and
      // then by chance, and one wrong pair held that tightly bends the window).
      if (f.imu && imu_probation_ > 0) {
        f.imu.reset();
        f.imu_note = "IMU on probation after disagreeing with GPS/INS (GPS/INS only): " + std::to_string(imu_probation_) +
                     " agreeing pairs to go";
        --imu_probation_;
        ++imu_counters_.probation;
      } else if (f.imu) {
        ++imu_counters_.linked;
      } else if (f.imu_disagreed) {
        ++imu_counters_.disagreed;
        imu_probation_ = kImuProbationPairs;
      } else {
        ++imu_counters_.gaps;
      }
      if (f.imu && !o_.batch) {
        // Start from where the IMU carries the previous frame's estimate
        // (Forster eq. 33): the constant-velocity guess is metres off in a
        // turn's entry, and held that tightly the window's ten iterations did
        // not always get back (a 0.2 deg step in a 30 m-radius turn). Not
        // offline, where every frame starts at its GPS/INS: there the previous
        // frame is not solved yet, and chaining would dead-reckon the flight.
        const Eigen::Vector3d bg(prev->bg[0], prev->bg[1], prev->bg[2]), ba(prev->ba[0], prev->ba[1], prev->ba[2]);
        const Eigen::Vector3d v0(prev->v[0], prev->v[1], prev->v[2]), g(0, 0, -kGravity);
        const Rigid3d body0 = Pose(*prev) * cam_from_body_;
        const double dt = f.imu->dt();
        const Rigid3d body1(body0.R * f.imu->dR(bg), body0.t + v0 * dt + 0.5 * g * dt * dt + body0.R * f.imu->dp(bg, ba));
        const Rigid3d cam1 = body1 * cam_from_body_.Inverse();
        Eigen::Map<Eigen::Vector4d>(f.q) = Eigen::Quaterniond(cam1.R).normalized().coeffs();
        Eigen::Map<Eigen::Vector3d>(f.p) = cam1.t;
        Eigen::Map<Eigen::Vector3d>(f.v) = v0 + g * dt + body0.R * f.imu->dv(bg, ba);
      }
      LOG_IF(WARNING, !f.imu && imu_counters_.gaps + imu_counters_.disagreed <= 5) << "window: frame " << f.index << ": " << f.imu_note;
    }
  }
  if (!f.has_gps && f.estimated) f.status = "no GPS/INS (predicted)";
  if (f.features < 10 && f.estimated && f.status.empty()) f.status = "few features";
  frames_.push_back(std::move(f));
  if (o_.batch) return {};  // everything happens at Flush
  Triangulate();
  Solve();
  std::vector<StampResult> out;
  if (o_.marginalize) {
    // Slide: the oldest frames beyond the window get their final stamp and
    // are marginalised out, with the landmarks they saw.
    while (static_cast<int>(frames_.size()) > o_.window_frames) {
      if (frames_.size() > 1) KeepIncrement(frames_[0], &frames_[1]);
      out.push_back(Final(frames_.front()));
      if (frames_.front().estimated) Marginalize();
      frames_.pop_front();
    }
  } else {
    // Slide: the oldest free frames become fixed (final), the oldest fixed ones leave.
    int free_frames = 0;
    for (const FrameState& g : frames_) free_frames += !g.fixed;
    for (FrameState& g : frames_) {
      if (free_frames <= o_.window_frames) break;
      if (g.fixed) continue;
      g.fixed = true;
      std::copy(g.q, g.q + 4, g.anchor_q);
      std::copy(g.p, g.p + 3, g.anchor_p);
      --free_frames;
      out.push_back(Final(g));
    }
    int fixed = 0;
    for (const FrameState& g : frames_) fixed += g.fixed;
    while (fixed > o_.fixed_frames && !frames_.empty() && frames_.front().fixed) {
      frames_.pop_front();
      --fixed;
    }
  }
  // Unestimated frames at the front can never be fixed usefully: emit and drop them.
  while (!frames_.empty() && !frames_.front().estimated && frames_.size() > 1) {
    out.push_back(Result(frames_.front()));
    frames_.pop_front();
  }
  // Landmarks no frame in the window sees any more.
  std::set<uint64_t> seen;
  for (const FrameState& g : frames_)
    for (const auto& [id, xy] : g.obs) seen.insert(id);
  for (auto it = landmarks_.begin(); it != landmarks_.end();) {
    if (!seen.count(it->first)) it = landmarks_.erase(it);
    else ++it;
  }
  return out;
}

std::vector<StampResult> WindowStamper::Flush() {
  std::vector<StampResult> out;
  if (o_.batch) {
    Triangulate();
    Solve();
    Triangulate();  // tracks that gained parallax once the poses settled
    Solve();
  }
  for (size_t i = 0; i < frames_.size(); ++i) {
    if (i > 0) KeepIncrement(frames_[i - 1], &frames_[i]);
    if (!frames_[i].fixed) out.push_back(Final(frames_[i]));
  }
  frames_.clear();
  chain_.Reset();
  landmarks_.clear();
  prior_.reset();
  prior_keys_.clear();
  return out;
}

}  // namespace touchdown::stamping
