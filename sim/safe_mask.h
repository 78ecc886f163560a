#pragma once
// Truth "safe landing" mask (DESIGN §4): a cell is safe when the disc of
// `site_radius_m` around it has a best-fit plane within `max_slope_deg` of
// horizontal, a plane-fit RMS within `max_rms_m`, and nothing higher than
// `max_obstacle_m` above that plane. The same criteria as the map's.

#include <cstdint>

#include "modules/common/status.h"
#include "sim/grid.h"

namespace touchdown::sim {

struct SafeMaskOptions {
  double site_radius_m = 5.0;   // landing disc radius
  double max_slope_deg = 4.0;
  double max_rms_m = 0.1;       // plane-fit RMS
  double max_obstacle_m = 0.3;  // maximum residual above the plane
  double resolution_m = 1.0;    // mask cell size
  int threads = 0;              // 0 = all cores
  Status Validate() const;
};

// Per-disc statistics, for tests and reports.
struct SiteStats {
  double slope_deg, rms_m, max_residual_m;
  int samples;
};
SiteStats EvaluateSite(const HeightGrid& heights, double x, double y, double radius_m);

// Mask over the height grid's extent at options.resolution_m (sample (i, j)
// at x0 + i*res); 1 = safe, 0 = unsafe or disc not inside the grid.
Grid<uint8_t> ComputeSafeMask(const HeightGrid& heights, const SafeMaskOptions& options);

}  // namespace touchdown::sim
