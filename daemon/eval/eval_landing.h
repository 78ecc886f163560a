#pragma once
// `touchdown eval landing` and `touchdown export` (issue 4 contract).

#include <functional>
#include <string>

#include "daemon/mission/landing_truth.h"
#include "map/batch_alignment.h"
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
  map::AlignmentOptions align;  // as the pipeline's
  map::LandingCriteria landing;
  Status Validate() const;
};

// With truth/, *summary (when given) gets the figures and sites the report holds.
Status RunEvalLanding(const EvalLandingOptions& options, const std::function<void(int, int)>& progress,
                      LandingTruthSummary* summary = nullptr);

}  // namespace touchdown
