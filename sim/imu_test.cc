#include "sim/imu.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <unistd.h>

#include <gtest/gtest.h>

#include "modules/capture/sequence.h"
#include "sim/trajectory.h"

namespace touchdown::sim {
namespace {

Trajectory Flight(FlightOptions::Pattern pattern) {
  FlightOptions f;
  f.pattern = pattern;
  f.radius_m = 80;
  f.speed_mps = 8;
  f.attitude_wobble_deg = 0;  // the closed forms below hold for the bare pattern
  auto t = Trajectory::Create(f, 120, 60);
  EXPECT_TRUE(t.ok()) << t.status().message();
  return *t;
}

TEST(Imu, AStraightLevelFlightReadsGravityAndNoRate) {
  const Trajectory line = Flight(FlightOptions::Pattern::kLine);
  for (double t : {1.0, 10.0, 30.0}) {
    const ImuSample s = TrueImu(line, t);
    EXPECT_LT(s.gyro_radps.norm(), 1e-6) << t;
    EXPECT_NEAR(s.accel_mps2.z(), -kGravityMps2, 1e-4) << t;  // body z is down
    EXPECT_LT(s.accel_mps2.head<2>().norm(), 1e-4) << t;
  }
}

TEST(Imu, AConstantRateTurnReadsItsRateAndTheCentripetalForce) {
  // The screw: 8 m/s on an 80 m circle, 0.1 rad/s, 0.8 m/s^2 towards the centre.
  const Trajectory screw = Flight(FlightOptions::Pattern::kScrew);
  for (double t : {10.0, 20.0, 40.0}) {
    const ImuSample s = TrueImu(screw, t);
    EXPECT_NEAR(s.gyro_radps.norm(), 0.1, 2e-3) << t;
    EXPECT_NEAR(s.accel_mps2.norm(), std::hypot(kGravityMps2, 0.8), 2e-2) << t;
    // The rate is about the world's vertical.
    const Eigen::Vector3d w_world = screw.At(t).world_from_body.R * s.gyro_radps;
    EXPECT_GT(std::abs(w_world.z()), 0.99 * w_world.norm()) << t;
  }
}

TEST(Imu, APathNotFlownNorthStartsAndEndsWithoutAHeadingJump) {
  // Held before the start and after the end, the heading was north: a screw
  // (starting east) or a line flown at 45 deg read a rate of up to 785 rad/s
  // there, and the sequence's own reader refused its imu.csv.
  FlightOptions f;
  f.speed_mps = 8;
  f.attitude_wobble_deg = 0;
  for (const auto& [pattern, heading] : {std::pair{FlightOptions::Pattern::kScrew, 0.0}, {FlightOptions::Pattern::kLine, 45.0}}) {
    f.pattern = pattern;
    f.heading_deg = heading;
    auto tr = Trajectory::Create(f, 120, 20);
    ASSERT_TRUE(tr.ok()) << tr.status().message();
    for (double t = -2; t < 22; t += 0.005) {
      const ImuSample s = TrueImu(*tr, t);
      // The start's step to 8 m/s smoothed over +-0.25 s is 32 m/s^2; the
      // screw's bank comes in over those 0.5 s (it stepped to 4.7 deg: ~16 rad/s in one sample).
      EXPECT_LT(s.gyro_radps.norm(), 1) << static_cast<int>(pattern) << " at " << t;
      EXPECT_LT(s.accel_mps2.norm(), 50) << static_cast<int>(pattern) << " at " << t;
    }
    // The heading held before the start is the path's first.
    EXPECT_NEAR(tr->At(-1).yaw, tr->At(1).yaw, pattern == FlightOptions::Pattern::kScrew ? 0.15 : 1e-6);
  }
}

TEST(Imu, NoiseHasItsDensityAndTheBiasesWalk) {
  const Trajectory line = Flight(FlightOptions::Pattern::kLine);
  ImuOptions o;
  o.gyro_bias_sigma = o.accel_bias_sigma = 0;
  o.gyro_bias_walk = o.accel_bias_walk = 0;
  const std::vector<ImuSample> s = SimulateImu(line, o, 1, 51, 1000, 3);  // after the start's step to 8 m/s
  ASSERT_EQ(s.size(), 10001u);
  EXPECT_NEAR(s.front().timestamp.seconds(), 1001, 1e-9);
  double g2 = 0, a2 = 0;
  for (const auto& x : s) {
    g2 += x.gyro_radps.squaredNorm();
    a2 += (x.accel_mps2 - Eigen::Vector3d(0, 0, -kGravityMps2)).squaredNorm();
  }
  const double n = 3.0 * static_cast<double>(s.size());
  EXPECT_NEAR(std::sqrt(g2 / n), o.gyro_noise_density * std::sqrt(o.rate_hz), 0.03 * o.gyro_noise_density * std::sqrt(o.rate_hz));
  EXPECT_NEAR(std::sqrt(a2 / n), o.accel_noise_density * std::sqrt(o.rate_hz), 0.03 * o.accel_noise_density * std::sqrt(o.rate_hz));
  // Bias walk alone: the gyro's drift over 50 s, pooled over axes and seeds, is walk * sqrt(50).
  ImuOptions w;
  w.gyro_noise_density = w.accel_noise_density = 0;
  w.gyro_bias_sigma = w.accel_bias_sigma = 0;
  double d2 = 0;
  int m = 0;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const std::vector<ImuSample> b = SimulateImu(line, w, 1, 51, 0, seed);
    d2 += (b.back().gyro_radps - b.front().gyro_radps).squaredNorm();
    m += 3;
  }
  EXPECT_NEAR(std::sqrt(d2 / m), w.gyro_bias_walk * std::sqrt(50.0), 0.3 * w.gyro_bias_walk * std::sqrt(50.0));
}

TEST(Imu, ImuCsvRoundTripsAndBadRowsAreNamed) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("td_imu_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::vector<ImuSample> s = SimulateImu(Flight(FlightOptions::Pattern::kScrew), ImuOptions{}, 0, 1, 1000, 5);
  ASSERT_TRUE(WriteImuCsv((dir / "imu.csv").string(), s).ok());
  const auto back = ReadImuCsv((dir / "imu.csv").string());
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_EQ(back->size(), s.size());
  for (size_t k = 0; k < s.size(); ++k) {
    EXPECT_EQ((*back)[k].timestamp.ns / 1000, s[k].timestamp.ns / 1000);
    EXPECT_LT(((*back)[k].gyro_radps - s[k].gyro_radps).norm(), 1e-9 * (1 + s[k].gyro_radps.norm()));  // 10 significant digits
    EXPECT_LT(((*back)[k].accel_mps2 - s[k].accel_mps2).norm(), 1e-8);
  }
  const std::string header = "timestamp_s,gx_radps,gy_radps,gz_radps,ax_mps2,ay_mps2,az_mps2\n";
  for (const auto& [body, expect] : std::vector<std::pair<std::string, std::string>>{
           {"1.0,0,0,0,0,0,-9.8\n0.5,0,0,0,0,0,-9.8\n", "line 3: timestamp not after"},
           {"1.0,0,0,nan,0,0,-9.8\n", "line 2: expected 7 finite numbers"},
           {"1.0,0,0,0,0,-9.8\n", "line 2: expected 7 finite numbers"},
           {"1.0,500,0,0,0,0,-9.8\n", "line 2: rate beyond"}}) {
    std::ofstream((dir / "bad.csv").string()) << header << body;
    const auto r = ReadImuCsv((dir / "bad.csv").string());
    ASSERT_FALSE(r.ok()) << body;
    EXPECT_NE(r.status().message().find(expect), std::string::npos) << r.status().message();
  }
  std::ofstream((dir / "bad.csv").string()) << "t,gx\n";
  EXPECT_NE(ReadImuCsv((dir / "bad.csv").string()).status().message().find("line 1: header"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace touchdown::sim
