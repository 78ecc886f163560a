#pragma once
// Test helper: point batches on a synthetic surface z = f(x, y), a point
// every `step` metres (at cell centres when `centred`), Gaussian noise of
// `sigma` with that variance, appearance 0.5 + 0.1 sin(x).

#include <cmath>
#include <random>

#include "modules/common/terrain_points.h"

namespace touchdown::map::testing {

template <typename F>
PointBatch SurfacePoints(double x0, double y0, double x1, double y1, double step, double sigma, F f, uint64_t seed = 1,
                         bool centred = true) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, sigma);
  PointBatch b;
  const double off = centred ? step / 2 : 0.0;
  for (double y = y0 + off; y < y1; y += step)
    for (double x = x0 + off; x < x1; x += step) {
      TerrainPoint p;
      p.xyz = Eigen::Vector3f(x, y, f(x, y) + n(rng));
      p.var_z = static_cast<float>(sigma * sigma);
      p.appearance = static_cast<float>(0.5 + 0.1 * std::sin(x));
      b.points.push_back(p);
    }
  return b;
}

}  // namespace touchdown::map::testing
