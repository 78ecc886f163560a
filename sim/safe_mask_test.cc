#include "sim/safe_mask.h"

#include <gtest/gtest.h>

namespace touchdown::sim {
namespace {

HeightGrid Plane(double slope_deg, int n = 241, double s = 0.25) {
  HeightGrid g(n, n, 0, 0, s);
  const double k = std::tan(slope_deg * M_PI / 180);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) g.at(i, j) = static_cast<float>(100 + k * (0.6 * g.x(i) + 0.8 * g.y(j)));
  return g;
}

TEST(SafeMask, SlopeThresholdOnTiltedPlanes) {
  SafeMaskOptions o;
  for (double slope : {1.0, 3.5, 4.5, 10.0}) {
    const HeightGrid g = Plane(slope);
    EXPECT_NEAR(EvaluateSite(g, 30, 30, 5).slope_deg, slope, 1e-3);
    const Grid<uint8_t> m = ComputeSafeMask(g, o);
    int safe = 0, inside = 0;
    for (int j = 0; j < m.ny; ++j)
      for (int i = 0; i < m.nx; ++i) {
        if (m.x(i) < 5 || m.y(j) < 5 || m.x(i) > g.x_max() - 5 || m.y(j) > g.y_max() - 5) {
          EXPECT_EQ(m.at(i, j), 0) << "disc must lie inside the grid";
          continue;
        }
        ++inside;
        safe += m.at(i, j);
      }
    EXPECT_GT(inside, 100);
    EXPECT_EQ(safe, slope < 4 ? inside : 0) << "slope " << slope;
  }
}

TEST(SafeMask, RockAndRoughnessMakeSitesUnsafe) {
  HeightGrid g = Plane(1.0);
  // A 0.5 m rock at (30, 30): unsafe within ~5 m of it, safe far away.
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i) {
      const double r = std::hypot(g.x(i) - 30, g.y(j) - 30);
      if (r < 0.5) g.at(i, j) += static_cast<float>(0.5 * std::sqrt(1 - (r / 0.5) * (r / 0.5)));
    }
  const Grid<uint8_t> m = ComputeSafeMask(g, SafeMaskOptions());
  auto at = [&](double x, double y) { return m.at(static_cast<int>(x), static_cast<int>(y)); };
  EXPECT_EQ(at(30, 30), 0);
  EXPECT_EQ(at(33, 30), 0);
  EXPECT_EQ(at(45, 45), 1);
  EXPECT_GT(EvaluateSite(g, 30, 30, 5).max_residual_m, 0.3);
  // Rough ground (0.3 m bumps every 4 m) fails the RMS test.
  HeightGrid r = Plane(0.0);
  for (int j = 0; j < r.ny; ++j)
    for (int i = 0; i < r.nx; ++i) r.at(i, j) += static_cast<float>(0.25 * std::sin(r.x(i) * 2 * M_PI / 4) * std::sin(r.y(j) * 2 * M_PI / 4));
  const SiteStats s = EvaluateSite(r, 30, 30, 5);
  EXPECT_GT(s.rms_m, 0.1);
  EXPECT_EQ(ComputeSafeMask(r, SafeMaskOptions()).at(30, 30), 0);
}

TEST(SafeMask, PrefixSumStatisticsMatchBruteForce) {
  HeightGrid g(161, 161, 0, 0, 0.25);
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i) g.at(i, j) = static_cast<float>(50 + 0.03 * g.x(i) + 0.02 * std::sin(g.y(j)));
  SafeMaskOptions o;
  o.max_rms_m = 0.0141;  // right at this surface's RMS: some pass, some fail
  const Grid<uint8_t> m = ComputeSafeMask(g, o);
  for (int j = 6; j < m.ny - 6; ++j)
    for (int i = 6; i < m.nx - 6; ++i) {
      const SiteStats s = EvaluateSite(g, m.x(i), m.y(j), o.site_radius_m);
      const bool brute = s.slope_deg <= o.max_slope_deg && s.rms_m <= o.max_rms_m && s.max_residual_m <= o.max_obstacle_m;
      if (std::abs(s.rms_m - o.max_rms_m) > 1e-4) {
        EXPECT_EQ(m.at(i, j), brute ? 1 : 0) << i << "," << j << " rms " << s.rms_m;
      }
    }
}

TEST(SafeMask, OptionsValidation) {
  EXPECT_TRUE(SafeMaskOptions().Validate().ok());
  SafeMaskOptions o;
  o.site_radius_m = 0;
  EXPECT_NE(o.Validate().message().find("safe_mask.site_radius_m"), std::string::npos);
  o = {};
  o.max_slope_deg = 90;
  EXPECT_NE(o.Validate().message().find("safe_mask.max_slope_deg"), std::string::npos);
  o = {};
  o.max_rms_m = -1;
  EXPECT_NE(o.Validate().message().find("safe_mask.max_rms_m"), std::string::npos);
  o = {};
  o.resolution_m = 0;
  EXPECT_NE(o.Validate().message().find("safe_mask.resolution_m"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
