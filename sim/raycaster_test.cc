#include "sim/raycaster.h"

#include <random>

#include <gtest/gtest.h>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "sim/noise.h"
#include "sim/renderer.h"

namespace touchdown::sim {
namespace {

// z = a x + b y + c exactly representable by a bilinear grid.
HeightGrid TiltedPlane(double a, double b, double c, int n = 801, double s = 0.25) {
  HeightGrid g(n, n, -0.5 * (n - 1) * s, -0.5 * (n - 1) * s, s);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) g.at(i, j) = static_cast<float>(a * g.x(i) + b * g.y(j) + c);
  return g;
}

TEST(Raycaster, DepthOfTiltedPlaneEqualsAnalyticRayPlaneDepth) {
  const double a = 0.12, b = -0.07, c = 3.0;
  const HeightGrid g = TiltedPlane(a, b, c);
  const Raycaster rc(g);
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(64, 48, 60);
  const Rigid3d world_from_cam(EnuFromNed() * NedFromBody(0.1, -0.05, 0.7) *
                                   (Eigen::Matrix3d() << 0, -1, 0, 1, 0, 0, 0, 0, 1).finished(),
                               Eigen::Vector3d(2, -3, 60));
  // Plane n.x = c with n = (-a, -b, 1).
  const Eigen::Vector3d n(-a, -b, 1);
  double worst = 0;
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      const Eigen::Vector3d dir = world_from_cam.R * cam.Unproject({double(u), double(v)});
      const double t_true = (c - n.dot(world_from_cam.t)) / n.dot(dir);
      const auto t = rc.Intersect(world_from_cam.t, dir, 1e-3, 1e6);
      ASSERT_TRUE(t.has_value()) << u << "," << v;
      worst = std::max(worst, std::abs(*t - t_true) / t_true);
    }
  EXPECT_LT(worst, 1e-4);
}

// Brute force: march in tiny steps and bisect at the first sign change of
// z(t) - h(x(t), y(t)).
std::optional<double> MarchReference(const HeightGrid& g, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double prev_t = 0;
  auto f = [&](double t) {
    const Eigen::Vector3d p = o + t * d;
    if (!g.Contains(p.x(), p.y())) return 1.0;
    return p.z() - g.Bilinear(p.x(), p.y());
  };
  for (double t = 0.0; t < 400; t += 0.002) {
    if (f(t) <= 0) {
      double lo = prev_t, hi = t;
      for (int k = 0; k < 60; ++k) {
        const double m = 0.5 * (lo + hi);
        (f(m) <= 0 ? hi : lo) = m;
      }
      return hi;
    }
    prev_t = t;
  }
  return std::nullopt;
}

TEST(Raycaster, MatchesBruteForceMarchingOnRoughTerrainWithWalls) {
  const int n = 257;
  HeightGrid g(n, n, 0, 0, 0.25);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      double z = 3 * Fbm(g.x(i) / 20, g.y(j) / 20, 4, 0.5, 9);
      if (g.x(i) > 20 && g.x(i) < 26 && g.y(j) > 10 && g.y(j) < 50) z += 8;  // a building
      g.at(i, j) = static_cast<float>(z);
    }
  const Raycaster rc(g);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  int hits = 0;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d o(32 + 10 * u(rng), 32 + 10 * u(rng), 25 + 5 * u(rng));
    const Eigen::Vector3d d = Eigen::Vector3d(0.9 * u(rng), 0.9 * u(rng), -1).normalized();
    const auto ref = MarchReference(g, o, d);
    const auto t = rc.Intersect(o, d, 1e-3, 1e6);
    ASSERT_EQ(ref.has_value(), t.has_value()) << k;
    if (ref) {
      EXPECT_NEAR(*t, *ref, 1e-4) << k;
      ++hits;
    }
  }
  EXPECT_GT(hits, 200);
}

TEST(Raycaster, RaysThatMissReturnNothing) {
  const HeightGrid g = TiltedPlane(0, 0, 0, 101);
  const Raycaster rc(g);
  EXPECT_FALSE(rc.Intersect({0, 0, 10}, {0, 0, 1}, 0, 1e6).has_value());     // looking up
  EXPECT_FALSE(rc.Intersect({0, 0, 10}, {1, 0, 0}, 0, 1e6).has_value());     // horizontal
  EXPECT_FALSE(rc.Intersect({500, 0, 10}, {0, 0, -1}, 0, 1e6).has_value());  // outside the grid
  EXPECT_NEAR(*rc.Intersect({1, 2, 10}, {0, 0, -1}, 0, 1e6), 10.0, 1e-9);
}

}  // namespace
}  // namespace touchdown::sim
