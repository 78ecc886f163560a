#pragma once
// Iterated extended Kalman filter motion stamping (seed ch. 4, every
// subsection). State (eq. 4.20): per main-filter feature its projection y0
// on the reference image plane and its depth rho there; the camera's attitude
// Omega and position T relative to the reference camera (X_cur = R(Omega) X_ref + T),
// its angular and linear velocity omega, V (camera frame, Brownian, eqs.
// 4.10-4.11); the vehicle pose at the reference time Omega_wr, T_wr
// (world_from_body); the camera-to-GPS/INS mounting Omega_rel, T_rel
// (body_from_cam); the focal length f (a random walk, optional).
//  * evolution by any dt >= 0 (eqs. 4.6-4.16), Sigma_w scaled by dt (4.5.7);
//  * separate evolve/innovate pairs for frames (eq. 4.17) and GPS/INS (eqs.
//    4.18-4.19), each at its own time (4.5.1);
//  * iterated innovation (eqs. 4.23-4.31, Joseph form);
//  * predicted feature positions for the tracker after a frame's evolution;
//  * new features in 3-state subfilters (eqs. 4.32-4.34) promoted into the
//    main filter (eqs. 4.35-4.37) when their depth variance reaches the main
//    filter's mean or a fixed threshold, never during the first 10 feature
//    evolve/innovate pairs (4.5.3);
//  * recentering (eqs. 4.38-4.45) when no feature of the reference image is
//    left, the covariance carried through the transformation's Jacobian.
// Depth is carried as inverse depth q = 1/rho (the seed's rho, Civera et al.
// 2008): with rho itself the first updates over a few-centimetre baseline
// linearise a bilinear model at zero parallax and the filter becomes
// overconfident (measured: relative-pose errors at 25 sigma), which inverse
// depth avoids; every rule stated on rho (promotion, points) uses 1/q.
// Attitudes are held as rotation matrices with 3-dof left perturbations
// (R <- Exp(d) R) in the covariance, which is the seed's quaternion model
// without its normalisation step and without the axis-angle singularity.
// Beyond the seed: a chi-square gate drops features whose innovation is
// inconsistent (tracker slips), and a new feature's arbitrary depth is the
// current median feature depth when there is one.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "modules/stamping/gpsins_history.h"
#include "modules/stamping/window_ba.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown::stamping {

struct IekfOptions {
  int max_features = 40;               // N: features in the main filter
  int max_subfilters = 60;             // features waiting for a depth
  int iterations = 3;                  // innovation iterations per measurement
  double pixel_sigma = 1.0;            // feature measurement noise [px]
  double initial_depth_m = 150;        // a new feature's arbitrary depth when nothing better is known
  double initial_inverse_depth_sigma_frac = 1.0;  // sigma of 1/rho as a fraction of 1/rho (reaches infinity at 1 sigma)
  double initial_velocity_sigma_mps = 10;
  double initial_rate_sigma_radps = 0.3;
  double accel_sigma = 1.0;            // Sigma_w for V: (m/s)^2 per second
  double angular_accel_sigma = 0.5;    // Sigma_w for omega: (rad/s)^2 per second (follows a banked turn)
  double gps_position_sigma_m = 3.0;   // per GPS/INS sample, per axis
  double gps_attitude_sigma_rad = 0.02;  // per axis (quaternion sigma 0.01 is about 0.02 rad)
  double mount_rotation_sigma_rad = 0.005;  // prior on Omega_rel ("relatively small")
  double mount_translation_sigma_m = 0.02;  // prior on T_rel
  bool estimate_focal = false;         // f as a random walk
  double focal_walk_sigma_px = 0.5;    // per sqrt(s)
  int warmup_innovations = 10;         // no promotion before this many feature innovations
  double promote_depth_sigma_m = 5.0;  // fixed promotion threshold on sigma(rho)
  int min_innovations_between_recentering = 5;
  bool promote_with_pose_uncertainty = true;  // beyond the seed (see UpdateSubfilters)
  // Beyond the seed (whose Omega_wr, T_wr are constants, eqs. 4.12-4.13): a
  // random walk on the reference pose, per sqrt(s), standing for the visual
  // drift the filter cannot see: promotions with zero cross-covariance
  // (4.5.5) make the chain of references look exact, and without this the
  // filter ends up trusting it over the GPS/INS (measured: 14 m off after a
  // lawnmower turn). 0 = the seed's model.
  double reference_walk_sigma_m = 1.0;
  double reference_walk_sigma_rad = 0.01;
  double gate_chi2 = 16.0;             // per feature, 2 dof; 0 disables
  Status Validate() const;
};

class IekfStamper {
 public:
  struct Counters {
    uint64_t feature_innovations = 0, gps_innovations = 0, promoted = 0, recenterings = 0, gated = 0,
             subfilters_created = 0, rejected_gps = 0, lost = 0, behind = 0, reinitialised = 0;
  };

  IekfStamper(const IekfOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
              const LocalFrame& frame);

  // GPS/INS evolve + innovate at the sample's time. A bad or out-of-order
  // sample (earlier than the filter) is rejected with an error naming why.
  Status AddGpsIns(const GpsInsSample& s);
  // Feature evolution to a frame's time (dt >= 0); afterwards PredictPixel
  // gives each track's predicted position for the tracker.
  Status EvolveTo(double t);
  std::optional<Eigen::Vector2d> PredictPixel(uint64_t track_id) const;
  // Feature innovation for the frame (evolving to its time first if needed),
  // feature and subfilter bookkeeping, recentering; the frame's motion stamp.
  StampResult AddFrame(const tracking::TrackedFrame& f);

  bool initialised() const { return initialised_; }
  std::optional<Rigid3d> WorldFromCam() const;
  // Main-filter features in the world (sparse points for the RMFPP reference plane).
  std::vector<Eigen::Vector3d> Points() const;
  struct FeatureEstimate {
    uint64_t track_id = 0;
    Eigen::Vector3d world = Eigen::Vector3d::Zero();
    double depth_m = 0, depth_sigma_m = 0;  // along the reference camera's axis
  };
  std::vector<FeatureEstimate> Features() const;
  const Counters& counters() const { return counters_; }
  int main_features() const { return static_cast<int>(x_.features.size()); }
  int subfilters() const { return static_cast<int>(subs_.size()); }
  double time() const { return t_; }
  double focal_px() const { return x_.f; }  // the filter's focal length (fx) estimate
  // Recentering (eqs. 4.38-4.45); AddFrame does it when no feature of the
  // reference image is left. Public so its invariance can be checked.
  void Recenter();

 private:
  struct Feature {
    uint64_t id = 0;
    Eigen::Vector2d y0 = Eigen::Vector2d::Zero();
    double q = 0;  // inverse depth 1 / rho
    bool of_reference = false;  // initialised at the reference image
  };
  struct State {
    std::vector<Feature> features;
    // X_cur = cur_from_ref X_ref: the seed's R(Omega), T (camera at the
    // reference time to the camera now).
    Rigid3d cur_from_ref;
    Eigen::Vector3d omega = Eigen::Vector3d::Zero();  // angular velocity, current camera frame
    Eigen::Vector3d v = Eigen::Vector3d::Zero();      // linear velocity V, current camera frame
    Rigid3d world_from_ref_body;  // the vehicle at the reference time: Omega_wr, T_wr
    Rigid3d body_from_cam;        // the camera's mounting: Omega_rel, T_rel
    double f = 1;
    int dim() const { return 3 * static_cast<int>(features.size()) + 25; }
    int base() const { return 3 * static_cast<int>(features.size()); }
  };
  struct Subfilter {
    uint64_t id = 0;
    Eigen::Vector3d x = Eigen::Vector3d::Zero();  // y_tau (2), 1 / rho_tau
    Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
    Rigid3d tau_from_ref;  // the camera at the subfilter's start tau: Omega(tau|tau), T(tau|tau)
    Eigen::Vector2d last_px = Eigen::Vector2d::Zero();
  };

  static State Plus(const State& s, const Eigen::VectorXd& d);
  static Eigen::VectorXd Minus(const State& a, const State& b);
  Rigid3d BodyPose(const State& s) const;  // eqs. 4.18-4.19 as world_from_body
  Eigen::Vector2d Project(const State& s, const Eigen::Vector3d& x_cam) const;
  void Initialise(const tracking::TrackedFrame& f);
  void Evolve(double dt);
  void JosephUpdate(const Eigen::MatrixXd& H, const Eigen::MatrixXd& PHt, const Eigen::MatrixXd& L, double noise_var,
                    const Eigen::MatrixXd* noise);
  // Predicted measurement of main feature k and its Jacobian blocks (feature
  // y0, q; pose Omega, T; focal f); false when it is behind the camera.
  bool FeatureModel(const State& s, int k, Eigen::Vector2d* h, Eigen::Matrix<double, 2, 3>* Hf,
                    Eigen::Matrix<double, 2, 6>* Hp, Eigen::Vector2d* Hfoc) const;
  Eigen::Vector2d Measured(const tracking::Observation& o) const;
  void InnovateFeatures(const std::vector<const tracking::Observation*>& obs);
  void RemoveFeatures(const std::vector<bool>& keep);
  void UpdateSubfilters(const tracking::TrackedFrame& f);
  double MedianDepth() const;

  IekfOptions o_;
  PinholeCamera camera_;
  Rigid3d cam_from_body_;
  GpsInsHistory gps_;
  bool initialised_ = false;
  double t_ = 0;
  State x_;
  Eigen::MatrixXd P_;
  std::vector<Subfilter> subs_;
  Counters counters_;
  int innovations_since_recenter_ = 0;
  double aspect_ = 1;  // fy / fx
};

}  // namespace touchdown::stamping
