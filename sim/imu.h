#pragma once
// IMU simulator (issue 27): gyro and accelerometer samples of the true body
// motion (a Trajectory), in the body's forward-right-down axes, with white
// noise at a stated density and biases that start at a random turn-on value
// and take a random walk. Off by default; `tactical` is the default grade.

#include <cstdint>
#include <random>
#include <vector>

#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "sim/trajectory.h"

namespace touchdown::sim {

struct ImuOptions {
  bool enabled = false;  // write imu.csv
  double rate_hz = 200;
  // A tactical-grade MEMS unit of the class of the Analog Devices ADIS16495-1
  // (datasheet rev. C: angular random walk 0.09 deg/sqrt(h), in-run gyro bias
  // stability 0.8 deg/h, accelerometer in-run bias stability 3.2 ug). The
  // accelerometer's white density and the random walks that stand for the
  // in-run stabilities (the bias wanders by about the stability in 100 s) are
  // this project's modelling choices, in README "World YAML".
  double gyro_noise_density = 0.09 * M_PI / 180 / 60;      // [rad/s/sqrt(Hz)] = ARW in rad/sqrt(s)
  double gyro_bias_walk = 0.8 * M_PI / 180 / 3600 / 10;    // [rad/s/sqrt(s)]
  double gyro_bias_sigma = 0.8 * M_PI / 180 / 3600;        // turn-on bias per axis [rad/s]
  double accel_noise_density = 1.4e-4;                     // [m/s^2/sqrt(Hz)] (about 14 ug/sqrt(Hz))
  double accel_bias_walk = 3.2e-6 * 9.80665 / 10;          // [m/s^2/sqrt(s)]
  double accel_bias_sigma = 3.2e-6 * 9.80665 * 10;         // turn-on bias per axis [m/s^2]
  Status Validate() const;
};

// Standard gravity (the simulator's world is flat ENU).
constexpr double kGravityMps2 = 9.80665;

// Noise-free IMU reading of the trajectory at t: the body rate (from the
// attitude at t -+ 1 ms) and the specific force R_wb^T (a - g), a the
// exact second derivative of its position (Trajectory::Acceleration).
ImuSample TrueImu(const Trajectory& trajectory, double t);

// A unit's errors added to a stream of true samples, one at a time: white
// noise at the options' densities, and biases that start at a turn-on draw
// and walk by one sample period after each sample (SimulateImu's model; the
// sim mission's camera feeds it the flight model's motion).
class ImuErrors {
 public:
  ImuErrors(const ImuOptions& options, uint64_t seed);
  void Apply(ImuSample* s);
  const Eigen::Vector3d& gyro_bias() const { return bg_; }
  const Eigen::Vector3d& accel_bias() const { return ba_; }

 private:
  Eigen::Vector3d Draw(double sigma);
  ImuOptions o_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n01_{0, 1};
  Eigen::Vector3d bg_, ba_;
};

// Samples at rate_hz over [t0, t1], stamped t (+ stamp_offset_s: the
// sequence's start time), with the options' noise and biases.
std::vector<ImuSample> SimulateImu(const Trajectory& trajectory, const ImuOptions& options, double t0, double t1,
                                   double stamp_offset_s, uint64_t seed);

}  // namespace touchdown::sim
