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
                                  double t_min, double t_max) const;

  float max_height() const { return levels_.back().values[0]; }

 private:
  // Node maximum at `level` (level 0 = single cells, computed on the fly).
  float NodeMax(int level, int ni, int nj) const;

  const HeightGrid& h_;
  int cells_x_, cells_y_;
  float min_height_ = 0;
  std::vector<Grid<float>> levels_;  // levels_[k-1] = maxima over 2^k x 2^k cells
};

}  // namespace touchdown::sim
