#include "modules/stamping/imu_preintegration.h"

#include <cmath>
#include <string>

namespace touchdown::stamping {
namespace {

Eigen::Matrix3d Hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

}  // namespace

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-12) return Eigen::Matrix3d::Identity() + Hat(w);
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-8) return Eigen::Matrix3d::Identity() - 0.5 * Hat(w);
  const Eigen::Matrix3d W = Hat(w);
  return Eigen::Matrix3d::Identity() - (1 - std::cos(a)) / (a * a) * W + (a - std::sin(a)) / (a * a * a) * W * W;
}

Status ImuNoise::Validate() const {
  if (!(gyro_noise_density >= 0 && gyro_noise_density < 1)) {
    return Status::Error("imu.gyro_noise_density must be in [0, 1)" + Got(gyro_noise_density));
  }
  if (!(accel_noise_density >= 0 && accel_noise_density < 10)) {
    return Status::Error("imu.accel_noise_density must be in [0, 10)" + Got(accel_noise_density));
  }
  return Status::Ok();
}

ImuPreintegration::ImuPreintegration(const ImuNoise& noise, const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias)
    : noise_(noise), bg_(gyro_bias), ba_(accel_bias) {}

void ImuPreintegration::Integrate(const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel, double dt) {
  if (!(dt > 0)) return;
  const Eigen::Vector3d w = (gyro - bg_) * dt;
  const Eigen::Vector3d a = accel - ba_;
  const Eigen::Matrix3d dRk = ExpSO3(w), Jr = RightJacobianSO3(w);
  const Eigen::Matrix3d aHat = Hat(a);
  // Covariance (eq. 63): A propagates (dR, dv, dp), B and C take the gyro and accel noise.
  Eigen::Matrix<double, 9, 9> A = Eigen::Matrix<double, 9, 9>::Identity();
  A.block<3, 3>(0, 0) = dRk.transpose();
  A.block<3, 3>(3, 0) = -dR_ * aHat * dt;
  A.block<3, 3>(6, 0) = -0.5 * dR_ * aHat * dt * dt;
  A.block<3, 3>(6, 3) = Eigen::Matrix3d::Identity() * dt;
  Eigen::Matrix<double, 9, 3> B = Eigen::Matrix<double, 9, 3>::Zero(), C = Eigen::Matrix<double, 9, 3>::Zero();
  B.block<3, 3>(0, 0) = Jr * dt;
  C.block<3, 3>(3, 0) = dR_ * dt;
  C.block<3, 3>(6, 0) = 0.5 * dR_ * dt * dt;
  // Discrete noise of a continuous density sigma over a sample of dt: sigma^2 / dt.
  const double qg = noise_.gyro_noise_density * noise_.gyro_noise_density / dt;
  const double qa = noise_.accel_noise_density * noise_.accel_noise_density / dt;
  cov_ = A * cov_ * A.transpose() + qg * B * B.transpose() + qa * C * C.transpose();
  // Bias Jacobians (appendix B), before the measurements move on.
  dp_dba_ += dv_dba_ * dt - 0.5 * dR_ * dt * dt;
  dp_dbg_ += dv_dbg_ * dt - 0.5 * dR_ * aHat * dR_dbg_ * dt * dt;
  dv_dba_ -= dR_ * dt;
  dv_dbg_ -= dR_ * aHat * dR_dbg_ * dt;
  dR_dbg_ = dRk.transpose() * dR_dbg_ - Jr * dt;
  // The measurements (eq. 24-26).
  dp_ += dv_ * dt + 0.5 * dR_ * a * dt * dt;
  dv_ += dR_ * a * dt;
  dR_ = dR_ * dRk;
  dt_ += dt;
}

Status ImuPreintegration::IntegrateBetween(const std::vector<ImuSample>& samples, double t0, double t1, double max_gap_s) {
  if (!(t1 > t0)) return Status::Error("IMU preintegration: empty span");
  // The last sample at or before t0.
  size_t k = 0;
  while (k + 1 < samples.size() && samples[k + 1].timestamp.seconds() <= t0) ++k;
  if (samples.empty() || samples[k].timestamp.seconds() > t0 + 1e-9) {
    return Status::Error("IMU preintegration: no sample at or before " + std::to_string(t0) + " s");
  }
  double t = t0;
  for (; k < samples.size() && t < t1; ++k) {
    const double next = k + 1 < samples.size() ? samples[k + 1].timestamp.seconds() : INFINITY;
    const double until = std::min(next, t1);
    if (next - samples[k].timestamp.seconds() > max_gap_s && next < INFINITY && samples[k].timestamp.seconds() < t1) {
      return Status::Error("IMU preintegration: a gap of " + std::to_string(next - samples[k].timestamp.seconds()) + " s at " +
                           std::to_string(samples[k].timestamp.seconds()) + " s");
    }
    if (next == INFINITY && t1 - samples[k].timestamp.seconds() > max_gap_s) {
      return Status::Error("IMU preintegration: the samples end at " + std::to_string(samples[k].timestamp.seconds()) + " s, before " +
                           std::to_string(t1) + " s");
    }
    // The samples are the signal at their instants: over [t, until] it is
    // their linear interpolation's value at the midpoint (exact for a
    // signal linear in time; holding sample k forward instead lags the
    // motion by half a sample interval, 2.5 ms at 200 Hz, which a time
    // offset estimate would take for clock offset). Past the last sample: held.
    Eigen::Vector3d w = samples[k].gyro_radps, a = samples[k].accel_mps2;
    if (next < INFINITY) {
      const double u = (0.5 * (t + until) - samples[k].timestamp.seconds()) / (next - samples[k].timestamp.seconds());
      w += u * (samples[k + 1].gyro_radps - w);
      a += u * (samples[k + 1].accel_mps2 - a);
    }
    Integrate(w, a, until - t);
    t = until;
  }
  return Status::Ok();
}

Eigen::Matrix3d ImuPreintegration::dR(const Eigen::Vector3d& gyro_bias) const { return dR_ * ExpSO3(dR_dbg_ * (gyro_bias - bg_)); }

Eigen::Vector3d ImuPreintegration::dv(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const {
  return dv_ + dv_dbg_ * (gyro_bias - bg_) + dv_dba_ * (accel_bias - ba_);
}

Eigen::Vector3d ImuPreintegration::dp(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const {
  return dp_ + dp_dbg_ * (gyro_bias - bg_) + dp_dba_ * (accel_bias - ba_);
}

Eigen::Matrix<double, 9, 1> ImuPreintegration::Residual(const Eigen::Matrix3d& Ri, const Eigen::Vector3d& vi, const Eigen::Vector3d& pi,
                                                        const Eigen::Matrix3d& Rj, const Eigen::Vector3d& vj, const Eigen::Vector3d& pj,
                                                        const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const {
  const Eigen::Vector3d g(0, 0, -kGravity);
  Eigen::Matrix<double, 9, 1> r;
  r.head<3>() = LogSO3(dR(gyro_bias).transpose() * Ri.transpose() * Rj);
  r.segment<3>(3) = Ri.transpose() * (vj - vi - g * dt_) - dv(gyro_bias, accel_bias);
  r.tail<3>() = Ri.transpose() * (pj - pi - vi * dt_ - 0.5 * g * dt_ * dt_) - dp(gyro_bias, accel_bias);
  return r;
}

}  // namespace touchdown::stamping
