#include "sim/imu.h"

#include <cmath>
#include <random>
#include <sstream>

#include "modules/common/pose.h"

namespace touchdown::sim {

Status ImuOptions::Validate() const {
  std::ostringstream e;
  if (!(rate_hz >= 10 && rate_hz <= 2000)) e << "imu.rate_hz must be in [10, 2000], got " << rate_hz;
  for (const auto& [name, v] : {std::pair<const char*, double>{"gyro_noise_density", gyro_noise_density},
                                 {"gyro_bias_walk", gyro_bias_walk},
                                 {"gyro_bias_sigma", gyro_bias_sigma},
                                 {"accel_noise_density", accel_noise_density},
                                 {"accel_bias_walk", accel_bias_walk},
                                 {"accel_bias_sigma", accel_bias_sigma}}) {
    if (e.tellp() > 0) break;
    if (!(v >= 0 && v <= 10)) e << "imu." << name << " must be in [0, 10], got " << v;
  }
  return e.tellp() > 0 ? Status::Error(e.str()) : Status::Ok();
}

ImuSample TrueImu(const Trajectory& trajectory, double t) {
  constexpr double h = 1e-3;
  const BodyState a = trajectory.At(t - h), b = trajectory.At(t), c = trajectory.At(t + h);
  ImuSample s;
  s.timestamp = Timestamp::FromSeconds(t);
  const Eigen::AngleAxisd d(a.world_from_body.R.transpose() * c.world_from_body.R);
  s.gyro_radps = d.angle() * d.axis() / (2 * h);
  // The exact second derivative of the trajectory's (smoothed) position,
  // over the +-0.25 s its attitude is taken over, so the turn's centripetal
  // force and the bank agree, and the IMU integrates to the truth.
  const Eigen::Vector3d accel_world = trajectory.Acceleration(t);
  s.accel_mps2 = b.world_from_body.R.transpose() * (accel_world - Eigen::Vector3d(0, 0, -kGravityMps2));
  return s;
}

ImuErrors::ImuErrors(const ImuOptions& o, uint64_t seed) : o_(o), rng_(seed * 2654435761ULL + 17) {
  bg_ = Draw(o_.gyro_bias_sigma);
  ba_ = Draw(o_.accel_bias_sigma);
}

Eigen::Vector3d ImuErrors::Draw(double sigma) {
  const double x = sigma * n01_(rng_), y = sigma * n01_(rng_), z = sigma * n01_(rng_);
  return Eigen::Vector3d(x, y, z);
}

void ImuErrors::Apply(ImuSample* s) {
  // White noise of density D sampled at rate f: sigma D sqrt(f).
  s->gyro_radps += bg_ + Draw(o_.gyro_noise_density * std::sqrt(o_.rate_hz));
  s->accel_mps2 += ba_ + Draw(o_.accel_noise_density * std::sqrt(o_.rate_hz));
  const double dt = 1 / o_.rate_hz;
  bg_ += Draw(o_.gyro_bias_walk * std::sqrt(dt));
  ba_ += Draw(o_.accel_bias_walk * std::sqrt(dt));
}

std::vector<ImuSample> SimulateImu(const Trajectory& trajectory, const ImuOptions& o, double t0, double t1, double stamp_offset_s,
                                   uint64_t seed) {
  ImuErrors errors(o, seed);
  const double dt = 1 / o.rate_hz;
  std::vector<ImuSample> out;
  for (int k = 0;; ++k) {
    const double t = t0 + k * dt;
    if (t > t1 + 1e-9) break;
    ImuSample s = TrueImu(trajectory, t);
    errors.Apply(&s);
    s.timestamp = Timestamp::FromSeconds(t + stamp_offset_s);
    out.push_back(s);
  }
  return out;
}

}  // namespace touchdown::sim
