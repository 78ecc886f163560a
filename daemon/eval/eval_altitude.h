#pragma once
// `touchdown eval altitude-sweep` (issue 29): how depth and map error grow
// with range, and what the map can certify from each altitude. One world,
// one rendered line flight per altitude at the same ground speed and frame
// rate, each through `eval depth` (RMFPP beside StereoSGBM with a carried
// 1 m pair and with the reference's whole baseline) and `eval landing`.
//
// The reference span. A ground point stays in the along-track footprint for
// a distance proportional to the altitude (0.87 x AGL for the 60 deg VGA
// camera), so by default a reference spans a fixed fraction of that
// footprint: its baseline B and its frame count both grow with the range Z,
// the seed's idealised flight (ch. 2.2). One pair's range error goes as
// Z^2 / B, i.e. as Z; averaging the N ~ Z frames' noise takes it towards
// sqrt(Z): "between linearly and with the square root of the range". A
// carried stereo pair (B fixed) goes as Z^2. `span_s` fixes the span in
// seconds instead, a fixed baseline at every altitude: RMFPP then grows as
// a fixed-baseline method would.

#include <functional>
#include <string>
#include <vector>

#include "modules/common/status.h"

namespace touchdown {

struct EvalAltitudeOptions {
  std::string world_yaml;          // the world (terrain, camera, image formation) every flight crosses
  std::string dem_path;            // optional: the world's DEM (a world YAML naming none, as dem-example.yaml)
  std::string out_dir = "eval-altitude";
  std::vector<double> altitudes_m = {50, 100, 200, 300, 500};
  std::string poses = "truth";     // truth, or window (eval motion's window stamps)
  // 5 m/s at 5 frames/s: frames 1 m apart, so the carried pair is a real 1 m pair.
  double speed_mps = 5;
  double frame_rate_hz = 5;
  double span_fraction = 0.6;      // a reference spans this fraction of the along-track footprint ...
  double span_s = 0;               // ... or, > 0, this many seconds at every altitude
  int references = 3;              // per altitude at least: frames = N + (references - 1) x N / 2 ...
  double min_track_m = 200;        // ... and at least this long a flight (low, a reference's footprint holds few sites)
  int max_frames_per_reference = 300;
  double sgbm_baseline_m = 1.0;    // the carried pair
  double terrain_resolution_m = 0; // the rendered terrain's grid; 0: matched to each altitude's pixels (0.1-0.5 m)
  bool keep_sequences = false;     // otherwise each flight's frames and truth depth are deleted once judged
  Status Validate() const;
};

// One altitude's figures (NaN where a method gave nothing).
struct AltitudeRow {
  double altitude_m = 0, pixel_footprint_m = 0;
  int frames = 0, frames_per_reference = 0;
  double baseline_m = 0;                  // a reference's first-to-last baseline
  double range_m = 0;                     // median truth range of RMFPP's pixels
  double rmfpp_abs_err_m = 0, rmfpp_sigma_m = 0, rmfpp_rel_err = 0;
  double sgbm_fixed_baseline_m = 0;       // the carried pair's mean baseline (the frame nearest sgbm_baseline_m)
  double sgbm_fixed_disparity_px = 0;     // ... and its disparity at its median range
  double sgbm_fixed_range_m = 0, sgbm_fixed_abs_err_m = 0, sgbm_dynamic_range_m = 0, sgbm_dynamic_abs_err_m = 0;
  // The predicted sigma against the measured error: (median |e| / 0.6745) / median sigma
  // (1 when the errors are Gaussian with the sigma RMFPP claims).
  double sigma_ratio = 0;
  double elev_rmse_m = 0, site_slope_sigma_deg = 0, recall = 0;
  int judged_sites = 0;  // complete sites with enough known: what recall and the slope sigma are over
  int candidates = 0, false_safe = 0, truth_safe_sites = 0;
  double fine_share = 0, fine_sigma_m = 0;  // the map's 0.25 m level: share of known pixels from it, median sigma
  double smallest_obstacle_m = 0;           // 3 x fine_sigma_m: a cell that high above its plane is told from noise
  // Resolution (map::SiteQuality::resolved): the candidates certified for
  // landing and their false-safe and recall; the candidates' median kernel
  // sigma and the fraction of a narrowest obstacle's height it reads
  // (map::ObstacleReadFraction at landing.obstacle_min_radius_m).
  int resolved = 0, resolved_false_safe = 0;
  double resolved_recall = 0, kernel_m = 0, narrowest_read_fraction = 0;
  std::string certifies;                    // "yes", or why not
  std::string error;                        // non-empty: this altitude failed (the sweep goes on)
};

// log |e| = a + slope log Z over the altitudes, with the slope's 95 % interval.
struct PowerLawFit {
  int points = 0;
  double slope = 0, lo = 0, hi = 0;
};
PowerLawFit FitPowerLaw(const std::vector<double>& range_m, const std::vector<double>& err_m);

// Writes DIR/altitude_sweep.json, DIR/altitude_sweep.csv, DIR/altitude_sweep.md
// (the README table), DIR/error_vs_range.png (log-log) and DIR/alt_NNNm/ (each
// flight's world.yaml and evals). progress(done, total) per altitude.
Status RunEvalAltitudeSweep(const EvalAltitudeOptions& options, const std::function<void(int, int)>& progress,
                            const std::function<void(const std::string&)>& log, std::vector<AltitudeRow>* rows = nullptr);

}  // namespace touchdown
