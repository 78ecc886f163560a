#pragma once
// Regular 2-D grids over the world's East-North plane. Sample (i, j) sits at
// x = x0 + i * spacing (east), y = y0 + j * spacing (north); row j = 0 is the
// southern edge. Values are stored row-major.

#include <cmath>
#include <cstddef>
#include <vector>

namespace touchdown::sim {

// floor() as an int without a libm call (baseline x86-64 has no SSE4.1 round).
inline int FastFloor(double x) {
  const int i = static_cast<int>(x);
  return i - (x < i);
}

template <typename T>
struct Grid {
  int nx = 0, ny = 0;
  double x0 = 0, y0 = 0;  // [m] ENU of sample (0, 0)
  double spacing = 1;     // [m]
  std::vector<T> values;

  Grid() = default;
  Grid(int nx_, int ny_, double x0_, double y0_, double spacing_, T fill = T())
      : nx(nx_), ny(ny_), x0(x0_), y0(y0_), spacing(spacing_),
        values(static_cast<size_t>(nx_) * ny_, fill) {}

  T& at(int i, int j) { return values[static_cast<size_t>(j) * nx + i]; }
  const T& at(int i, int j) const { return values[static_cast<size_t>(j) * nx + i]; }
  double x(int i) const { return x0 + i * spacing; }
  double y(int j) const { return y0 + j * spacing; }
  double x_max() const { return x0 + (nx - 1) * spacing; }
  double y_max() const { return y0 + (ny - 1) * spacing; }
  bool Contains(double x, double y) const {
    return x >= x0 && y >= y0 && x <= x_max() && y <= y_max();
  }

  // Bilinear interpolation; the caller guarantees Contains(x, y).
  double Bilinear(double x, double y) const {
    const double u = (x - x0) / spacing, v = (y - y0) / spacing;
    int i = FastFloor(u), j = FastFloor(v);
    i = i < 0 ? 0 : (i > nx - 2 ? nx - 2 : i);
    j = j < 0 ? 0 : (j > ny - 2 ? ny - 2 : j);
    const double a = u - i, b = v - j;
    const double v00 = at(i, j), v10 = at(i + 1, j), v01 = at(i, j + 1), v11 = at(i + 1, j + 1);
    return (1 - b) * ((1 - a) * v00 + a * v10) + b * ((1 - a) * v01 + a * v11);
  }
};

using HeightGrid = Grid<float>;

// Catmull-Rom weights of the 4 samples around fractional offset t in [0, 1).
void CatmullRomWeights(double t, double w[4]);

// Catmull-Rom bicubic interpolation of `grid` at (x, y) [m]; clamps at the
// edges. Reproduces constant and linear fields exactly.
double Bicubic(const HeightGrid& grid, double x, double y);

// Resamples `coarse` onto a grid of `spacing` covering [x0, x1] x [y0, y1]
// by bicubic interpolation.
HeightGrid RefineBicubic(const HeightGrid& coarse, double x0, double y0, double x1, double y1,
                         double spacing);

}  // namespace touchdown::sim
