#pragma once
// Analytic motion stamping (seed ch. 5, every subsection). Per frame, with a
// fixed delay of M_f frames:
//  5.2.1 orientation: the polar factor of Q = sum_i w_i R_i over preliminary
//        rotations from feature tracks (essential matrix or homography
//        against each of the last M_p stamped frames, whichever fits better,
//        RANSAC) and from GPS/INS interpolation (eq. 5.3), weights falling
//        with the time between the frame and the data;
//  5.2.2 location: one linear least-squares system stacking the weighted
//        k-th order polynomial fit of the calibrated GPS/INS locations
//        around t (eq. 5.4: rows normalised, scaled by exp(-dt^2 / 2 s1^2))
//        and the feature equations against past stamped frames (eq. 5.5:
//        first two rows, normalised, scaled by rho (1 - exp(-dt^2 / 2 s2^2)))
//        for the N longest-tracked features, unknowns the polynomial
//        coefficients and each feature's depth; T = (a10, a20, a30);
//  5.2.3 nonlinear refinement: bundle adjustment (Ceres, robust) of the
//        current pose and the features with the last M_p poses held fixed —
//        plus, beyond the seed (whose refinement drifted), priors on the
//        polynomial fit's location and the polar-factor orientation;
//  5.2.4 the first frame uses GPS/INS only.
// The features' depths give sparse 3-D points for the RMFPP reference plane.

#include <array>
#include <deque>
#include <map>
#include <optional>
#include <vector>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/stamping/gpsins_history.h"
#include "modules/stamping/window_ba.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown::stamping {

struct AnalyticOptions {
  int past_frames = 5;          // M_p
  int future_frames = 2;        // M_f: the fixed delay, in frames
  int poly_order = 2;           // k
  double sigma1_s = 1.0;        // polynomial-fit time weighting (eq. 5.4)
  double sigma2_s = 1.0;        // feature-equation time weighting (eq. 5.5)
  double rho = 3.0;             // feature vs polynomial weight
  int features = 60;            // N longest-tracked features of the current frame
  double gps_rotation_weight = 1.0;
  double feature_rotation_weight = 1.0;
  double rotation_weight_tau_s = 2.0;  // w = weight * exp(-dt^2 / 2 tau^2)
  double pixel_sigma = 0.5;
  // Beyond the seed: a stacked location further than this from the
  // polynomial fit alone is rejected for it (the feature rows' feedback
  // through the past stamps running away).
  double max_feature_shift_m = 5.0;
  // 5.2.3. Off by default: with the past poses fixed it drifts (measured, as the
  // seed found: altitude errors of tens of metres) even with the priors below.
  bool refine = false;
  double gps_position_sigma_m = 3.0;   // per GPS/INS sample: the refinement's location prior
  double orientation_sigma_rad = 0.01;  // the refinement's prior on the polar-factor orientation
  Status Validate() const;
};

class AnalyticStamper {
 public:
  AnalyticStamper(const AnalyticOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                  const LocalFrame& frame);

  Status AddGpsIns(const GpsInsSample& s) { return gps_.Add(s); }
  // Stamps the frame (its GPS/INS up to M_f frames later should be in).
  StampResult AddFrame(const tracking::TrackedFrame& f);
  // Camera-frame feature points of the last stamped frame, in the world.
  const std::vector<Eigen::Vector3d>& Points() const { return points_; }

 private:
  struct Past {
    uint64_t index;
    double t;
    Rigid3d world_from_cam;
    std::map<uint64_t, Eigen::Vector2d> obs;
  };
  std::optional<Rigid3d> GpsCameraPose(double t) const;

  AnalyticOptions o_;
  PinholeCamera camera_;
  Rigid3d cam_from_body_;
  GpsInsHistory gps_;
  std::deque<Past> past_;
  std::vector<Eigen::Vector3d> points_;
  double frame_dt_ = 0.4;  // running estimate of the frame interval
};

}  // namespace touchdown::stamping
