#include "map/elevation_map.h"

#include "map/test_points.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace touchdown::map {
namespace {

// Points every `step` from the rectangle's corner (not centred).
template <typename F>
PointBatch Grid(double x0, double y0, double x1, double y1, double step, double sigma, F f, uint64_t seed = 1) {
  return testing::SurfacePoints(x0, y0, x1, y1, step, sigma, f, seed, /*centred=*/false);
}

void ExpectStatsNear(const LevelStats& a, const LevelStats& b) {
  auto near = [](double x, double y) { return std::abs(x - y) <= 1e-6 * std::max({1.0, std::abs(x), std::abs(y)}); };
  EXPECT_TRUE(near(a.known, b.known)) << a.known << " vs " << b.known;
  EXPECT_TRUE(near(a.w, b.w)) << a.w << " vs " << b.w;
  EXPECT_TRUE(near(a.wx, b.wx) && near(a.wy, b.wy) && near(a.wz, b.wz));
  EXPECT_TRUE(near(a.wxx, b.wxx) && near(a.wxy, b.wxy) && near(a.wxz, b.wxz));
  EXPECT_TRUE(near(a.wyy, b.wyy) && near(a.wyz, b.wyz) && near(a.wzz, b.wzz)) << a.wzz << " vs " << b.wzz;
  EXPECT_TRUE(near(a.a, b.a) && near(a.aa, b.aa));
  EXPECT_TRUE(near(a.points, b.points)) << a.points << " vs " << b.points;
  EXPECT_TRUE(near(a.batches, b.batches)) << a.batches << " vs " << b.batches;
  EXPECT_TRUE(near(a.edges, b.edges)) << a.edges << " vs " << b.edges;
  EXPECT_TRUE(near(a.target_count, b.target_count) && near(a.target_quality, b.target_quality));
}

TEST(ElevationMap, IncrementalStatisticsEqualBruteForceAfterRandomInserts) {
  MapOptions o;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  // Sparse and dense batches alternate, so that every level's statistics are
  // updated both per point and per touched cell (InsertStats::deferred_levels).
  std::array<int, kLevels> per_point{}, per_cell{};
  for (int batch = 0; batch < 30; ++batch) {
    PointBatch b;
    const double cx = 20 * u(rng), cy = 20 * u(rng);
    const int n = batch % 3 == 0 ? 300 : batch % 3 == 1 ? 2000 : 12000;
    for (int k = 0; k < n; ++k) {
      TerrainPoint p;
      p.xyz = Eigen::Vector3f(cx + 8 * u(rng), cy + 8 * u(rng), 100 + 0.3 * cx + (u(rng) < 0.02 ? 5.0 : 0.0) + 0.05 * u(rng));
      p.var_z = static_cast<float>(0.001 + 0.05 * u(rng));
      p.appearance = static_cast<float>(u(rng));
      p.footprint_m = static_cast<float>(u(rng) < 0.2 ? 0.4 : 0.1);  // some points skip the finest level
      p.edge = u(rng) < 0.01;
      b.points.push_back(p);
    }
    auto st = map.Insert(b, batch);
    ASSERT_TRUE(st.ok()) << st.status().message();
    for (int l = 0; l < kLevels; ++l) ++(st->deferred_levels[l] ? per_cell : per_point)[l];
    if (batch % 5 == 0) map.AddTargetDetection({cx + 2, cy + 2}, 0.3f);
  }
  ASSERT_GT(map.block_count(), 10u);
  for (int l = 0; l < kLevels; ++l) EXPECT_TRUE(per_point[l] > 0 && per_cell[l] > 0) << "level " << l;
  for (const Block* b : map.Blocks())
    for (int l = 0; l < kLevels; ++l) {
      const auto q = map.RecomputeQuadStats(*b, l);
      for (int k = 0; k < 4; ++k) ExpectStatsNear(b->levels[l].quad[k], q[k]);
      ExpectStatsNear(b->levels[l].Stats(), map.RecomputeStats(*b, l));
    }
}

TEST(ElevationMap, FusesByInverseVarianceAndResetsOnGrossConflict) {
  MapOptions o;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  PointBatch b;
  TerrainPoint p;
  p.xyz = Eigen::Vector3f(1.1f, 1.1f, 10.0f);
  p.var_z = 0.04f;
  p.appearance = 0.2f;
  b.points = {p};
  p.xyz.z() = 10.2f;
  p.var_z = 0.01f;
  p.appearance = 0.6f;
  b.points.push_back(p);
  ASSERT_TRUE(map.Insert(b, 0).ok());
  auto c = map.Cell(1.1, 1.1, 0);
  EXPECT_TRUE(c.known);
  EXPECT_NEAR(c.z, (10.0 / 0.04 + 10.2 / 0.01) / (1 / 0.04 + 1 / 0.01), 1e-5);
  EXPECT_NEAR(c.var, 1 / (1 / 0.04 + 1 / 0.01), 1e-6);
  EXPECT_NEAR(c.a, (0.2 / 0.04 + 0.6 / 0.01) / (1 / 0.04 + 1 / 0.01), 1e-5);
  // 30 sigma away: the scene changed, the cell starts again.
  b.points = {p};
  b.points[0].xyz.z() = 13.0f;
  auto st = map.Insert(b, 1);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->cells_reset, 1u);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 0).z, 13.0, 1e-6);
}

TEST(ElevationMap, PointsOfOneBatchStraddlingAStepAreAveragedNotReset) {
  // One batch sees both sides of a 3 m wall inside one 0.25 m cell, in
  // alternating order: the cell holds their mean (what its square showed),
  // not the last side visited, and nothing counts as a reset.
  MapOptions o;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  PointBatch b;
  TerrainPoint p;
  p.var_z = 0.01f;
  p.footprint_m = 0.05f;
  for (int k = 0; k < 6; ++k) {
    p.xyz = Eigen::Vector3f(1.05f + 0.02f * k, 1.1f, k % 2 ? 13.0f : 10.0f);
    b.points.push_back(p);
  }
  b.points.push_back(b.points[0]);  // ground last: a reset would leave 10 m
  auto st = map.Insert(b, 0);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->cells_reset, 0u);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 0).z, (4 * 10.0 + 3 * 13.0) / 7, 1e-5);
  // The next batch's first point conflicts with that mean: a reset, as ever.
  b.points = {p};
  b.points[0].xyz.z() = 20.0f;
  st = map.Insert(b, 1);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->cells_reset, 1u);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 0).z, 20.0, 1e-6);
}

TEST(ElevationMap, MinimumPointsRuleAndBadPoints) {
  MapOptions o;
  o.min_points_per_block = 20;
  ElevationMap map(o);
  PointBatch b = Grid(0, 0, 5, 5, 0.25, 0.05, [](double, double) { return 0.0; });  // 400 points, one block
  for (int k = 0; k < 5; ++k) {  // a sparse outlier cluster in another block
    TerrainPoint p;
    p.xyz = Eigen::Vector3f(52 + k * 0.1f, 52, 30);
    p.var_z = 0.01f;
    b.points.push_back(p);
  }
  TerrainPoint bad;
  bad.xyz = Eigen::Vector3f(NAN, 0, 0);
  bad.var_z = 1;
  b.points.push_back(bad);
  bad.xyz = Eigen::Vector3f(1, 1, 1);
  bad.var_z = -1;
  b.points.push_back(bad);
  bad.var_z = INFINITY;
  b.points.push_back(bad);
  bad.var_z = 1;
  bad.xyz = Eigen::Vector3f(1e8, 0, 0);
  b.points.push_back(bad);
  auto st = map.Insert(b, 0);
  ASSERT_TRUE(st.ok()) << st.status().message();
  EXPECT_EQ(map.block_count(), 1u);
  EXPECT_EQ(st->rejected_sparse_block, 5u);
  EXPECT_EQ(st->rejected_nonfinite, 1u);
  EXPECT_EQ(st->rejected_variance, 2u);
  EXPECT_EQ(st->rejected_far, 1u);
  EXPECT_EQ(st->points_used, 400u);
  EXPECT_TRUE(map.Insert(PointBatch(), 1).ok());  // empty batch
  PointBatch wide;
  for (double x : {-400000.0, 400000.0})
    for (int k = 0; k < 30; ++k) {
      TerrainPoint p;
      p.xyz = Eigen::Vector3f(x, x, 0);
      p.var_z = 1;
      wide.points.push_back(p);
    }
  EXPECT_NE(map.Insert(wide, 2).status().message().find("spans"), std::string::npos);
}

TEST(ElevationMap, BlockCapRecyclesLeastRecentlyAccessed) {
  MapOptions o;
  o.max_blocks = 9;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  for (int k = 0; k < 20; ++k) {
    auto st = map.Insert(Grid(100.0 * k, 0, 100.0 * k + 5, 5, 0.5, 0.05, [](double, double) { return 1.0; }), k);
    ASSERT_TRUE(st.ok());
    EXPECT_LE(map.block_count(), 9u);
    if (k >= 9) {
      EXPECT_EQ(st->blocks_recycled, 1u);
      ASSERT_EQ(st->recycled.size(), 1u);
      EXPECT_EQ(st->recycled[0].x, map.KeyOf(100.0 * (k - 9), 0).x);  // the oldest
    }
  }
  EXPECT_EQ(map.block_count(), 9u);
  EXPECT_EQ(map.Find(map.KeyOf(0, 0)), nullptr);
  EXPECT_NE(map.Find(map.KeyOf(1900, 0)), nullptr);
  std::printf("%zu bytes per block\n", map.bytes_per_block());
}

TEST(ElevationMap, StaleBlocksAreReinitialisedOnRevisit) {
  MapOptions o;
  o.stale_after_s = 100;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  ASSERT_TRUE(map.Insert(Grid(0, 0, 5, 5, 0.25, 0.02, [](double, double) { return 10.0; }), 0).ok());
  ASSERT_TRUE(map.Insert(Grid(0, 0, 1, 1, 0.25, 0.02, [](double, double) { return 10.0; }), 50).ok());  // fresh: fused
  EXPECT_NEAR(map.Find(map.KeyOf(1, 1))->levels[0].Stats().known, 400, 1e-9);
  auto st = map.Insert(Grid(0, 0, 1, 1, 0.25, 0.02, [](double, double) { return 12.0; }), 300);  // stale
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->blocks_reset_stale, 1u);
  EXPECT_NEAR(map.Find(map.KeyOf(1, 1))->levels[0].Stats().known, 16, 1e-9);
  EXPECT_NEAR(map.Cell(0.5, 0.5, 0).z, 12.0, 0.1);
}

TEST(ElevationMap, EachBlockChoosesItsFinestWellKnownLevel) {
  MapOptions o;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  ASSERT_TRUE(map.Insert(Grid(0.1, 0.1, 5, 5, 0.25, 0.02, [](double, double) { return 0.0; }), 0).ok());  // dense
  ASSERT_TRUE(map.Insert(Grid(10.4, 0.4, 15, 5, 1.0, 0.02, [](double, double) { return 0.0; }), 0).ok());  // 1 per m^2
  ASSERT_TRUE(map.Insert(Grid(20.2, 0.2, 25, 5, 0.5, 0.02, [](double, double) { return 0.0; }), 0).ok());
  EXPECT_EQ(map.Find(map.KeyOf(1, 1))->chosen_level, 0);
  EXPECT_EQ(map.Find(map.KeyOf(11, 1))->chosen_level, 2);
  EXPECT_EQ(map.Find(map.KeyOf(21, 1))->chosen_level, 1);
}

TEST(ElevationMap, LowEvidenceCellsCountAsUnknown) {
  MapOptions o;
  o.min_points_per_block = 1;
  o.min_evidence_sigma_m = 0.2;
  ElevationMap map(o);
  ASSERT_TRUE(map.Insert(Grid(0.1, 0.1, 5, 5, 0.25, 0.5, [](double, double) { return 0.0; }), 0).ok());
  EXPECT_EQ(map.Find(map.KeyOf(1, 1))->levels[0].Stats().known, 0);
  EXPECT_FALSE(map.Cell(1, 1, 0).known);
}

TEST(ElevationMap, PointsFeedOnlyCellsAtLeastTheirPixel) {
  PointBatch b = testing::SurfacePoints(0, 0, 5, 5, 0.1, 0.01, [](double, double) { return 3.0; });
  for (TerrainPoint& p : b.points) p.footprint_m = 0.3f;  // coarser than 0.25 m cells, finer than 0.5 m
  ElevationMap map({});
  auto st = map.Insert(b, 0);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->points_used, b.points.size());
  EXPECT_FALSE(map.Cell(2.6, 2.6, 0).known);
  EXPECT_TRUE(map.Cell(2.6, 2.6, 1).known);
  EXPECT_TRUE(map.Cell(2.6, 2.6, 2).known);
  // A footprint beyond the coarsest cell still feeds the coarsest level.
  for (TerrainPoint& p : b.points) p.footprint_m = 3.0f;
  ElevationMap coarse({});
  ASSERT_TRUE(coarse.Insert(b, 0).ok());
  EXPECT_FALSE(coarse.Cell(2.6, 2.6, 1).known);
  EXPECT_TRUE(coarse.Cell(2.6, 2.6, 2).known);
  // NaN or negative footprints are bad points.
  b.points[0].footprint_m = NAN;
  b.points[1].footprint_m = -1;
  ElevationMap bad({});
  auto sb = bad.Insert(b, 0);
  ASSERT_TRUE(sb.ok());
  EXPECT_EQ(sb->rejected_nonfinite, 2u);
}

// The depth stage's finer read-out (TerrainPoint::z_fine) feeds the finest
// level only, fused by its own variance; the coarser levels take the window
// estimate; a point without one feeds every level its z.
TEST(ElevationMap, TheFinestLevelFusesTheFineReadout) {
  MapOptions o;
  o.min_points_per_block = 1;
  ElevationMap map(o);
  PointBatch b;
  TerrainPoint p;
  p.footprint_m = 0.05f;
  p.var_z = 0.01f;
  p.xyz = Eigen::Vector3f(1.1f, 1.1f, 10.0f);
  p.z_fine = 10.4f;  // a rock top the window smoothed
  p.var_z_fine = 0.04f;
  b.points.push_back(p);
  p.xyz.x() = 1.12f;
  p.z_fine = 10.2f;
  p.var_z_fine = 0.01f;
  b.points.push_back(p);
  ASSERT_TRUE(map.Insert(b, 0).ok());
  EXPECT_NEAR(map.Cell(1.1, 1.1, 0).z, (10.4 / 0.04 + 10.2 / 0.01) / (1 / 0.04 + 1 / 0.01), 1e-4);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 0).var, 1 / (1 / 0.04 + 1 / 0.01), 1e-6);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 1).z, 10.0, 1e-5);
  EXPECT_NEAR(map.Cell(1.1, 1.1, 2).z, 10.0, 1e-5);
  // Without a fine read-out (var_z_fine 0), or a non-finite one, the finest level takes z.
  b.points.clear();
  p.xyz = Eigen::Vector3f(3.1f, 3.1f, 12.0f);
  p.var_z_fine = 0;
  b.points.push_back(p);
  p.xyz.x() = 3.6f;
  p.z_fine = NAN;
  p.var_z_fine = 0.01f;
  b.points.push_back(p);
  ASSERT_TRUE(map.Insert(b, 1).ok());
  EXPECT_NEAR(map.Cell(3.1, 3.1, 0).z, 12.0, 1e-5);
  EXPECT_NEAR(map.Cell(3.6, 3.1, 0).z, 12.0, 1e-5);
}

TEST(MapOptions, Validation) {
  EXPECT_TRUE(MapOptions().Validate().ok());
  MapOptions o;
  o.block_size_m = 0;
  EXPECT_NE(o.Validate().message().find("map.block_size_m"), std::string::npos);
  o = {};
  o.cell_size_m = {0.3, 0.5, 1.0};
  EXPECT_NE(o.Validate().message().find("map.cell_size_m[0]"), std::string::npos);
  o = {};
  o.cell_size_m = {1.0, 0.5, 0.25};
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.max_blocks = 1;
  EXPECT_NE(o.Validate().message().find("map.max_blocks"), std::string::npos);
  o = {};
  o.gate_sigmas = 0;
  EXPECT_NE(o.Validate().message().find("map.gate_sigmas"), std::string::npos);
  o = {};
  o.obstacle_cell_sigma_m = -0.1;
  EXPECT_NE(o.Validate().message().find("map.obstacle_cell_sigma_m"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::map
