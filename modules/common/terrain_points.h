#pragma once
// A batch of 3-D terrain points in the world frame, as the depth stage emits
// them for one retired reference image and the map consumes them (DESIGN §5, §7).

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "modules/common/time.h"

namespace touchdown {

struct TerrainPoint {
  Eigen::Vector3f xyz;     // [m] world (ENU)
  float var_z = 0;         // [m^2] vertical variance
  float appearance = 0;    // reference intensity in [0, 1]
  // [m] ground size of the pixel the point was measured in (0 = unknown).
  // The map feeds a point only into cells at least this large: a sparse
  // sample of coarse pixels must not pass for a finely resolved cell.
  float footprint_m = 0;
  // The point's depth window straddles a height discontinuity (a tree, a
  // wall, a boulder's flank): its height is unreliable, but the ground there
  // is certainly not flat. The map keeps it as obstacle evidence only.
  bool edge = false;
  // The same point from the depth stage's finer read-out (PlanarParallax::
  // Options::fine_window_radius): its world height and vertical variance,
  // which the map's finest level fuses instead of xyz.z / var_z (var_z_fine
  // 0: none; the finest level takes xyz.z).
  float z_fine = 0;
  float var_z_fine = 0;
  // [m] The horizontal sigma of the kernel each height was read through:
  // the depth window, the pixel and the optics' blur on the ground
  // (PlanarParallax::Options::psf_sigma_px). A rock narrower than a few of
  // it reads low (LandingCriteria::obstacle_min_radius_m). 0 = a point
  // sample (truth points, a lidar return).
  float kernel_m = 0;
  float kernel_fine_m = 0;
};

struct PointBatch {
  uint64_t reference_sequence = 0;  // frame sequence number of the reference image
  Timestamp timestamp;              // reference image time
  std::vector<TerrainPoint> points;
};

// The mean height of the batch's points that have one (edge points have
// none); nullopt when there are none.
inline std::optional<double> MeanHeight(const PointBatch& b) {
  double sum = 0;
  size_t n = 0;
  for (const TerrainPoint& p : b.points) {
    if (p.edge) continue;
    sum += p.xyz.z();
    ++n;
  }
  if (n == 0) return std::nullopt;
  return sum / static_cast<double>(n);
}

}  // namespace touchdown
