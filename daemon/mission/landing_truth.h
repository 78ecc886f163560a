#pragma once
// The landing figures of a map against a rendered sequence's truth/
// (dem.tif, safe_mask.tif): what replay, the sim mission and eval landing
// report when the world's truth is known.

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "daemon/mission/report.h"
#include "map/elevation_map.h"
#include "map/export.h"
#include "map/landing.h"
#include "modules/capture/sequence.h"
#include "modules/common/status.h"

namespace touchdown {

// One judged site against its truth disc: every complete site whose unknown
// fraction is within the limit and whose truth disc the DEM holds.
struct SiteComparison {
  double east_m = 0, north_m = 0;
  bool candidate = false, truth_safe = false;
  map::SiteQuality map;   // the map's terms
  double truth_slope_deg = 0, truth_rms_m = 0, truth_obstacle_m = 0;  // the truth disc's (sim/safe_mask.h)
};
// What the truth metrics found, for callers that pool them (the campaign).
struct LandingTruthSummary {
  int candidates = 0, false_safe = 0;
  int truth_safe_sites = 0, truth_safe_found = 0;  // recall = found / sites
  // The same for the resolved candidates (map::SiteQuality::resolved): the
  // sites the map certifies for landing, not only for a closer look.
  int resolved_candidates = 0, resolved_false_safe = 0, truth_safe_resolved = 0;
  double elev_rmse_m = NAN, elev_rmse_offset_m = NAN;
  std::vector<SiteComparison> sites;
  // With the exported raster: of its known pixels, the share from each map
  // level, and the median sigma of those pixels' cells (NaN for a level none came from).
  std::array<double, map::kLevels> level_share{}, level_sigma_median_m{};
  // Judged on the map registered against the truth (the horizontal shift and
  // height offset that carry it onto the truth surface; WriteLandingTruthMetrics'
  // "registered"): the map's shape, without the GPS/INS's absolute error.
  Eigen::Vector2d registration_shift_m = Eigen::Vector2d::Zero();
  int registered_false_safe = 0, registered_truth_safe_sites = 0, registered_truth_safe_found = 0;
  double registered_elev_rmse_m = NAN;
};
// The sites as CSV (east_m,north_m,candidate,truth_safe,slope_deg,slope_sigma_deg,rms_m,obstacle_m,
// unknown_fraction,edge_cells,truth_slope_deg,truth_rms_m,truth_obstacle_m,obstacle_sigma_m,
// obstacle_bound_m,resolved,obstacle_resolved_m,obstacle_kernel_m).
Status WriteSiteComparisonsCsv(const std::string& path, const std::vector<SiteComparison>& sites);

// As keys of *j: false_safe, false_safe_mask_any, false_safe_sites,
// resolved {candidates, false_safe, recall},
// truth_safe_sites, recall, missed_by, site_slope_err_deg,
// site_slope_err_sigmas, site_obstacle_err_m, elev_rmse_m,
// elev_rmse_centre_m, elev_offset_m, elev_rmse_offset_m, elev_median_abs_m,
// known_cells_compared; with `exported`, export (the raster's elevation band:
// its grid, known share of the scored footprint, share per level, RMSE);
// registered: the map's shift and offset against the truth (shift_east_m,
// shift_north_m, shift_sigma_m, offset_m, elev_rmse_m after both and elev_rmse_unshifted_m
// after the offset alone, robust: residuals clipped at 2 m; cells) and the
// landing keys above judged at the shifted points (false_safe, false_safe_mask_any, false_safe_sites,
// resolved_false_safe, truth_safe_sites, recall, resolved_recall, missed_by, site_*_err,
// cell_err_sigmas with the offset removed).
Status WriteLandingTruthMetrics(const SequenceReader& seq, const map::ElevationMap& m, const map::LandingScorer& scorer,
                                const map::MapOptions& map_options, const map::LandingCriteria& criteria, Json* j,
                                LandingTruthSummary* summary = nullptr, const map::MapRaster* exported = nullptr);

}  // namespace touchdown
