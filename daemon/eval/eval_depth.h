#pragma once
// `touchdown eval depth`: RMFPP over a sequence against two OpenCV StereoSGBM
// baselines on the same reference frames (issue 3 contract).

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "modules/common/status.h"
#include "modules/depth/planar_parallax.h"

namespace touchdown {

struct EvalDepthOptions {
  std::string sequence_dir;
  std::string out_dir = "eval-depth";
  int frames_per_reference = 40;   // exactly this many frames per evaluated reference
  int reference_stride = 0;        // frames between reference starts; 0 = frames_per_reference / 2
  std::string poses = "truth";     // "truth" or a TUM file (world_from_cam per frame)
  double sgbm_baseline_m = 1.0;    // fixed-baseline SGBM: the frame whose baseline is nearest this
  int max_references = 0;          // 0 = all
  bool peers = true;               // the two StereoSGBM baselines (false: RMFPP alone, --no-peers)
  depth::PlanarParallax::Options parallax;
  depth::PlanarParallax::FilterOptions filter;
  Status Validate() const;
};

// RMFPP's pooled figures against truth (for callers that pool them: the campaign).
struct EvalDepthSummary {
  long estimated = 0, within1 = 0, within2 = 0;
  double sigma_bin_width = 0.25;
  std::vector<long> sigma_hist;  // |error| / sigma per bin, the last bin: everything beyond
  double median_rel_err = NAN, median_rel_err_scale_fit = NAN;
  // Per method (the SGBM peers only with EvalDepthOptions::peers): medians of |z - z_true|,
  // of the truth range and of the method's own sigma (RMFPP; NaN for SGBM).
  struct Method {
    long estimated = 0;
    double median_abs_err_m = NAN, median_range_m = NAN, median_sigma_m = NAN, median_rel_err = NAN;
  };
  Method rmfpp, sgbm_fixed, sgbm_dynamic;
  double sgbm_fixed_baseline_m = NAN;  // the fixed pair's mean baseline
};

// Runs the evaluation, writes DIR/report.json, DIR/depth/*.tiff,
// DIR/references.csv and the plots; progress(done, total) per reference.
Status RunEvalDepth(const EvalDepthOptions& options, const std::function<void(int, int)>& progress,
                    EvalDepthSummary* summary = nullptr);

}  // namespace touchdown
