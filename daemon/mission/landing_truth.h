#pragma once
// The landing figures of a map against a rendered sequence's truth/
// (dem.tif, safe_mask.tif): what replay, the sim mission and eval landing
// report when the world's truth is known.

#include "daemon/mission/report.h"
#include "map/elevation_map.h"
#include "map/landing.h"
#include "modules/capture/sequence.h"
#include "modules/common/status.h"

namespace touchdown {

// As keys of *j: false_safe, false_safe_mask_any, false_safe_sites,
// truth_safe_sites, recall, missed_by, site_slope_err_deg,
// site_slope_err_sigmas, site_obstacle_err_m, elev_rmse_m,
// elev_rmse_centre_m, elev_offset_m, elev_rmse_offset_m, elev_median_abs_m,
// known_cells_compared.
Status WriteLandingTruthMetrics(const SequenceReader& seq, const map::ElevationMap& m, const map::LandingScorer& scorer,
                                const map::MapOptions& map_options, const map::LandingCriteria& criteria, Json* j);

}  // namespace touchdown
