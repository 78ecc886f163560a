// Map insertion rate on one core, landing-score update against site radius
// (should be flat), and the naive alternative in the same binary: one dense
// grid whose site scores are recomputed by full window sums.

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "map/elevation_map.h"
#include "map/landing.h"

namespace touchdown::map {
namespace {

// One reference's worth of points: 300k over a 140 x 100 m footprint, in
// random order (the worst case for the cache).
PointBatch Footprint(double y0, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  PointBatch b;
  b.points.resize(300000);
  for (auto& p : b.points) {
    const double x = 140 * u(rng), y = y0 + 100 * u(rng);
    p.xyz = Eigen::Vector3f(x, y, 20 + 0.02 * x + 0.3 * std::sin(0.1 * y));
    p.var_z = 0.0025f;
    p.appearance = 0.5f;
  }
  return b;
}

void BM_InsertPoints(benchmark::State& state) {
  ElevationMap map({});
  const PointBatch b = Footprint(0, 1);
  double t = 0;
  for (auto _ : state) benchmark::DoNotOptimize(map.Insert(b, t += 1));
  state.SetItemsProcessed(state.iterations() * b.points.size());
  state.counters["blocks"] = static_cast<double>(map.block_count());
  state.counters["bytes_per_block"] = static_cast<double>(map.bytes_per_block());
}
BENCHMARK(BM_InsertPoints)->Unit(benchmark::kMillisecond);

// The same footprint in the order RMFPP emits it: one reference image's
// 640 x 480 pixels row by row (0.22 x 0.21 m each), as a nadir camera at
// 120 m AGL sees them.
PointBatch RasterFootprint(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> jitter(0, 0.02);
  PointBatch b;
  b.points.reserve(640 * 480);
  for (int v = 0; v < 480; ++v)
    for (int u = 0; u < 640; ++u) {
      const double x = (u + 0.5) * 140.0 / 640 + jitter(rng), y = (v + 0.5) * 100.0 / 480 + jitter(rng);
      TerrainPoint p;
      p.xyz = Eigen::Vector3f(x, y, 20 + 0.02 * x + 0.3 * std::sin(0.1 * y));
      p.var_z = 0.0025f;
      p.appearance = 0.5f;
      p.footprint_m = 0.22f;
      b.points.push_back(p);
    }
  return b;
}

void BM_InsertRasterPoints(benchmark::State& state) {
  ElevationMap map({});
  const PointBatch b = RasterFootprint(3);
  double t = 0;
  for (auto _ : state) benchmark::DoNotOptimize(map.Insert(b, t += 1));
  state.SetItemsProcessed(state.iterations() * b.points.size());
  state.counters["blocks"] = static_cast<double>(map.block_count());
}
BENCHMARK(BM_InsertRasterPoints)->Unit(benchmark::kMillisecond);

void BM_LandingUpdate(benchmark::State& state) {
  ElevationMap map({});
  auto st = map.Insert(Footprint(0, 2), 0);
  LandingCriteria c;
  c.site_radius_blocks = static_cast<int>(state.range(0));
  LandingScorer scorer(map, c);
  for (auto _ : state) scorer.Update(*st);
  state.SetItemsProcessed(state.iterations() * st->modified.size());  // modified blocks per second
}
BENCHMARK(BM_LandingUpdate)->DenseRange(0, 5)->Unit(benchmark::kMillisecond);

// Naive: one dense 0.25 m grid over the area; every site's statistics by
// summing its window of cells directly (cost grows with radius^2).
void BM_NaiveDenseGridScores(benchmark::State& state) {
  const int r = static_cast<int>(state.range(0));
  const int nx = 560, ny = 400, block = 20;  // 140 x 100 m at 0.25 m
  std::vector<float> z(static_cast<size_t>(nx) * ny), w(z.size(), 400.0f);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) z[static_cast<size_t>(j) * nx + i] = 20 + 0.02f * i * 0.25f;
  for (auto _ : state) {
    double total = 0;
    for (int by = r; by < ny / block - r; ++by)
      for (int bx = r; bx < nx / block - r; ++bx) {
        double sw = 0, sz = 0, szz = 0;
        for (int j = (by - r) * block; j < (by + r + 1) * block; ++j)
          for (int i = (bx - r) * block; i < (bx + r + 1) * block; ++i) {
            const size_t k = static_cast<size_t>(j) * nx + i;
            sw += w[k];
            sz += w[k] * z[k];
            szz += w[k] * z[k] * z[k];
          }
        total += szz - sz * sz / sw;
      }
    benchmark::DoNotOptimize(total);
  }
}
BENCHMARK(BM_NaiveDenseGridScores)->DenseRange(0, 5)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace touchdown::map
