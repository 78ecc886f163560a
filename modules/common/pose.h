#pragma once
// Rigid transforms named by what they map: `world_from_cam` maps camera
// coordinates to world coordinates, X_w = R X_c + t (DESIGN §3). Composition
// reads right to left: world_from_cam = world_from_body * body_from_cam.

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace touchdown {

struct Rigid3d {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation)
      : R(rotation), t(translation) {}
  static Rigid3d FromQuaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
    return Rigid3d(q.normalized().toRotationMatrix(), t);
  }

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return R * x + t; }
  Rigid3d operator*(const Rigid3d& other) const { return Rigid3d(R * other.R, R * other.t + t); }
  Rigid3d Inverse() const { return Rigid3d(R.transpose(), -R.transpose() * t); }
  Eigen::Quaterniond quaternion() const { return Eigen::Quaterniond(R).normalized(); }
  bool IsFinite() const { return R.allFinite() && t.allFinite(); }
};

// Motion from reference camera r to camera i: X_i = R X_r + T (DESIGN §3):
// R = R_wi^T R_wr, T = R_wi^T (t_wr - t_wi).
struct RelativeMotion {
  Eigen::Matrix3d R;
  Eigen::Vector3d T;
};
RelativeMotion RelativeMotionBetween(const Rigid3d& world_from_ref, const Rigid3d& world_from_cam);

// Attitude of the body (forward-right-down) w.r.t. local NED, as the flight
// computer reports it: R_ned_from_body = Rz(yaw) Ry(pitch) Rx(roll) [rad].
Eigen::Matrix3d NedFromBody(double roll_rad, double pitch_rad, double yaw_rad);
// Inverse of NedFromBody; pitch in [-pi/2, pi/2], roll and yaw in (-pi, pi].
void RollPitchYawFromNedFromBody(const Eigen::Matrix3d& ned_from_body, double* roll_rad,
                                 double* pitch_rad, double* yaw_rad);
// Local ENU from local NED (a fixed permutation with a sign).
Eigen::Matrix3d EnuFromNed();

// The rotation nearest to M in Frobenius norm (polar factor, via SVD, with the
// determinant forced to +1). Seed eqs. 5.3 and 6.5.
Eigen::Matrix3d PolarFactor(const Eigen::Matrix3d& m);

// Angle of the rotation a^T b [deg].
double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

// Radians per degree.
constexpr double kRadPerDeg = M_PI / 180.0;

// The cross-product matrix: Skew(a) * b = a x b.
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// The rotation exp(w^) (axis-angle vector w [rad]) and its inverse, the
// axis-angle vector of R (angle in [0, pi]).
inline Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double th = w.norm();
  if (th < 1e-12) return Eigen::Matrix3d::Identity() + Skew(w);
  return Eigen::AngleAxisd(th, w / th).toRotationMatrix();
}
inline Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

}  // namespace touchdown
