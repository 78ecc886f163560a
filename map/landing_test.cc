#include "map/landing.h"

#include "map/test_points.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace touchdown::map {
namespace {

using testing::SurfacePoints;


TEST(Landing, IntegralImageSitesEqualBruteForceForRadius0To3) {
  MapOptions mo;
  mo.min_points_per_block = 1;
  ElevationMap map(mo);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  // Patchy coverage so some sites are incomplete.
  for (int k = 0; k < 12; ++k) {
    const double cx = 60 * u(rng), cy = 60 * u(rng);
    ASSERT_TRUE(map.Insert(SurfacePoints(cx, cy, cx + 12, cy + 9, 0.25, 0.03, [](double x, double y) { return 0.02 * x + 0.1 * std::sin(y); }, k), 0).ok());
  }
  for (int r = 0; r <= 3; ++r) {
    LandingCriteria c;
    c.site_radius_blocks = r;
    LandingScorer scorer(map, c);
    scorer.UpdateAll();
    int checked = 0, cross_differs = 0;
    for (const Block* b : map.Blocks()) {
      const SiteQuality* q = scorer.Quality(b->key);
      ASSERT_NE(q, nullptr);
      const LevelStats s = scorer.SiteStatsBruteForce(b->key);
      EXPECT_NEAR(q->unknown_fraction, 1 - s.known / s.total, 1e-9);
      const PlaneFit f = FitPlane(s, map.BlockCentre(b->key));
      // Radius >= 1: the worse of the square and the cross inside it.
      const PlaneFit fc = r > 0 ? FitPlane(scorer.SiteStatsBruteForce(b->key, true), map.BlockCentre(b->key)) : f;
      if (f.ok && fc.ok) {
        EXPECT_NEAR(q->slope_deg, std::max(f.slope_deg, fc.slope_deg), 1e-6);
        EXPECT_NEAR(q->rms_m, std::max(f.terrain_rms_m, fc.terrain_rms_m), 1e-6);
        if (r > 0 && std::abs(f.slope_deg - fc.slope_deg) > 1e-3) ++cross_differs;
      }
      ++checked;
    }
    EXPECT_GT(checked, 20);
    if (r > 0) {
      EXPECT_GT(cross_differs, 10);  // the cross is a window of its own
    }
  }
}

TEST(Landing, SlopeOfATiltedPlaneWithin0p1Deg) {
  MapOptions mo;
  ElevationMap map(mo);
  const double slope_deg = 3.0, k = std::tan(slope_deg * M_PI / 180);
  ASSERT_TRUE(map.Insert(SurfacePoints(0, 0, 30, 30, 0.2, 0.02, [&](double x, double y) { return 50 + k * (0.8 * x + 0.6 * y); }), 0).ok());
  LandingCriteria c;
  LandingScorer scorer(map, c);
  scorer.UpdateAll();
  const SiteQuality* q = scorer.Quality(map.KeyOf(15, 15));
  ASSERT_NE(q, nullptr);
  EXPECT_NEAR(q->slope_deg, slope_deg, 0.1);
  EXPECT_TRUE(q->candidate);  // 3 deg < 4 deg, smooth, complete
}

TEST(Landing, TheSiteIsTheTenMetreSquareCentredOnTheBlock) {
  // Flat ground with a step up beyond x = edge. The block [20, 25) has its
  // centre at 22.5 and its site reaches x = 27.5: a candidate when the step
  // is at 28 and not when it is at 27 (a 15 m site would fail on both). A
  // 0.5 m step splitting a block is fitted by the block's own plane (0.27 m
  // residual) and by the site's plane (RMS 0.09 m): only the bound on the
  // height above the site's plane sees it.
  for (const double step : {0.5, 1.0})
    for (const double edge : {27.0, 28.0}) {
      ElevationMap map({});
      auto st = map.Insert(SurfacePoints(0, 0, 50, 30, 0.2, 0.01, [&](double x, double) { return x > edge ? 10 + step : 10.0; }), 0);
      ASSERT_TRUE(st.ok());
      LandingScorer scorer(map, {});
      scorer.Update(*st);
      const SiteQuality* q = scorer.Quality(map.KeyOf(22, 12));
      ASSERT_NE(q, nullptr);
      EXPECT_EQ(q->candidate, edge > 27.5) << step << " m step at x = " << edge << ": site slope " << q->slope_deg
                                           << " deg, rms " << q->rms_m << ", obstacle " << q->obstacle_m;
      if (edge < 27.5 && step < 1) {  // (the 1 m step fails on RMS already)
        EXPECT_GT(q->obstacle_m, 0.8 * step);
      }
      // The block to the west (centre 17.5, site to 22.5) is clear either way.
      EXPECT_TRUE(scorer.Quality(map.KeyOf(17, 12))->candidate);
    }
}

TEST(Landing, CandidatesRespectEveryThresholdAndUpdateInPlace) {
  MapOptions mo;
  ElevationMap map(mo);
  // Flat ground 40 x 20 m with a 0.5 m rock at (32, 10) and a 10 deg slope beyond x = 40.
  auto ground = [](double x, double y) {
    double z = x < 40 ? 20.0 : 20.0 + std::tan(10 * M_PI / 180) * (x - 40);
    if (std::hypot(x - 32, y - 10) < 0.4) z += 0.5;
    return z;
  };
  auto st = map.Insert(SurfacePoints(0, 0, 60, 20, 0.2, 0.02, ground), 0);
  ASSERT_TRUE(st.ok());
  LandingCriteria c;
  LandingScorer scorer(map, c);
  scorer.Update(*st);
  const auto cands = scorer.Candidates();
  ASSERT_FALSE(cands.empty());
  for (size_t i = 1; i < cands.size(); ++i) EXPECT_LE(cands[i - 1].score, cands[i].score);  // best first
  for (const auto& cand : cands) {
    const Eigen::Vector2d centre = map.BlockCentre(cand.key);
    EXPECT_GT(std::abs(centre.x() - 32), 5.0) << "a site holding the rock is not a candidate";
    EXPECT_LT(centre.x(), 40.0) << "no candidate on the 10 deg slope";
    EXPECT_GE(centre.x(), 5.0) << "edge sites are incomplete";
  }
  ASSERT_TRUE(scorer.Quality(map.KeyOf(32, 10)) != nullptr);
  EXPECT_GT(scorer.Quality(map.KeyOf(32, 10))->obstacle_m, 0.3);
  EXPECT_GT(scorer.Quality(map.KeyOf(50, 10))->slope_deg, 8.0);
  const size_t before = scorer.candidate_count();
  // New data: a 1 m box appears at (12, 10) — its sites drop out, in place.
  PointBatch box = SurfacePoints(11, 9, 13, 11, 0.2, 0.02, [](double, double) { return 21.0; }, 9);
  st = map.Insert(box, 5000);  // stale blocks are reset: the scene changed
  ASSERT_TRUE(st.ok());
  scorer.Update(*st);
  EXPECT_LT(scorer.candidate_count(), before);
  const auto best = scorer.BestNear({20, 10}, 30);
  ASSERT_TRUE(best.has_value());
  EXPECT_GE(best->score, cands.front().score - 1e-12);
}

TEST(Landing, CriteriaValidation) {
  EXPECT_TRUE(LandingCriteria().Validate().ok());
  LandingCriteria c;
  c.site_radius_blocks = -1;
  EXPECT_NE(c.Validate().message().find("landing.site_radius_blocks"), std::string::npos);
  c = {};
  c.max_slope_deg = 0;
  EXPECT_NE(c.Validate().message().find("landing.max_slope_deg"), std::string::npos);
  c = {};
  c.w_rms = -1;
  EXPECT_FALSE(c.Validate().ok());
}

TEST(PlaneFit, TerrainRmsTakesOutTheMeasurementNoise) {
  MapOptions o;
  ElevationMap map(o);
  // A flat plane measured with 8 cm noise: the weighted residual is the noise; the terrain's is ~0.
  ASSERT_TRUE(map.Insert(SurfacePoints(0, 0, 5, 5, 0.25, 0.08, [](double, double) { return 1.0; }, 3), 0).ok());
  const Block* b = map.Find(map.KeyOf(2.5, 2.5));
  ASSERT_NE(b, nullptr);
  const PlaneFit f = FitPlane(b->levels[0].Stats(), map.BlockCentre(b->key));
  ASSERT_TRUE(f.ok);
  EXPECT_GT(f.rms_m, 0.06);
  EXPECT_LT(f.rms_m, 0.10);
  EXPECT_LT(f.terrain_rms_m, 0.03);
  // A real 0.1 m-amplitude undulation survives the correction.
  ElevationMap wavy(o);
  ASSERT_TRUE(wavy.Insert(SurfacePoints(0, 0, 5, 5, 0.25, 0.02, [](double x, double) { return 0.14 * std::sin(2 * x); }, 4), 0).ok());
  const Block* c = wavy.Find(wavy.KeyOf(2.5, 2.5));
  const PlaneFit g = FitPlane(c->levels[0].Stats(), wavy.BlockCentre(c->key));
  EXPECT_NEAR(g.terrain_rms_m, g.rms_m, 0.01);
  EXPECT_GT(g.terrain_rms_m, 0.05);
}

}  // namespace
}  // namespace touchdown::map
