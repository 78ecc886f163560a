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

TEST(Landing, SlopeSigmaIsCalibratedForIndependentNoise) {
  // 200 noisy tilted planes: the plane fit's slope sigma (points
  // independent) against the scatter of the fitted slopes.
  const double slope_deg = 3.0, k = std::tan(slope_deg * M_PI / 180);
  double sum2 = 0, sigma = 0;
  const int runs = 200;
  for (int run = 0; run < runs; ++run) {
    ElevationMap map({});
    ASSERT_TRUE(map.Insert(SurfacePoints(0, 0, 20, 20, 0.25, 0.05, [&](double x, double) { return 5 + k * x; }, 100 + run), 0).ok());
    LandingScorer scorer(map, {});
    const BlockKey key = map.KeyOf(10, 10);
    const PlaneFit f = FitPlane(scorer.SiteStatsBruteForce(key), map.BlockCentre(key));
    ASSERT_TRUE(f.ok);
    sum2 += (f.slope_deg - slope_deg) * (f.slope_deg - slope_deg);
    sigma += f.slope_sigma_deg / runs;
  }
  const double scatter = std::sqrt(sum2 / runs);
  EXPECT_NEAR(scatter / sigma, 1.0, 0.15) << "scatter " << scatter << " deg, predicted " << sigma << " deg";
}

TEST(Landing, SlopeMarginGrowsWithNoiseAndCorrelation) {
  // A 3.7 deg plane: a candidate on precise points; with 0.1 m points whose
  // errors are taken as correlated over 2 m, the margin (2 sigma) takes it
  // past 4 deg; no margin, or independent errors, keep it.
  const double k = std::tan(3.7 * M_PI / 180);
  auto quality = [&](double sigma, double margin, double correlation_m) {
    ElevationMap map({});
    EXPECT_TRUE(map.Insert(SurfacePoints(0, 0, 20, 20, 0.125, sigma, [&](double x, double) { return 5 + k * x; }, 3), 0).ok());
    LandingCriteria c;
    c.slope_margin_sigmas = margin;
    c.error_correlation_m = correlation_m;
    c.obstacle_margin_sigmas = 0;  // the slope's margin alone (0.1 m points cannot vouch for 0.3 m rocks at 3 sigma)
    LandingScorer scorer(map, c);
    scorer.UpdateAll();
    return *scorer.Quality(map.KeyOf(10, 10));
  };
  const SiteQuality precise = quality(0.005, 2, 2), noisy = quality(0.1, 2, 2);
  EXPECT_TRUE(precise.candidate) << precise.slope_deg << " + 2 x " << precise.slope_sigma_deg;
  EXPECT_FALSE(noisy.candidate) << noisy.slope_deg << " + 2 x " << noisy.slope_sigma_deg;
  EXPECT_GT(noisy.slope_sigma_deg, 10 * precise.slope_sigma_deg);
  EXPECT_TRUE(quality(0.1, 0, 2).candidate);
  const SiteQuality independent = quality(0.1, 2, 0);
  // Correlated over 2 m with 64 points per square metre: 16 times the independent sigma.
  EXPECT_NEAR(noisy.slope_sigma_deg / independent.slope_sigma_deg, 16.0, 0.5);
}

TEST(Landing, IndependentReferencesShrinkTheSlopeMargin) {
  // The same 64 points per square metre on a 2 deg plane, once as one batch
  // and once as four (four references, independent errors): each cell counts
  // the batches it fused, and the correlated-error sigma of four references
  // is half that of one (sqrt(64) vs sqrt(64 / 4) samples per L^2).
  const double k = std::tan(2.0 * M_PI / 180);
  auto plane = [&](double x, double) { return 5 + k * x; };
  auto sigma_of = [&](const std::vector<PointBatch>& batches) {
    ElevationMap map({});
    for (const PointBatch& b : batches) EXPECT_TRUE(map.Insert(b, 0).ok());
    LandingScorer scorer(map, {});
    scorer.UpdateAll();
    const SiteQuality* q = scorer.Quality(map.KeyOf(10, 10));
    EXPECT_NE(q, nullptr);
    return q ? q->slope_sigma_deg : 0.0;
  };
  const double one = sigma_of({SurfacePoints(0, 0, 20, 20, 0.125, 0.05, plane, 3)});
  std::vector<PointBatch> four;
  for (uint64_t seed = 4; seed < 8; ++seed) four.push_back(SurfacePoints(0, 0, 20, 20, 0.25, 0.05, plane, seed));
  EXPECT_NEAR(sigma_of(four) / one, 0.5, 0.05) << "one reference " << one << " deg";
  // A cell's batch count restarts when a gross conflict resets it.
  ElevationMap map({});
  for (const PointBatch& b : four) ASSERT_TRUE(map.Insert(b, 0).ok());
  const Block* blk = map.Find(map.KeyOf(10, 10));
  ASSERT_NE(blk, nullptr);
  EXPECT_EQ(blk->levels[0].cells[0].batches, 4);
  ASSERT_TRUE(map.Insert(SurfacePoints(0, 0, 20, 20, 0.25, 0.05, [](double, double) { return 50.0; }, 9), 0).ok());
  EXPECT_EQ(blk->levels[0].cells[0].batches, 1);
}

TEST(Landing, ObstaclesOutsideTheLandingDiscDoNotBlockIt) {
  // Flat ground, one 0.5 m rock. The block [20, 25) x [10, 15) has its site
  // centred on (22.5, 12.5): a rock in the site square's corner (6 m from
  // the centre) is outside the 5 m disc the vehicle needs, one 3 m away is not.
  for (const double dx : {4.3, 3.0}) {
    const double rx = 22.5 + dx, ry = 12.5 + (dx > 4 ? 4.3 : 0.0);
    ElevationMap map({});
    auto st = map.Insert(SurfacePoints(0, 0, 50, 30, 0.2, 0.01, [&](double x, double y) {
                           return std::hypot(x - rx, y - ry) < 0.35 ? 10.5 : 10.0;
                         }), 0);
    ASSERT_TRUE(st.ok());
    LandingScorer scorer(map, {});
    scorer.Update(*st);
    const SiteQuality* q = scorer.Quality(map.KeyOf(22, 12));
    ASSERT_NE(q, nullptr);
    EXPECT_EQ(q->candidate, dx > 4) << "rock at (" << rx << ", " << ry << "): obstacle " << q->obstacle_m;
  }
}

TEST(Landing, CoarselyResolvedBlocksCannotVouchForASite) {
  // The same flat ground seen in 0.2 m pixels (the finest level resolves
  // it), in 0.3 m pixels (they never reach the 0.25 m cells: the 0.5 m level
  // is chosen and nothing could find a 0.3 m rock) and in 0.3 m pixels with
  // the resolution rule off.
  struct Case {
    float footprint;
    double min_fine;
    int level;
    bool candidate;
  };
  for (const Case& c : {Case{0.2f, 0.5, 0, true}, Case{0.3f, 0.5, 1, false}, Case{0.3f, 0.0, 1, true}}) {
    ElevationMap map({});
    PointBatch b = SurfacePoints(0, 0, 40, 30, 0.1, 0.01, [](double, double) { return 10.0; });
    for (TerrainPoint& p : b.points) p.footprint_m = c.footprint;
    auto st = map.Insert(b, 0);
    ASSERT_TRUE(st.ok());
    LandingCriteria lc;
    lc.min_fine_known_fraction = c.min_fine;
    LandingScorer scorer(map, lc);
    scorer.Update(*st);
    const Block* blk = map.Find(map.KeyOf(22, 12));
    ASSERT_NE(blk, nullptr);
    EXPECT_EQ(blk->chosen_level, c.level);
    const SiteQuality* q = scorer.Quality(map.KeyOf(22, 12));
    EXPECT_EQ(q->candidate, c.candidate) << c.footprint << " m pixels";
    if (!c.candidate) {
      EXPECT_DOUBLE_EQ(q->unknown_fraction, 1.0);
    }
  }
}

TEST(Landing, HeightDiscontinuitiesRuleOutTheirSites) {
  // Flat precise ground; a few edge points (a tree's rim, whose heights the
  // depth could not give) at (32, 12): they are not fused (the elevation
  // there stays the ground's) but every site whose square holds them fails.
  ElevationMap map({});
  PointBatch b = SurfacePoints(0, 0, 50, 30, 0.2, 0.01, [](double, double) { return 10.0; });
  for (int k = 0; k < 5; ++k) {
    TerrainPoint p;
    p.xyz = Eigen::Vector3f(32.0f + 0.1f * k, 12.0f, 25.0f);
    p.var_z = 1;
    p.edge = true;
    b.points.push_back(p);
  }
  auto st = map.Insert(b, 0);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->edge_points, 5u);
  EXPECT_NEAR(map.Cell(32.1, 12.0, 0).z, 10.0, 0.05);
  LandingScorer scorer(map, {});
  scorer.Update(*st);
  for (const Block* blk : map.Blocks()) {
    const SiteQuality* q = scorer.Quality(blk->key);
    const Eigen::Vector2d c = map.BlockCentre(blk->key);
    const bool holds = std::abs(c.x() - 32.2) < 5 && std::abs(c.y() - 12) < 5;
    EXPECT_EQ(q->edge_cells > 0, holds) << c.transpose();
    if (holds) {
      EXPECT_FALSE(q->candidate) << c.transpose();
    }
  }
  EXPECT_TRUE(scorer.Quality(map.KeyOf(17, 12))->candidate);
  // The brute-force site statistics count the same edges.
  const BlockKey k = map.KeyOf(32, 12);
  EXPECT_NEAR(scorer.SiteStatsBruteForce(k).edges, scorer.Quality(k)->edge_cells, 1e-9);
}

TEST(Landing, NoisyFineCellsDoNotRaiseObstacles) {
  // Precise ground, one fine cell per point, except one cell measured by a
  // single 0.15 m point reading 0.45 m high: too noisy to tell a rock, it
  // counts only through its 0.5 m parent (where the good points outweigh it).
  auto run = [](double obstacle_cell_sigma_m) {
    MapOptions mo;
    mo.obstacle_cell_sigma_m = obstacle_cell_sigma_m;
    ElevationMap map(mo);
    PointBatch b = SurfacePoints(0, 0, 40, 30, 0.25, 0.01, [](double, double) { return 10.0; });
    for (TerrainPoint& p : b.points)
      if (std::abs(p.xyz.x() - 22.625f) < 0.01f && std::abs(p.xyz.y() - 12.625f) < 0.01f) {
        p.xyz.z() += 0.45f;
        p.var_z = 0.15f * 0.15f;
      }
    auto st = map.Insert(b, 0);
    EXPECT_TRUE(st.ok());
    LandingScorer scorer(map, {});
    scorer.Update(*st);
    return *scorer.Quality(map.KeyOf(22, 12));
  };
  const SiteQuality q = run(0.1), strict = run(0.2);
  EXPECT_TRUE(q.candidate) << "obstacle " << q.obstacle_m;
  EXPECT_LT(q.obstacle_m, 0.1);
  EXPECT_FALSE(strict.candidate);
  EXPECT_GT(strict.obstacle_m, 0.4);
}

// Issue 22: a site just under the obstacle limit with a large sigma is
// refused. A 0.24 m rock (1 m across) 2 m from the site's centre on flat
// ground: on 1 cm points it passes (0.24 m + 3 x ~1 cm); on 3 cm points the
// margin takes the rock's cells past 0.3 m; without the margin both pass.
TEST(Landing, ASiteJustUnderTheObstacleLimitWithALargeSigmaIsRefused) {
  auto run = [](double sigma, double margin) {
    ElevationMap map({});
    auto st = map.Insert(SurfacePoints(0, 0, 40, 30, 0.125, sigma, [](double x, double y) {
                           return std::hypot(x - 24.5, y - 12.5) < 0.5 ? 10.24 : 10.0;
                         }), 0);
    EXPECT_TRUE(st.ok());
    LandingCriteria c;
    c.obstacle_margin_sigmas = margin;
    LandingScorer scorer(map, c);
    scorer.Update(*st);
    return *scorer.Quality(map.KeyOf(22, 12));
  };
  const SiteQuality precise = run(0.01, 3), noisy = run(0.03, 3), no_margin = run(0.03, 0);
  EXPECT_TRUE(precise.candidate) << precise.obstacle_m << " + 3 x " << precise.obstacle_sigma_m << " = " << precise.obstacle_bound_m;
  EXPECT_NEAR(precise.obstacle_m, 0.24, 0.03);
  EXPECT_FALSE(noisy.candidate) << noisy.obstacle_m << " + 3 x " << noisy.obstacle_sigma_m << " = " << noisy.obstacle_bound_m;
  EXPECT_GT(noisy.obstacle_bound_m, 0.3);
  EXPECT_NEAR(noisy.obstacle_m, 0.24, 0.1);
  // Each 0.25 m cell fuses 4 points of the one reference: its sigma is the points' own, not half of it.
  EXPECT_NEAR(noisy.obstacle_sigma_m, 0.03, 0.01);
  EXPECT_TRUE(no_margin.candidate) << no_margin.obstacle_m;
  EXPECT_EQ(no_margin.obstacle_bound_m, no_margin.obstacle_m);
}

// The stamps' tilt error is common to a reference's points: the slope sigma
// adds it, and sites already certified on a smaller one are rescored.
TEST(Landing, ThePoseTiltSigmaWidensTheSlopeMarginOfSitesAlreadyScored) {
  const double k = std::tan(3.3 * M_PI / 180);
  ElevationMap map({});
  auto st = map.Insert(SurfacePoints(0, 0, 20, 20, 0.125, 0.005, [&](double x, double) { return 5 + k * x; }, 3), 0);
  ASSERT_TRUE(st.ok());
  LandingScorer scorer(map, {});
  scorer.Update(*st);
  const SiteQuality before = *scorer.Quality(map.KeyOf(10, 10));
  EXPECT_TRUE(before.candidate) << before.slope_deg << " + 3 x " << before.slope_sigma_deg;
  EXPECT_EQ(scorer.candidate_count(), scorer.Candidates().size());
  const size_t candidates = scorer.candidate_count();
  scorer.SetPoseTiltSigma(0.25);  // one reference: 3.3 + 3 x 0.25 > 4
  const SiteQuality after = *scorer.Quality(map.KeyOf(10, 10));
  EXPECT_FALSE(after.candidate) << after.slope_deg << " + 3 x " << after.slope_sigma_deg;
  EXPECT_NEAR(after.slope_sigma_deg, std::hypot(before.slope_sigma_deg, 0.25), 1e-6);
  EXPECT_LT(scorer.candidate_count(), candidates);
  scorer.SetPoseTiltSigma(NAN);  // ignored, never a NaN in the scores
  EXPECT_DOUBLE_EQ(scorer.pose_tilt_sigma_deg(), 0.25);
  EXPECT_TRUE(std::isfinite(scorer.Quality(map.KeyOf(10, 10))->slope_sigma_deg));
}

// A cell's sigma counts each reference once: its points share the stamp.
TEST(Landing, CellSigmaCountsEachReferenceOnce) {
  MapCell one;
  one.w = static_cast<float>(16 / (0.04 * 0.04));  // 16 points of 4 cm
  one.points = 16;
  one.batches = 1;
  EXPECT_NEAR(CellSigma(one), 0.04, 1e-6);
  MapCell sixteen = one;
  sixteen.batches = 16;  // one point from each of 16 references: independent
  EXPECT_NEAR(CellSigma(sixteen), 0.01, 1e-6);
  EXPECT_TRUE(std::isinf(CellSigma(MapCell{})));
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
  c = {};
  c.slope_margin_sigmas = -1;
  EXPECT_NE(c.Validate().message().find("landing.slope_margin_sigmas"), std::string::npos);
  c = {};
  c.error_correlation_m = NAN;
  EXPECT_NE(c.Validate().message().find("landing.error_correlation_m"), std::string::npos);
  c = {};
  c.obstacle_margin_sigmas = 11;
  EXPECT_NE(c.Validate().message().find("landing.obstacle_margin_sigmas"), std::string::npos);
  c = {};
  c.min_fine_known_fraction = 1.5;
  EXPECT_NE(c.Validate().message().find("landing.min_fine_known_fraction"), std::string::npos);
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


// The read-out of a narrow obstacle through a kernel (issue 22): the exact
// peak fraction, 1 - q^2 for small q = s / a, and 0 for nonsense.
TEST(Landing, ObstacleReadFractionIsTheSmoothedHalfEllipsoidsPeak) {
  EXPECT_DOUBLE_EQ(ObstacleReadFraction(0, 0.36), 1.0);
  EXPECT_NEAR(ObstacleReadFraction(0.036, 0.36), 1 - 0.01, 2e-3);
  EXPECT_NEAR(ObstacleReadFraction(0.18, 0.36), 0.68, 0.01);
  EXPECT_NEAR(ObstacleReadFraction(0.288, 0.36), 0.39, 0.01);
  double last = 1;
  for (double s = 0.02; s < 1; s += 0.02) {
    const double f = ObstacleReadFraction(s, 0.36);
    EXPECT_LT(f, last) << s;
    EXPECT_GT(f, 0) << s;
    last = f;
  }
  EXPECT_EQ(ObstacleReadFraction(-1, 0.36), 0);
  EXPECT_EQ(ObstacleReadFraction(0.1, 0), 0);
  EXPECT_EQ(ObstacleReadFraction(NAN, 0.36), 0);
}

// A site whose highest cell reads 0.2 m passes the obstacle limit (0.3 m),
// but through a 0.3 m kernel a 0.3 m rock 0.72 m across reads 0.11 m: the
// map cannot tell it is not there, and the candidate is not resolved.
// Through a 0.1 m kernel (a closer look) the same reading is resolved; a
// closer look's precise points, fused over the coarse ones, carry their
// kernel into the level as they carry their heights.
TEST(Landing, ACandidateIsResolvedOnlyWhereItsKernelWouldShowANarrowRock) {
  auto bump = [](double x, double y) {  // a smooth 0.2 m bump 2 m from the site centre (22.5, 12.5)
    const double r2 = (x - 24.5) * (x - 24.5) + (y - 12.5) * (y - 12.5);
    return 10.0 + 0.2 * std::exp(-r2 / (2 * 0.4 * 0.4));
  };
  auto batch = [&](double sigma, float kernel, uint64_t seed) {
    PointBatch b = SurfacePoints(0, 0, 40, 30, 0.125, sigma, bump, seed);
    for (TerrainPoint& p : b.points) p.kernel_m = kernel;
    return b;
  };
  auto score = [](const ElevationMap& map) {
    LandingScorer scorer(map, {});
    scorer.UpdateAll();
    return *scorer.Quality(map.KeyOf(22, 12));
  };
  ElevationMap coarse({});
  ASSERT_TRUE(coarse.Insert(batch(0.01, 0.3f, 1), 0).ok());
  const SiteQuality q = score(coarse);
  ASSERT_TRUE(q.candidate) << "obstacle " << q.obstacle_m;
  EXPECT_NEAR(q.obstacle_m, 0.2, 0.03);
  EXPECT_FALSE(q.resolved) << "resolved bound " << q.obstacle_resolved_m;
  EXPECT_GT(q.obstacle_unresolved_fraction, 0.99);  // such a rock reads 37 % of its height: no cell resolves
  EXPECT_NEAR(q.obstacle_kernel_m, std::sqrt(0.09 + 0.0625 / 12), 1e-3);

  ElevationMap fine({});
  ASSERT_TRUE(fine.Insert(batch(0.01, 0.1f, 1), 0).ok());
  EXPECT_TRUE(score(fine).resolved) << "resolved bound " << score(fine).obstacle_resolved_m;
  EXPECT_NEAR(score(fine).obstacle_resolved_m, 0.2 / ObstacleReadFraction(std::sqrt(0.01 + 0.0625 / 12), 0.36), 0.03);
  // Through a 0.2 m kernel the cells resolve (a narrowest rock reads 58 % of its height), and 0.2 m reads
  // as a rock of up to 0.34 m: not resolved, though a candidate.
  ElevationMap mid({});
  ASSERT_TRUE(mid.Insert(batch(0.01, 0.2f, 1), 0).ok());
  const SiteQuality m = score(mid);
  EXPECT_TRUE(m.candidate);
  EXPECT_FALSE(m.resolved) << "resolved bound " << m.obstacle_resolved_m;
  EXPECT_GT(m.obstacle_resolved_m, 0.3);
  EXPECT_LT(m.obstacle_unresolved_fraction, 0.01);

  // The coarse look, then a closer one 10x more precise: the level's kernel follows the precise points.
  ASSERT_TRUE(coarse.Insert(batch(0.001, 0.05f, 2), 1).ok());
  const SiteQuality closer = score(coarse);
  EXPECT_TRUE(closer.resolved) << "kernel " << closer.obstacle_kernel_m << ", bound " << closer.obstacle_resolved_m;
  EXPECT_LT(closer.obstacle_kernel_m, 0.1);

  // A map with no kernel known (a snapshot from before version 4) resolves nothing.
  ElevationMap unknown({});
  ASSERT_TRUE(unknown.Insert(batch(0.01, 0.1f, 1), 0).ok());
  for (const Block* b : unknown.Blocks())
    for (const Level& L : b->levels) const_cast<Level&>(L).kernel_w = 0;
  const SiteQuality u = score(unknown);
  EXPECT_TRUE(u.candidate);
  EXPECT_FALSE(u.resolved);
}

}  // namespace
}  // namespace touchdown::map
