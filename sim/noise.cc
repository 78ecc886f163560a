#include "sim/noise.h"

#include <cmath>

namespace touchdown::sim {

uint64_t Hash64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

namespace {
inline uint64_t HashCell(int64_t i, int64_t j, uint64_t seed) {
  return Hash64(static_cast<uint64_t>(i) * 0x8da6b343ull ^ Hash64(static_cast<uint64_t>(j) * 0xd8163841ull ^ seed));
}
inline double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }
inline double Grad(uint64_t h, double dx, double dy) {
  // 16 unit gradient directions.
  static constexpr double kG[16][2] = {
      {1, 0}, {0.9239, 0.3827}, {0.7071, 0.7071}, {0.3827, 0.9239}, {0, 1}, {-0.3827, 0.9239},
      {-0.7071, 0.7071}, {-0.9239, 0.3827}, {-1, 0}, {-0.9239, -0.3827}, {-0.7071, -0.7071},
      {-0.3827, -0.9239}, {0, -1}, {0.3827, -0.9239}, {0.7071, -0.7071}, {0.9239, -0.3827}};
  const auto& g = kG[h & 15];
  return g[0] * dx + g[1] * dy;
}
}  // namespace

double HashUniform(int64_t a, int64_t b, uint64_t seed) {
  return static_cast<double>(HashCell(a, b, seed) >> 11) * (1.0 / 9007199254740992.0);
}

double GradientNoise(double x, double y, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int64_t i = static_cast<int64_t>(fx), j = static_cast<int64_t>(fy);
  const double dx = x - fx, dy = y - fy;
  const double n00 = Grad(HashCell(i, j, seed), dx, dy);
  const double n10 = Grad(HashCell(i + 1, j, seed), dx - 1, dy);
  const double n01 = Grad(HashCell(i, j + 1, seed), dx, dy - 1);
  const double n11 = Grad(HashCell(i + 1, j + 1, seed), dx - 1, dy - 1);
  const double u = Fade(dx), v = Fade(dy);
  const double a = n00 + u * (n10 - n00), b = n01 + u * (n11 - n01);
  return 1.41 * (a + v * (b - a));
}

double Fbm(double x, double y, int octaves, double gain, uint64_t seed) {
  double sum = 0, amp = 1, norm = 0, f = 1;
  for (int o = 0; o < octaves; ++o) {
    // Rotate each octave a little so lattice artefacts do not line up.
    const double rx = 0.8 * x - 0.6 * y, ry = 0.6 * x + 0.8 * y;
    x = rx;
    y = ry;
    sum += amp * GradientNoise(x * f, y * f, seed + 977 * o);
    norm += amp;
    amp *= gain;
    f *= 2;
  }
  return sum / norm;
}

double RidgedFbm(double x, double y, int octaves, uint64_t seed) {
  double sum = 0, amp = 1, norm = 0, f = 1;
  for (int o = 0; o < octaves; ++o) {
    const double n = 1.0 - std::abs(GradientNoise(x * f, y * f, seed + 131 * o));
    sum += amp * n * n;
    norm += amp;
    amp *= 0.5;
    f *= 2;
  }
  return sum / norm;
}

}  // namespace touchdown::sim
