#pragma once
// `touchdown eval landing` and `touchdown export` (issue 4 contract).

#include <functional>
#include <string>

#include "map/elevation_map.h"
#include "map/landing.h"
#include "modules/capture/sequence.h"
#include "modules/common/status.h"

namespace touchdown {

struct EvalLandingOptions {
  std::string sequence_dir;
  std::string out_dir = "eval-landing";
  std::string poses = "truth";      // truth or FILE.tum
  std::string points = "depth";     // depth: RMFPP batches; truth: truth depth sampled with noise
  double truth_rel_sigma = 5e-4;    // --points truth: vertical sigma = this x depth
  double depth_max_rel_sigma = 1e-3;  // --points depth: emit only points with sigma_z / z below this
  int frames_per_reference = 40;
  int reference_stride = 20;
  map::MapOptions map;
  map::LandingCriteria landing;
  Status Validate() const;
};

Status RunEvalLanding(const EvalLandingOptions& options, const std::function<void(int, int)>& progress);

class Json;
// `candidates.json`: a list of {east_m, north_m, lat_deg, lon_deg, elevation_m, score and every score term}.
void WriteCandidates(const std::string& path, const map::ElevationMap& m, const map::LandingScorer& scorer, const LocalFrame& frame);
std::string CandidatesJson(const map::ElevationMap& m, const map::LandingScorer& scorer, const LocalFrame& frame);
// The landing figures against the sequence's truth/ (dem.tif, safe_mask.tif):
// false_safe, truth_safe_sites, recall, truth_safe_centres, recall_centre,
// missed_by, elev_rmse_m, elev_median_abs_m, known_cells_compared, as keys of *j.
Status WriteLandingTruthMetrics(const SequenceReader& seq, const map::ElevationMap& m, const map::LandingScorer& scorer,
                                const map::MapOptions& map_options, const map::LandingCriteria& criteria, Json* j);

struct ExportCommandOptions {
  std::string snapshot, geotiff, png, ply;
  double resolution_m = 0;
};
Status RunExport(const ExportCommandOptions& options);

}  // namespace touchdown
