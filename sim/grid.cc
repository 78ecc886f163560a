#include "sim/grid.h"

#include <algorithm>
#include <array>

namespace touchdown::sim {
void CatmullRomWeights(double t, double w[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = 0.5 * (-t3 + 2 * t2 - t);
  w[1] = 0.5 * (3 * t3 - 5 * t2 + 2);
  w[2] = 0.5 * (-3 * t3 + 4 * t2 + t);
  w[3] = 0.5 * (t3 - t2);
}

double Bicubic(const HeightGrid& g, double x, double y) {
  const double u = (x - g.x0) / g.spacing, v = (y - g.y0) / g.spacing;
  const int i = static_cast<int>(std::floor(u)), j = static_cast<int>(std::floor(v));
  double wx[4], wy[4];
  CatmullRomWeights(u - i, wx);
  CatmullRomWeights(v - j, wy);
  double sum = 0;
  for (int b = 0; b < 4; ++b) {
    const int jj = std::clamp(j - 1 + b, 0, g.ny - 1);
    double row = 0;
    for (int a = 0; a < 4; ++a) row += wx[a] * g.at(std::clamp(i - 1 + a, 0, g.nx - 1), jj);
    sum += wy[b] * row;
  }
  return sum;
}

HeightGrid RefineBicubic(const HeightGrid& coarse, double x0, double y0, double x1, double y1,
                         double spacing) {
  const int nx = static_cast<int>(std::floor((x1 - x0) / spacing + 1e-9)) + 1;
  const int ny = static_cast<int>(std::floor((y1 - y0) / spacing + 1e-9)) + 1;
  HeightGrid fine(nx, ny, x0, y0, spacing);
  // Separable: interpolate along x for every coarse row, then along y.
  std::vector<int> ci(nx);
  std::vector<std::array<double, 4>> wxs(nx);
  for (int i = 0; i < nx; ++i) {
    const double u = (fine.x(i) - coarse.x0) / coarse.spacing;
    ci[i] = static_cast<int>(std::floor(u));
    double w[4];
    CatmullRomWeights(u - ci[i], w);
    wxs[i] = {w[0], w[1], w[2], w[3]};
  }
  std::vector<float> rows(static_cast<size_t>(coarse.ny) * nx);
  for (int cj = 0; cj < coarse.ny; ++cj) {
    for (int i = 0; i < nx; ++i) {
      double s = 0;
      for (int a = 0; a < 4; ++a) s += wxs[i][a] * coarse.at(std::clamp(ci[i] - 1 + a, 0, coarse.nx - 1), cj);
      rows[static_cast<size_t>(cj) * nx + i] = static_cast<float>(s);
    }
  }
  for (int j = 0; j < ny; ++j) {
    const double v = (fine.y(j) - coarse.y0) / coarse.spacing;
    const int cj = static_cast<int>(std::floor(v));
    double w[4];
    CatmullRomWeights(v - cj, w);
    int r[4];
    for (int b = 0; b < 4; ++b) r[b] = std::clamp(cj - 1 + b, 0, coarse.ny - 1);
    for (int i = 0; i < nx; ++i) {
      double s = 0;
      for (int b = 0; b < 4; ++b) s += w[b] * rows[static_cast<size_t>(r[b]) * nx + i];
      fine.at(i, j) = static_cast<float>(s);
    }
  }
  return fine;
}

}  // namespace touchdown::sim
