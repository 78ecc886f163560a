#include "sim/raycaster.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace touchdown::sim {

Raycaster::Raycaster(const HeightGrid& heights)
    : h_(heights), cells_x_(heights.nx - 1), cells_y_(heights.ny - 1) {
  // Level 1: extrema over 2x2 cells (3x3 posts); each next level halves.
  const int w = (cells_x_ + 1) / 2, hgt = (cells_y_ + 1) / 2;
  Grid<float> mx(w, hgt, 0, 0, 2), mn(w, hgt, 0, 0, 2);
  for (int j = 0; j < hgt; ++j) {
    for (int i = 0; i < w; ++i) {
      float hi = -std::numeric_limits<float>::infinity(), lo = std::numeric_limits<float>::infinity();
      for (int b = 0; b <= 2; ++b)
        for (int a = 0; a <= 2; ++a) {
          const float z = h_.at(std::min(2 * i + a, h_.nx - 1), std::min(2 * j + b, h_.ny - 1));
          hi = std::max(hi, z);
          lo = std::min(lo, z);
        }
      mx.at(i, j) = hi;
      mn.at(i, j) = lo;
    }
  }
  levels_.push_back(std::move(mx));
  min_levels_.push_back(std::move(mn));
  auto reduce = [](const Grid<float>& p, bool take_max) {
    Grid<float> n((p.nx + 1) / 2, (p.ny + 1) / 2, 0, 0, p.spacing * 2);
    for (int j = 0; j < n.ny; ++j)
      for (int i = 0; i < n.nx; ++i) {
        float m = p.at(2 * i, 2 * j);
        auto take = [&](float v) { m = take_max ? std::max(m, v) : std::min(m, v); };
        if (2 * i + 1 < p.nx) take(p.at(2 * i + 1, 2 * j));
        if (2 * j + 1 < p.ny) take(p.at(2 * i, 2 * j + 1));
        if (2 * i + 1 < p.nx && 2 * j + 1 < p.ny) take(p.at(2 * i + 1, 2 * j + 1));
        n.at(i, j) = m;
      }
    return n;
  };
  while (levels_.back().nx > 1 || levels_.back().ny > 1) {
    levels_.push_back(reduce(levels_.back(), true));
    min_levels_.push_back(reduce(min_levels_.back(), false));
  }
}

std::pair<float, float> Raycaster::MinMaxInRect(double x0, double y0, double x1, double y1) const {
  const double s = h_.spacing;
  const int c0 = std::clamp(FastFloor((x0 - h_.x0) / s), 0, cells_x_ - 1);
  const int c1 = std::clamp(FastFloor((x1 - h_.x0) / s), 0, cells_x_ - 1);
  const int r0 = std::clamp(FastFloor((y0 - h_.y0) / s), 0, cells_y_ - 1);
  const int r1 = std::clamp(FastFloor((y1 - h_.y0) / s), 0, cells_y_ - 1);
  // The level at which the rectangle spans at most ~16 nodes per axis.
  int level = 1;
  while (level < static_cast<int>(levels_.size()) && ((std::max(c1 - c0, r1 - r0) >> level) > 16)) ++level;
  const Grid<float>& mx = levels_[level - 1];
  const Grid<float>& mn = min_levels_[level - 1];
  float hi = -std::numeric_limits<float>::infinity(), lo = std::numeric_limits<float>::infinity();
  for (int j = r0 >> level; j <= (r1 >> level); ++j)
    for (int i = c0 >> level; i <= (c1 >> level); ++i) {
      hi = std::max(hi, mx.at(i, j));
      lo = std::min(lo, mn.at(i, j));
    }
  return {lo, hi};
}

float Raycaster::NodeMax(int level, int ni, int nj) const {
  if (level == 0) {
    return std::max(std::max(h_.at(ni, nj), h_.at(ni + 1, nj)),
                    std::max(h_.at(ni, nj + 1), h_.at(ni + 1, nj + 1)));
  }
  return levels_[level - 1].at(ni, nj);
}

std::optional<double> Raycaster::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                           double t_min, double t_max, double z_hi, double z_lo) const {
  // Grid units: u along columns (east), v along rows (north), z in metres.
  const double s = h_.spacing;
  const double ou = (origin.x() - h_.x0) / s, ov = (origin.y() - h_.y0) / s, oz = origin.z();
  const double du = dir.x() / s, dv = dir.y() / s, dz = dir.z();
  constexpr double kInf = std::numeric_limits<double>::infinity();

  // Clip to the grid's box and to z <= global max.
  double t0 = t_min, t1 = t_max;
  auto clip = [&](double o, double d, double lo, double hi) {
    if (d == 0) return o >= lo && o <= hi;
    double a = (lo - o) / d, b = (hi - o) / d;
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    return t0 <= t1;
  };
  if (!clip(ou, du, 0, cells_x_) || !clip(ov, dv, 0, cells_y_)) return std::nullopt;
  const double zmax = std::min<double>(z_hi, max_height());
  if (oz + dz * t0 > zmax) {
    if (dz >= 0) return std::nullopt;
    t0 = std::max(t0, (zmax - oz) / dz);
  }
  if (t0 > t1) return std::nullopt;

  const double inv_du = du != 0 ? 1.0 / du : kInf, inv_dv = dv != 0 ? 1.0 / dv : kInf;
  const int top = static_cast<int>(levels_.size());
  int ci = std::clamp(FastFloor((ou + du * t0)), 0, cells_x_ - 1);
  int cj = std::clamp(FastFloor((ov + dv * t0)), 0, cells_y_ - 1);
  // Start at the level whose nodes are about as wide as the ray's horizontal
  // travel through the height range: near-vertical rays start at single
  // cells, oblique ones higher up (the traversal is exact from any level).
  const double zmin = std::max<double>(z_lo, min_height());
  const double t_floor = dz < 0 ? std::min(t1, (zmin - oz) / dz) : t1;
  const double travel = (t_floor - t0) * std::max(std::abs(du), std::abs(dv));
  int level = travel < 1 ? 0 : std::min(top, static_cast<int>(std::ceil(std::log2(travel))));
  double t = t0;
  for (int guard = 0; guard < 1 << 20; ++guard) {
    const int ni = ci >> level, nj = cj >> level;
    const int size = 1 << level;
    // Exit of the node's column/row range along the ray.
    const double bu = du > 0 ? (ni + 1) * size : ni * size;
    const double bv = dv > 0 ? (nj + 1) * size : nj * size;
    const double tu = du != 0 ? (bu - ou) * inv_du : kInf;
    const double tv = dv != 0 ? (bv - ov) * inv_dv : kInf;
    const double t_exit = std::min(std::min(tu, tv), t1);
    const double z_seg_lo = std::min(oz + dz * t, oz + dz * t_exit);
    const bool may_hit = z_seg_lo <= NodeMax(level, ni, nj);
    if (may_hit && level > 0) {
      --level;
      continue;
    }
    if (may_hit) {
      // Level 0: exact intersection with the bilinear patch of cell (ci, cj).
      // f(t') = z(t') - h(a(t'), b(t')) is quadratic in t' = t - t_start.
      const double a0 = ou + du * t - ci, b0 = ov + dv * t - cj, z0 = oz + dz * t;
      const double h00 = h_.at(ci, cj), h10 = h_.at(ci + 1, cj), h01 = h_.at(ci, cj + 1),
                   h11 = h_.at(ci + 1, cj + 1);
      const double ea = h10 - h00, eb = h01 - h00, eab = h11 - h10 - h01 + h00;
      const double c0 = z0 - (h00 + ea * a0 + eb * b0 + eab * a0 * b0);
      const double c1 = dz - (ea * du + eb * dv + eab * (a0 * dv + b0 * du));
      const double c2 = -eab * du * dv;
      const double len = t_exit - t;
      if (c0 <= 0) return t;  // already at or below the surface
      double root = kInf;
      if (std::abs(c2) < 1e-14) {
        if (c1 < 0) root = -c0 / c1;
      } else {
        const double disc = c1 * c1 - 4 * c2 * c0;
        if (disc >= 0) {
          const double sq = std::sqrt(disc);
          // Numerically stable pair of roots.
          const double q = -0.5 * (c1 + (c1 >= 0 ? sq : -sq));
          double r1 = q / c2, r2 = q != 0 ? c0 / q : kInf;
          if (r1 > r2) std::swap(r1, r2);
          root = r1 >= 0 ? r1 : (r2 >= 0 ? r2 : kInf);
        }
      }
      if (root <= len) return t + root;
    }
    // Step to the neighbouring node at this level.
    if (t_exit >= t1) return std::nullopt;
    if (tu <= tv) {
      ci = du > 0 ? (ni + 1) * size : ni * size - 1;
      cj = std::clamp(FastFloor((ov + dv * t_exit)), nj * size,
                      std::min((nj + 1) * size, cells_y_) - 1);
    } else {
      cj = dv > 0 ? (nj + 1) * size : nj * size - 1;
      ci = std::clamp(FastFloor((ou + du * t_exit)), ni * size,
                      std::min((ni + 1) * size, cells_x_) - 1);
    }
    if (ci < 0 || cj < 0 || ci >= cells_x_ || cj >= cells_y_) return std::nullopt;
    t = t_exit;
    level = std::min(level + 1, top);
  }
  return std::nullopt;
}

}  // namespace touchdown::sim
