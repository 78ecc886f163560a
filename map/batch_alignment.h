#pragma once
// Batch-to-map consistency (issue 21): before a reference's points are
// fused, its small rigid height correction — an offset and a tilt,
// z' = z - (c + g_x (x - x0) + g_y (y - y0)) about the batch's centroid — is
// fitted against the known cells it overlaps, with a covariance; it is
// applied, or the batch is refused when the correction is implausible, or it
// goes in as it is when it overlaps too little of the map to say.
//
// A reference's motion-stamp error moves its whole surface together: a
// height error shifts it, a rotation error tilts it about the camera. Cell
// against cell, those are the discrepancies between batches that make a
// site look sloped or rough when it is not. The correction's own
// uncertainty (its covariance, propagated to each point) is added to every
// point's variance, as elevation_mapping carries the pose's variance into
// its cells, so the gate and the landing score see it.
//
// The fit: each overlapped cell of `level` gives the batch's weighted mean
// height there minus the map's, with the variance of both; a weighted least
// squares plane through those residuals, with weak priors on the offset and
// the tilt (so a thin overlap cannot tilt a batch), reweighted with Huber
// weights at `huber_k` robust sigmas (occlusion edges and changed cells
// are outliers, not evidence). The plane's tilt always judges plausibility;
// what is applied is, by default, the offset alone (`fit_tilt`, below).

#include <cstdint>

#include <Eigen/Core>

#include "map/elevation_map.h"
#include "modules/common/status.h"
#include "modules/common/terrain_points.h"

namespace touchdown::map {

struct AlignmentOptions {
  bool enabled = true;
  int level = kLevels - 1;            // the map level compared (the coarsest averages the most points)
  int min_cells = 40;                 // overlapped known cells needed to fit at all (else inserted as it is)
  double prior_offset_sigma_m = 2.0;  // weak prior on the offset c
  double prior_tilt_sigma_deg = 1.0;  // weak prior on each tilt component
  double max_offset_m = 3.0;          // a larger fitted offset refuses the batch (own stamps on seq120 reach 1.5 m)
  double max_tilt_deg = 2.0;          // a larger fitted tilt refuses the batch (seq120: up to 0.8 deg)
  double huber_k = 2.0;               // robust sigmas before a residual is down-weighted
  // Whether the correction applied includes the fitted tilt. Off by default,
  // measured: a batch overlaps the map over its rear part (the part flown
  // before), its height error there is not a plane, and a tilt fitted to it
  // and extrapolated over the rest of the batch moves the far half by the
  // extrapolation's error (seq120: fitted 0.39-0.49 deg where the batches'
  // tilts against the truth were 0.15-0.30 deg). The offset alone is the
  // mean discrepancy over the overlap, where the map can vouch for it.
  bool fit_tilt = false;
  // The fraction of the fitted discrepancy taken as this batch's own error
  // and removed from it. The map is no truth either: its cells carry the
  // stamp errors of the references before, independent of this one's and as
  // large. If the overlapped cells average n earlier references' errors, the
  // posterior share is n / (n + 1): 1/2 for one, 3/4 for three, about what
  // a 40-frame reference life at a 20-frame stride leaves under the rear of
  // a nadir footprint. 1 trusts the map fully: every batch then inherits the
  // first reference's error and the map drifts with it (measured on the
  // turning flight: raw elevation RMSE 0.60 m at 1, 0.31 m at 3/4).
  double share = 0.75;
  // Before any batch has been aligned, the per-axis sigma taken for a
  // batch's tilt error (AlignmentCounters::tilt_sigma_deg): the stamps'
  // absolute tilt is the GPS/INS attitude (0.02 rad per sample at 33 Hz)
  // averaged over the first window's 16 frames, about 0.1 deg.
  double tilt_sigma_prior_deg = 0.1;
  Status Validate() const;
};

struct Alignment {
  enum class Outcome { kAligned, kTooLittleOverlap, kRefused, kOff };
  Outcome outcome = Outcome::kOff;
  int cells = 0;                        // overlapped known cells used
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // (x0, y0)
  Eigen::Vector3d correction = Eigen::Vector3d::Zero();  // (c, g_x, g_y): the batch minus the map, to apply (g = 0 without fit_tilt)
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();    // the plane fit's tilt (g_x, g_y), applied or not
  double share = 1;                     // the fraction of it ApplyAlignment removes (AlignmentOptions::share)
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double residual_sigma_m = 0;          // robust scatter of the cell residuals after the fit
  double tilt_deg() const;             // of `gradient`
  std::string why;                      // for kRefused: what was implausible
};

// The correction of `batch` against `map` (read only). Never NaN: a fit that
// is not finite is refused.
Alignment FitAlignment(const ElevationMap& map, const PointBatch& batch, const AlignmentOptions& options);

// Subtracts share x a kAligned correction from every point and adds its
// variance at the point; any other outcome leaves the batch as it is.
void ApplyAlignment(const Alignment& a, PointBatch* batch);

// Running counts for reports and the monitor.
struct AlignmentCounters {
  uint64_t aligned = 0, too_little_overlap = 0, refused = 0;
  double sum_abs_offset_m = 0, max_abs_offset_m = 0, max_tilt_deg = 0;
  double sum_tilt_var = 0;  // sum over aligned batches of share |g|^2 / 2 [rad^2] (tilt_sigma_deg)
  double tilt_sigma_used_deg = 0;  // the last tilt_sigma_deg the landing scorer was given (reports)
  void Count(const Alignment& a);
  // The per-axis sigma of one batch's tilt error, from the tilts the
  // batches were found at against the map: a batch's fitted gradient g is
  // its tilt error minus the map's, and the map's is the average of about
  // n earlier batches' (n / (n + 1) = share, AlignmentOptions::share), so
  // E|g|^2 = 2 (1 + 1/n) sigma^2 = 2 sigma^2 / share per axis pair. Pooled
  // with tilt_sigma_prior_deg as one batch. With truth poses it falls to
  // the prior's share (~0.04 deg after five batches); with own stamps it is
  // their real tilt error (seq120: 0.15 deg, where the batches' tilts
  // against the truth were 0.14 deg RMS per axis).
  double tilt_sigma_deg(const AlignmentOptions& o) const;
};

}  // namespace touchdown::map
