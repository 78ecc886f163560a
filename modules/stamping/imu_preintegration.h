#pragma once
// IMU preintegration between two frames (issue 27; Forster, Carlone, Dellaert
// and Scaramuzza, "On-Manifold Preintegration for Real-Time Visual-Inertial
// Odometry", IEEE T-RO 2017, sec. V-VI): the gyro and accelerometer samples
// between frame i and frame j folded into one relative-motion measurement
// (dR, dv, dp) in frame i's body axes, independent of the states, with its
// covariance and its first-order Jacobians in the biases (so a bias update
// does not re-integrate). The residuals against two body states are those
// of eq. 45, with gravity in the world's ENU axes.

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"

namespace touchdown::stamping {

struct ImuNoise {
  double gyro_noise_density = 2.6e-5;   // [rad/s/sqrt(Hz)]
  double accel_noise_density = 1.4e-4;  // [m/s^2/sqrt(Hz)]
  Status Validate() const;
};

constexpr double kGravity = 9.80665;  // world ENU: g = (0, 0, -kGravity)

class ImuPreintegration {
 public:
  // Biases the samples are corrected with while integrating (the linearisation point).
  ImuPreintegration(const ImuNoise& noise, const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias);

  // Integrates one sample held over dt (zero-order hold, as Forster eq. 24).
  void Integrate(const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel, double dt);
  // The samples between t0 and t1, linearly interpolated between sample
  // instants (midpoint rule; held past the last one, until t1). Samples must be in time order; an empty span or a gap
  // over max_gap_s is an error naming it (the caller then falls back).
  Status IntegrateBetween(const std::vector<ImuSample>& samples, double t0, double t1, double max_gap_s = 0.05);

  double dt() const { return dt_; }
  // Preintegrated measurements at the linearisation biases.
  const Eigen::Matrix3d& dR() const { return dR_; }
  const Eigen::Vector3d& dv() const { return dv_; }
  const Eigen::Vector3d& dp() const { return dp_; }
  // Corrected to other biases to first order (eq. 44).
  Eigen::Matrix3d dR(const Eigen::Vector3d& gyro_bias) const;
  Eigen::Vector3d dv(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const;
  Eigen::Vector3d dp(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const;
  // Covariance of (dR tangent, dv, dp), 9 x 9.
  const Eigen::Matrix<double, 9, 9>& covariance() const { return cov_; }
  // The linearisation biases and the bias Jacobians (for a solver's own residual).
  const Eigen::Vector3d& gyro_bias() const { return bg_; }
  const Eigen::Vector3d& accel_bias() const { return ba_; }
  const Eigen::Matrix3d& dR_dbg() const { return dR_dbg_; }
  const Eigen::Matrix3d& dv_dbg() const { return dv_dbg_; }
  const Eigen::Matrix3d& dv_dba() const { return dv_dba_; }
  const Eigen::Matrix3d& dp_dbg() const { return dp_dbg_; }
  const Eigen::Matrix3d& dp_dba() const { return dp_dba_; }

  // Residual (rotation tangent, velocity, position) of two body states
  // (world_from_body R, velocity v, position p, all world ENU) against the
  // measurement at the given biases; zero for the true motion and biases.
  Eigen::Matrix<double, 9, 1> Residual(const Eigen::Matrix3d& Ri, const Eigen::Vector3d& vi, const Eigen::Vector3d& pi,
                                       const Eigen::Matrix3d& Rj, const Eigen::Vector3d& vj, const Eigen::Vector3d& pj,
                                       const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const;

 private:
  ImuNoise noise_;
  Eigen::Vector3d bg_, ba_;
  double dt_ = 0;
  Eigen::Matrix3d dR_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d dv_ = Eigen::Vector3d::Zero(), dp_ = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 9, 9> cov_ = Eigen::Matrix<double, 9, 9>::Zero();
  // Bias Jacobians (eq. 44's dR/dbg, dv/dbg, dv/dba, dp/dbg, dp/dba).
  Eigen::Matrix3d dR_dbg_ = Eigen::Matrix3d::Zero(), dv_dbg_ = Eigen::Matrix3d::Zero(), dv_dba_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d dp_dbg_ = Eigen::Matrix3d::Zero(), dp_dba_ = Eigen::Matrix3d::Zero();
};

// SO(3) exponential and logarithm, and the right Jacobian (Forster eq. 8).
Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w);
Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R);
Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& w);

}  // namespace touchdown::stamping
