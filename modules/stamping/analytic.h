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
  double refine_huber_sigmas = 3.0;     // reprojection residuals past this many pixel sigmas are down-weighted
  int refine_min_residuals = 10;        // fewer past-frame observations: no refinement
  int refine_max_iterations = 10;
  double refine_max_gps_distance_m = 50;  // a refined location further from the GPS/INS is a bad feature set: dropped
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
  // 5.2.1: the polar factor of the weighted preliminary rotations (GPS/INS
  // and, from each past frame the tracks link, the feature rotation);
  // *track_rotations counts the past frames that gave one.
  Eigen::Matrix3d Orientation(double t, const Rigid3d& gps_world_from_cam, const std::map<uint64_t, Eigen::Vector2d>& cur,
                              int* track_rotations) const;
  // 5.2.2: the location from the polynomial fit of the GPS/INS (eq. 5.4)
  // with the feature equations (eq. 5.5) in one least-squares system, and
  // the features' depths along their rays.
  struct Location {
    Eigen::Vector3d world_t_cam = Eigen::Vector3d::Zero();  // the stacked solution (or the fit alone, when rejected)
    Eigen::Vector3d poly_world_t_cam = Eigen::Vector3d::Zero();  // the polynomial fit alone: the refinement's prior
    double gps_weight = 0;  // effective number of GPS/INS samples in the fit
    std::vector<const tracking::Observation*> features;  // the N longest-tracked, as in the system
    std::vector<double> depth;  // per feature: its ray's lambda (<= 0: unknown)
    bool shift_rejected = false;  // the stacked location ran away from the fit (max_feature_shift_m)
  };
  Location Locate(const tracking::TrackedFrame& f, double t, const Rigid3d& gps_world_from_cam,
                  const Eigen::Matrix3d& world_R_cam) const;
  // 5.2.3: the current pose and the features' points refined by their
  // reprojections, the past poses fixed, with the fit and orientation as priors.
  Rigid3d Refine(const Rigid3d& world_from_cam, const Location& loc, const Rigid3d& gps_world_from_cam,
                 std::vector<Eigen::Vector3d>* points, const std::vector<bool>& use) const;

  AnalyticOptions o_;
  PinholeCamera camera_;
  Rigid3d cam_from_body_;
  GpsInsHistory gps_;
  std::deque<Past> past_;
  std::vector<Eigen::Vector3d> points_;
  double frame_dt_ = 0.4;  // running estimate of the frame interval
};

}  // namespace touchdown::stamping
