#include "modules/stamping/consistent_chain.h"

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace touchdown::stamping {
namespace {

// A nadir camera 120 m over rough ground, flying +y at 8 m/s, 5 frames/s,
// with small pitch and roll oscillations; 600 ground points as tracks.
struct Flight {
  std::vector<Eigen::Vector3d> points;
  double fx = 554.26;
  explicit Flight(unsigned seed = 1) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> x(-60, 60), y(-80, 400), z(0, 8);
    for (int i = 0; i < 3000; ++i) points.emplace_back(x(rng), y(rng), z(rng));
  }
  static Rigid3d Truth(double t) {
    const Eigen::Matrix3d down = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
    const Eigen::Matrix3d wobble = (Eigen::AngleAxisd(0.02 * std::sin(0.7 * t), Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(0.015 * std::cos(0.5 * t), Eigen::Vector3d::UnitY()))
                                       .toRotationMatrix();
    return Rigid3d(wobble * down, Eigen::Vector3d(0.5 * std::sin(0.2 * t), 8 * t, 120 + 0.8 * std::sin(0.3 * t)));
  }
  std::vector<std::pair<uint64_t, Eigen::Vector2d>> Observe(const Rigid3d& world_from_cam, double noise_px,
                                                            std::mt19937* rng) const {
    std::normal_distribution<double> n(0, noise_px / fx);
    std::vector<std::pair<uint64_t, Eigen::Vector2d>> obs;
    const Rigid3d cw = world_from_cam.Inverse();
    for (size_t i = 0; i < points.size(); ++i) {
      const Eigen::Vector3d Y = cw * points[i];
      if (Y.z() < 1) continue;
      const Eigen::Vector2d xy(Y.x() / Y.z(), Y.y() / Y.z());
      if (std::abs(xy.x()) > 320 / fx || std::abs(xy.y()) > 240 / fx) continue;
      obs.emplace_back(i, xy + Eigen::Vector2d(n(*rng), n(*rng)));
    }
    return obs;
  }
};

// The stamp: truth plus errors as the window's (seq120): centres wandering
// by 0.3 m and stepping by a few centimetres from solve to solve; rotation
// off by up to 0.08 deg about the axes the tracks fix, changing a little
// from frame to frame, and by a slow 0.01 deg wander about the one they
// cannot (the camera x axis, across this flight's motion).
Rigid3d Stamp(const Rigid3d& truth, double t, std::mt19937* rng) {
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d w(1.7e-4 * std::sin(0.3 * t), 1.4e-3 * std::sin(0.9 * t) + 5e-5 * n(*rng),
                          1.4e-3 * std::cos(0.6 * t) + 5e-5 * n(*rng));
  const Eigen::Vector3d dp = 0.3 * Eigen::Vector3d(std::sin(0.5 * t), std::cos(0.8 * t), std::sin(0.3 * t)) +
                             0.03 * Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
  return Rigid3d(truth.R * Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix(), truth.t + dp);
}

struct Worst {
  double rot_deg = 0, pos_m = 0;  // over the axes the tracks fix (camera y, z) and the centre
  double gauge_deg = 0;           // about the camera x axis
};

// Relative poses over 40-frame spans against the truth's.
Worst RelativeErrors(const std::vector<Rigid3d>& est, const std::vector<Rigid3d>& truth, int from) {
  Worst w;
  for (size_t r = from; r + 40 <= est.size(); r += 20) {
    for (size_t k = r + 1; k < r + 40; ++k) {
      const Rigid3d e = est[r].Inverse() * est[k], t = truth[r].Inverse() * truth[k];
      const Eigen::AngleAxisd d(t.R.transpose() * e.R);
      const Eigen::Vector3d v = d.axis() * d.angle() / kRadPerDeg;
      w.rot_deg = std::max(w.rot_deg, v.tail<2>().norm());
      w.gauge_deg = std::max(w.gauge_deg, std::abs(v.x()));
      w.pos_m = std::max(w.pos_m, (e.t - t.t).norm());
    }
  }
  return w;
}

Worst Fly(const ChainOptions& o, double noise_px, Worst* stamps = nullptr, bool tracks = true, bool velocities = true,
          int* fitted = nullptr) {
  Flight f;
  std::mt19937 rng(7);
  ConsistentChain chain(o, f.fx, Rigid3d());
  std::vector<Rigid3d> est, truth, stamp;
  const double dt = 0.2;
  for (int k = 0; k < 200; ++k) {
    const double t = k * dt;
    const Rigid3d T = Flight::Truth(t);
    auto obs = f.Observe(T, noise_px, &rng);
    if (!tracks) obs.clear();
    ConsistentChain::Input in;
    in.index = k;
    in.t = t;
    in.stamp = Stamp(T, t, &rng);
    in.obs = &obs;
    if (k > 0 && velocities) {
      in.has_disp = true;
      in.disp_from = k - 1;
      in.disp = T.t - Flight::Truth(t - dt).t;
    }
    const auto r = chain.Add(in);
    EXPECT_TRUE(r.pose.IsFinite());
    est.push_back(r.pose);
    truth.push_back(T);
    stamp.push_back(in.stamp);
  }
  if (stamps) *stamps = RelativeErrors(stamp, truth, 20);
  if (fitted) *fitted = chain.fitted();
  return RelativeErrors(est, truth, 20);
}

// With the default pull (60 s), its share of the stamps' error comes in:
// still 5x better than the stamps over a span.
TEST(ConsistentChain, ThePullTowardTheStampsCostsLittleConsistency) {
  Worst s;
  const Worst w = Fly(ChainOptions(), 0.2, &s);
  std::printf("pull 60 s: worst relative rotation %.4f deg (stamps %.4f), centre %.4f m (%.4f)\n", w.rot_deg, s.rot_deg,
              w.pos_m, s.pos_m);
  EXPECT_LT(w.rot_deg, s.rot_deg / 4);
  EXPECT_LT(w.pos_m, s.pos_m / 6);
}

// Noise on the tracks, 0.5 px, costs the relative rotation little.
TEST(ConsistentChain, TrackNoiseCostsLittle) {
  const Worst exact = Fly(ChainOptions(), 0.0), noisy = Fly(ChainOptions(), 0.5);
  EXPECT_LT(std::abs(noisy.rot_deg - exact.rot_deg), 0.015);
  EXPECT_LT(std::abs(noisy.pos_m - exact.pos_m), 0.01);
}

// No tracks (a textureless stretch): every frame predicted from the
// velocities and the stamps' increments, finite, the centre still the
// velocities'.
TEST(ConsistentChain, WithoutTracksItFollowsTheVelocitiesAndTheStampsIncrements) {
  Worst s;
  int fitted = -1;
  const Worst w = Fly(ChainOptions(), 0.2, &s, /*tracks=*/false, /*velocities=*/true, &fitted);
  EXPECT_EQ(fitted, 0);
  EXPECT_LT(w.pos_m, s.pos_m / 6);
  EXPECT_NEAR(w.rot_deg, s.rot_deg, 0.05);
}

// No GPS/INS displacement (velocities missing): the centre follows the
// stamps' increments, and the tracks are not fitted against baselines as
// poor as those (that made the rotation 1.6x worse than the stamps').
TEST(ConsistentChain, WithoutVelocitiesItFollowsTheStamps) {
  Worst s;
  int fitted = -1;
  const Worst w = Fly(ChainOptions(), 0.2, &s, /*tracks=*/true, /*velocities=*/false, &fitted);
  EXPECT_EQ(fitted, 0);
  EXPECT_NEAR(w.pos_m, s.pos_m, 0.1);
  EXPECT_NEAR(w.rot_deg, s.rot_deg, 0.05);
}

// A stamp that jumps (a window reset: 3 deg) is not followed by the fit;
// the chain stays finite and is back within the pull's reach.
TEST(ConsistentChain, AStampJumpKeepsTheChainFinite) {
  Flight f;
  std::mt19937 rng(3);
  ConsistentChain chain(ChainOptions(), f.fx, Rigid3d());
  for (int k = 0; k < 60; ++k) {
    const double t = k * 0.2;
    const Rigid3d T = Flight::Truth(t);
    const auto obs = f.Observe(T, 0.2, &rng);
    ConsistentChain::Input in;
    in.index = k;
    in.t = t;
    in.stamp = Stamp(T, t, &rng);
    if (k >= 30) in.stamp.R = in.stamp.R * Eigen::AngleAxisd(3 * kRadPerDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    in.obs = &obs;
    in.has_disp = k > 0;
    in.disp_from = k - 1;
    in.disp = T.t - Flight::Truth(t - 0.2).t;
    const auto r = chain.Add(in);
    ASSERT_TRUE(r.pose.IsFinite()) << k;
    if (k == 30) {
      EXPECT_FALSE(r.fitted) << "a 3 deg jump is past max_correction_deg";
    }
    if (k > 30) {
      EXPECT_LT(RotationAngleDeg(r.pose.R, T.R), 3.5) << k;
    }
  }
}

TEST(ConsistentChain, OptionsOutOfRangeAreRefusedByName) {
  ChainOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.follow_s = 0;
  EXPECT_NE(o.Validate().message().find("follow_s"), std::string::npos);
  o = ChainOptions();
  o.pairs = 0;
  EXPECT_NE(o.Validate().message().find("pairs"), std::string::npos);
  o = ChainOptions();
  o.pixel_sigma = std::nan("");
  EXPECT_NE(o.Validate().message().find("pixel_sigma"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::stamping
