#pragma once
// Exact ray casting against a height field. The surface is the bilinear
// interpolation of the height posts; a maximum mip-map (quadtree of cell
// maxima, Tevs et al. 2008) skips empty space so the cost per ray grows with
// log(grid size), not with the distance travelled.

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "sim/grid.h"

namespace touchdown::sim {

class Raycaster {
 public:
  // Keeps a reference to `heights`; it must outlive the raycaster and not change.
  explicit Raycaster(const HeightGrid& heights);

  // First intersection of the ray origin + t * dir (ENU metres) with the
  // surface for t in [t_min, t_max]; returns t. `dir` need not be unit: with
  // dir = R_world_from_cam * (x', y', 1), t is the depth along the optical axis.
  std::optional<double> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                  double t_min, double t_max) const {
    return Intersect(origin, dir, t_min, t_max, max_height(), min_height());
  }
  // Same, with bounds [z_lo, z_hi] on the terrain the ray can pass over
  // before it hits (e.g. from MinMaxInRect over the region the ray stays in):
  // the search starts where the ray descends through z_hi.
  std::optional<double> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                                  double t_max, double z_hi, double z_lo) const;

  // Minimum and maximum height over the posts in [x0, x1] x [y0, y1] (ENU m,
  // clipped to the grid); conservative (may cover a slightly larger area).
  std::pair<float, float> MinMaxInRect(double x0, double y0, double x1, double y1) const;

  float max_height() const { return levels_.back().values[0]; }
  float min_height() const { return min_levels_.back().values[0]; }

 private:
  // Node maximum at `level` (level 0 = single cells, computed on the fly).
  float NodeMax(int level, int ni, int nj) const;

  const HeightGrid& h_;
  int cells_x_, cells_y_;
  std::vector<Grid<float>> levels_;      // levels_[k-1] = maxima over 2^k x 2^k cells
  std::vector<Grid<float>> min_levels_;  // the same with minima
};

}  // namespace touchdown::sim
