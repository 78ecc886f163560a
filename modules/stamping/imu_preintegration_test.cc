#include "modules/stamping/imu_preintegration.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "sim/imu.h"
#include "sim/trajectory.h"

namespace touchdown::stamping {
namespace {

const Eigen::Vector3d kG(0, 0, -kGravity);

// A body level and facing north in ENU: FRD x north, y east, z down.
Eigen::Matrix3d Level() {
  Eigen::Matrix3d R;
  R << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  return R;
}

std::vector<ImuSample> Samples(double t0, double t1, double rate, const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel) {
  std::vector<ImuSample> s;
  for (int k = 0; t0 + k / rate <= t1 + 1e-9; ++k) {
    ImuSample x;
    x.timestamp = Timestamp::FromSeconds(t0 + k / rate);
    x.gyro_radps = gyro;
    x.accel_mps2 = accel;
    s.push_back(x);
  }
  return s;
}

TEST(ImuPreintegration, AConstantRateSpinIsItsExponentialAndGravityHoldsItStill) {
  // Level, at rest, spinning at 0.3 rad/s about the vertical (body z down: -0.3).
  const Eigen::Vector3d w(0, 0, -0.3), f = Level().transpose() * (Eigen::Vector3d::Zero() - kG);
  ImuPreintegration pre(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  ASSERT_TRUE(pre.IntegrateBetween(Samples(10, 12, 200, w, f), 10, 12).ok());
  EXPECT_NEAR(pre.dt(), 2, 1e-12);
  EXPECT_LT((pre.dR() - ExpSO3(w * 2)).norm(), 1e-12);
  const Eigen::Matrix3d Rj = Level() * ExpSO3(w * 2);
  const auto r = pre.Residual(Level(), Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 2, 3), Rj, Eigen::Vector3d::Zero(),
                              Eigen::Vector3d(1, 2, 3), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  // A spin about the specific force's axis leaves it constant in the world: exact.
  EXPECT_LT(r.norm(), 1e-9) << r.transpose();
}

TEST(ImuPreintegration, AConstantAccelerationIsTheParabola) {
  const Eigen::Vector3d a_world(1.0, -0.5, 0.2), vi(8, 1, 0), pi(100, -50, 120);
  const Eigen::Matrix3d R = Level() * ExpSO3(Eigen::Vector3d(0.05, -0.03, 0.4));
  const Eigen::Vector3d f = R.transpose() * (a_world - kG);
  ImuPreintegration pre(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  ASSERT_TRUE(pre.IntegrateBetween(Samples(0, 3, 200, Eigen::Vector3d::Zero(), f), 0, 3).ok());
  const double T = 3;
  const Eigen::Vector3d vj = vi + a_world * T, pj = pi + vi * T + 0.5 * a_world * T * T;
  const auto r = pre.Residual(R, vi, pi, R, vj, pj, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_LT(r.norm(), 1e-9) << r.transpose();
  // A wrong end state shows: 1 cm off in position.
  EXPECT_NEAR(pre.Residual(R, vi, pi, R, vj, pj + Eigen::Vector3d(0.01, 0, 0), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero())
                  .tail<3>()
                  .norm(),
              0.01, 1e-9);
}

TEST(ImuPreintegration, ABiasUpdateToFirstOrderMatchesReintegrating) {
  // Turning and accelerating; integrated at biases b0, then predicted at b1 by
  // the Jacobians against integrating again at b1.
  std::vector<ImuSample> s;
  for (int k = 0; k <= 400; ++k) {
    ImuSample x;
    const double t = k / 200.0;
    x.timestamp = Timestamp::FromSeconds(t);
    x.gyro_radps = Eigen::Vector3d(0.1 * std::sin(t), 0.05, -0.3 + 0.1 * t);
    x.accel_mps2 = Eigen::Vector3d(0.5 * std::cos(2 * t), 0.8, -9.8 + 0.3 * t);
    s.push_back(x);
  }
  const Eigen::Vector3d bg0(0.001, -0.002, 0.0005), ba0(0.01, 0.02, -0.01);
  const Eigen::Vector3d bg1 = bg0 + Eigen::Vector3d(2e-4, -1e-4, 3e-4), ba1 = ba0 + Eigen::Vector3d(-3e-3, 2e-3, 1e-3);
  ImuPreintegration p0(ImuNoise{}, bg0, ba0), p1(ImuNoise{}, bg1, ba1);
  ASSERT_TRUE(p0.IntegrateBetween(s, 0, 2).ok());
  ASSERT_TRUE(p1.IntegrateBetween(s, 0, 2).ok());
  EXPECT_LT(LogSO3(p0.dR(bg1).transpose() * p1.dR()).norm(), 1e-6);
  EXPECT_LT((p0.dv(bg1, ba1) - p1.dv()).norm(), 1e-5);
  EXPECT_LT((p0.dp(bg1, ba1) - p1.dp()).norm(), 1e-5);
  // Without the correction the difference is far larger.
  EXPECT_GT((p0.dp() - p1.dp()).norm(), 1e-3);
}

TEST(ImuPreintegration, ItsCovarianceIsTheSpreadOfNoisyIntegrations) {
  ImuNoise n;
  n.gyro_noise_density = 1e-3;
  n.accel_noise_density = 1e-2;
  const double rate = 200, T = 1;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0, 1);
  Eigen::Matrix<double, 9, 9> scatter = Eigen::Matrix<double, 9, 9>::Zero();
  const Eigen::Vector3d w(0.1, 0, -0.3), f(0.5, 0.2, -9.8);
  ImuPreintegration clean(n, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  ASSERT_TRUE(clean.IntegrateBetween(Samples(0, T, rate, w, f), 0, T).ok());
  const int runs = 400;
  for (int r = 0; r < runs; ++r) {
    std::vector<ImuSample> s = Samples(0, T, rate, w, f);
    for (auto& x : s) {
      for (int i = 0; i < 3; ++i) {
        x.gyro_radps[i] += n.gyro_noise_density * std::sqrt(rate) * n01(rng);
        x.accel_mps2[i] += n.accel_noise_density * std::sqrt(rate) * n01(rng);
      }
    }
    ImuPreintegration p(n, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    ASSERT_TRUE(p.IntegrateBetween(s, 0, T).ok());
    Eigen::Matrix<double, 9, 1> e;
    e.head<3>() = LogSO3(clean.dR().transpose() * p.dR());
    e.segment<3>(3) = p.dv() - clean.dv();
    e.tail<3>() = p.dp() - clean.dp();
    scatter += e * e.transpose() / runs;
  }
  for (int i = 0; i < 9; ++i) {
    EXPECT_NEAR(std::sqrt(scatter(i, i)), std::sqrt(clean.covariance()(i, i)), 0.15 * std::sqrt(clean.covariance()(i, i))) << i;
  }
}

TEST(ImuPreintegration, TheSimulatorsImuIntegratesToItsTrajectory) {
  // The simulator's noise-free IMU on a climbing screw (8 m/s on an 80 m
  // circle, 1 m/s up), preintegrated over 2 s, against the trajectory's own
  // states: the two halves of issue 27's IMU agree.
  sim::FlightOptions f;
  f.pattern = sim::FlightOptions::Pattern::kScrew;
  f.radius_m = 80;
  f.climb_rate_mps = 1;
  f.attitude_wobble_deg = 0.3;
  auto traj = sim::Trajectory::Create(f, 120, 60);
  ASSERT_TRUE(traj.ok());
  sim::ImuOptions o;
  o.gyro_noise_density = o.accel_noise_density = 0;
  o.gyro_bias_sigma = o.accel_bias_sigma = o.gyro_bias_walk = o.accel_bias_walk = 0;
  const std::vector<ImuSample> s = sim::SimulateImu(*traj, o, 5, 30, 0, 1);
  ImuPreintegration pre(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  ASSERT_TRUE(pre.IntegrateBetween(s, 10, 12).ok());
  const sim::BodyState a = traj->At(10), b = traj->At(12);
  const auto r = pre.Residual(a.world_from_body.R, a.velocity, a.position, b.world_from_body.R, b.velocity, b.position,
                              Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  std::printf("preintegrated simulator IMU over 2 s of a screw: rotation %.2e rad, velocity %.2e m/s, position %.2e m\n",
              r.head<3>().norm(), r.segment<3>(3).norm(), r.tail<3>().norm());
  // 6e-8 rad, 0.67 mm/s, 0.70 mm: the midpoint rule over the acceleration's
  // kinks (the path's vertices every 31 ms, all turning the same way). Before
  // the trajectory's position was smoothed to match it: 3 mm/s and 2.5 cm
  // (and the forward hold of the samples: 9e-6 rad).
  EXPECT_LT(r.head<3>().norm(), 1e-6);
  EXPECT_LT(r.segment<3>(3).norm(), 2e-3);
  EXPECT_LT(r.tail<3>().norm(), 3e-3);
}

TEST(ImuPreintegration, GapsAndShortSamplesAreNamed) {
  std::vector<ImuSample> s = Samples(0, 1, 200, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, -9.8));
  ImuPreintegration a(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_NE(a.IntegrateBetween(s, 0.5, 1.5).message().find("the samples end at"), std::string::npos);
  ImuPreintegration b(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_NE(b.IntegrateBetween(s, -0.5, 0.5).message().find("no sample at or before"), std::string::npos);
  s.erase(s.begin() + 50, s.begin() + 100);  // a quarter-second gap
  ImuPreintegration c(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_NE(c.IntegrateBetween(s, 0.1, 0.9).message().find("a gap of"), std::string::npos);
  ImuPreintegration d(ImuNoise{}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  EXPECT_NE(d.IntegrateBetween(s, 0.6, 0.4).message().find("empty span"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::stamping
