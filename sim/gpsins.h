#pragma once
// GPS/INS simulator (DESIGN §4): samples the true body trajectory at its own
// rate and corrupts it like a real unit: white position noise, a random
// quaternion multiplied onto the attitude (seed ch. 5), optional biases,
// latency and time-stamp jitter, and dropouts.

#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "modules/common/geodesy.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "sim/trajectory.h"

namespace touchdown::sim {

struct GpsInsOptions {
  double rate_hz = 33.3;            // output rate
  double position_sigma_m = 3.0;    // white noise per axis (E, N, U)
  double attitude_quat_sigma = 0.01;  // per-component sigma of the noise quaternion (mean [1 0 0 0])
  Eigen::Vector3d position_bias_m = Eigen::Vector3d::Zero();     // constant E, N, U bias
  Eigen::Vector3d attitude_bias_rad = Eigen::Vector3d::Zero();   // constant roll, pitch, yaw bias
  double velocity_sigma_mps = 0.05;  // white noise per axis
  double latency_s = 0.0;           // samples are stamped this late (stamp = true time + latency)
  double jitter_s = 0.0;            // sigma of time-stamp noise
  double dropout_rate_hz = 0.0;     // mean rate at which dropouts begin
  double dropout_duration_s = 2.0;  // each dropout's length
  Status Validate() const;
};

// Samples t in [t0, t1]. Samples are in time-stamp order.
std::vector<GpsInsSample> SimulateGpsIns(const Trajectory& trajectory, const LocalFrame& frame,
                                         const GpsInsOptions& options, double t0, double t1, uint64_t seed);

// One sample of the true state `st` at time t with the options' noise, biases
// and latency (the model SimulateGpsIns uses; dropouts are its business).
// `n01` is the caller's standard normal (it keeps state between draws).
GpsInsSample NoisyGpsIns(const BodyState& st, double t, const LocalFrame& frame, const GpsInsOptions& options, std::mt19937_64& rng,
                         std::normal_distribution<double>& n01);

// Noise-free sample of the trajectory at t (same conversion as the simulator).
GpsInsSample TrueGpsIns(const Trajectory& trajectory, const LocalFrame& frame, double t);

}  // namespace touchdown::sim
