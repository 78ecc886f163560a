#pragma once
// Fixed-lag sliding-window bundle adjustment (DESIGN §6, "beyond the seed"):
// the online motion stamp meant to be good enough for RMFPP. Over the last
// `window_frames` frames: feature reprojection (robust), GPS/INS position
// and attitude priors (each frame's prior is the local fit of the samples
// around it, with its covariance), the body displacement between
// consecutive frames integrated from the GPS/INS velocities, and a
// smooth-motion prior (white acceleration and angular acceleration).
// Ceres, Schur complement (dense at these sizes, sparse with SuiteSparse
// for long windows), warm started. A frame leaving the window gets its
// final stamp (a fixed delay of window_frames frames) and is marginalised:
// its factors, and the landmarks it saw with all their observations, are
// linearised and reduced by the Schur complement to a Gaussian prior on the
// frames that remain (MarginalPrior), so the past's information stays in
// the window. Those landmarks' observations are spent; the tracks start
// again as new landmarks in the frames still to come. (Off: the old frames
// stay as fixed anchors held at their final pose instead.)

#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/stamping/consistent_chain.h"
#include "modules/stamping/gpsins_history.h"
#include "modules/stamping/imu_preintegration.h"
#include "modules/stamping/marginal_prior.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown::stamping {

// The IMU between frames (issue 27), when the vehicle has one and its samples
// are given (WindowStamper::AddImu): each pair of consecutive frames is held
// to the preintegrated gyro and accelerometer (Forster et al. 2017), with a
// velocity and the gyro and accelerometer biases as states of every frame
// (the biases a random walk from frame to frame). Defaults: a tactical MEMS
// unit of the ADIS16495-1 class (README "Motion stamping with an IMU").
struct WindowImuOptions {
  bool enabled = true;  // fuse the IMU when samples come; false: ignore them
  ImuNoise noise;       // white noise densities
  // Bias random walks [rad/s/sqrt(s)], [m/s^2/sqrt(s)]: the datasheet's in-run
  // stabilities (0.8 deg/h, 3.2 ug) reached in 10 s, ten times faster than
  // the simulator's unit wanders, for temperature and for a unit we did not measure.
  double gyro_bias_walk = 0.8 * M_PI / 180 / 3600 / std::sqrt(10.0);
  double accel_bias_walk = 3.2e-6 * 9.80665 / std::sqrt(10.0);
  // Prior sigma of the turn-on biases per axis (a generic MEMS unit's, loose:
  // the window estimates them): 0.1 deg/s and 5 mg.
  double gyro_bias_sigma = 0.1 * M_PI / 180;
  double accel_bias_sigma = 0.05;
  double max_gap_s = 0.05;  // a longer gap between samples breaks the IMU link between two frames
  // The IMU's relative motion between two frames is checked against the
  // GPS/INS's (attitude change, velocity change) before it is used: beyond
  // this many sigmas (plus a floor of 0.1 deg and 0.2 m/s, for biases
  // not yet estimated: 0.1 deg/s and 5 mg over a frame interval are 0.04 deg
  // and 0.02 m/s) the pair is left to the GPS/INS and flagged (a bad unit,
  // or its clock disagreeing with the GPS/INS's), and the next five pairs
  // must agree before the IMU is used again.
  double max_disagreement_sigmas = 6;
  Status Validate() const;
};

struct WindowOptions {
  int window_frames = 16;           // optimised frames (the stamp delay)
  // Frames leaving the window are marginalised (their factors and their
  // landmarks' reduced to a Gaussian prior on the frames that remain). Off:
  // they stay behind as `fixed_frames` anchors held at their final pose.
  bool marginalize = true;
  int fixed_frames = 3;             // anchors, when not marginalising
  double pixel_sigma = 0.5;         // feature noise [px]
  double huber_sigmas = 3;          // robust loss on reprojection, in sigmas
  double gps_outlier_m = 8;         // a frame's GPS/INS prior this far from the window's consensus offset is an outlier
  double gps_position_sigma_m = 3.0;  // per sample, per axis
  double gps_attitude_sigma_rad = 0.02;  // per sample, per axis (quaternion sigma 0.01 ~ 0.02 rad)
  double gps_window_s = 0.2;        // samples within this of a frame time form its prior
  // GPS/INS velocity noise per sample [m/s]: each pair of consecutive
  // frames is held to the body displacement the velocities integrate to
  // (sigma = this * dt / sqrt(samples)); 0 = velocities unused.
  double gps_velocity_sigma_mps = 0.05;
  double accel_sigma = 0.3;         // [m/s^2 per sqrt(s)] smooth-motion prior
  double angular_accel_sigma = 0.5;   // [rad/s^2 per sqrt(s)]: loose enough to follow a banked turn at 2.5 frames/s
  // Prior on the anchors at their final pose. Tight: with the velocities
  // holding consecutive frames to millimetres, a loose anchor lets each
  // solve shift the whole window, and frames finalised a solve apart
  // disagree by that shift (seqseed: 0.1 m gives 0.57 m RMSE, 0.02 m 0.19 m).
  double anchor_position_sigma_m = 0.02;
  double anchor_rotation_sigma_rad = 0.001;
  double min_parallax_deg = 1.0;    // to triangulate a new landmark
  bool sticky_landmarks = true;     // keep the last solve's landmarks before adding others
  int max_landmarks = 70;           // per solve (bounded time): every frame held, then the best-observed
  int min_observations = 3;         // window frames a landmark must be seen in to enter a solve
  int max_iterations = 10;          // warm started: the solves converge in a few (8, 10 and 15 give the same stamps on seqseed)
  // SPARSE_SCHUR (SuiteSparse) when set or for windows over 30 frames; else
  // DENSE_SCHUR, measured faster at these sizes (a 15-pose Schur complement).
  bool sparse_schur = false;
  // Offline: keep every frame, initialise each from its GPS/INS prior, and
  // solve once at Flush() — full bundle adjustment over the whole sequence
  // (sparse Schur), as the seed's offline SBA.
  bool batch = false;
  // The camera-to-GPS/INS clock offset (issue 27) as a state: a frame
  // stamped t was taken at t - offset (positive: the camera's stamps run
  // late), so each frame's GPS/INS priors are moved to t - offset along the
  // GPS/INS velocity and body rate, and the velocity-integrated displacement
  // by offset times the velocity change. Observable where the motion
  // changes (turns, attitude swings), through the tracks' relative
  // rotations against the GPS/INS attitude. Off: the stamps are taken as exact.
  bool estimate_time_offset = false;
  double time_offset_prior_s = 0;      // prior mean
  double time_offset_sigma_s = 0.03;   // prior sigma
  // An estimate beyond this is not believed: the offset is held at its prior
  // from then on (the GPS/INS-only timing) and every later frame says so.
  double max_time_offset_s = 0.1;
  // The GPS position error's slow part (issue 27) as a state: a first-order
  // Gauss-Markov bias per axis with this steady-state sigma and time
  // constant, one 3-vector per frame chained by the process (b' = -b/tau +
  // white), so that the relative motion follows the velocities and the
  // tracks while the bias wanders. gps_position_sigma_m is then the white
  // part. 0 = off (the seed's white model).
  double gps_bias_sigma_m = 0;
  double gps_bias_tau_s = 60;
  // The GPS/INS velocity bias (issue 27) as one state for the run (the
  // velocities read v + bv), with this zero-mean prior sigma per axis
  // [m/s]; the velocity-integrated displacement is then d - bv dt. Over
  // minutes the GPS positions (their bias bounded, the velocity bias
  // integrating) tell it. 0 = off.
  double gps_velocity_bias_sigma_mps = 0;
  // The INS attitude's slow drift (issue 27) as a state: a rotation in body
  // axes per frame (the unit reads R Exp(b)), a random walk from frame to
  // frame with this density [rad/sqrt(s)], and zero mean with
  // gps_attitude_bias_sigma_rad on the oldest frame (the unit's alignment),
  // so that the absolute attitude follows what the IMU, the GPS and the
  // tracks tell where they tell it, and the INS elsewhere.
  // gps_attitude_sigma_rad is then the white part. 0 = off.
  double gps_attitude_walk_rad_per_sqrt_s = 0;
  double gps_attitude_bias_sigma_rad = 0.002;
  WindowImuOptions imu;
  // Final stamps re-stamped against the frames before them so that they
  // agree over an RMFPP reference's span (ConsistentChain; not in batch).
  ChainOptions chain;
  Status Validate() const;
};

struct StampResult {
  uint64_t frame_index = 0;
  double t_s = 0;
  bool ok = false;
  // Not ok because the frame lies outside the GPS/INS the method has (before
  // the first sample, or past the last at a stream's end): expected at the
  // ends of a run, not a failure.
  bool outside_gps = false;
  Rigid3d world_from_cam;
  std::string status;  // "ok", or why not / what was unusual (no GPS/INS, few features, GPS outlier)
};

// The estimated camera-to-GPS/INS time offset (WindowOptions::estimate_time_offset).
struct TimeOffsetEstimate {
  double offset_s = 0;         // frame stamp minus the time it was taken
  double sigma_s = NAN;        // from the solve's covariance (NaN when it could not be computed)
  bool held_at_prior = false;  // the estimate ran beyond max_time_offset_s and was abandoned
};

class WindowStamper {
 public:
  WindowStamper(const WindowOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body, const LocalFrame& frame);
  ~WindowStamper();

  // GPS/INS in time order; bad samples are rejected and counted (see GpsInsHistory).
  Status AddGpsIns(const GpsInsSample& s) { return gps_.Add(s); }
  // IMU samples (the GPS/INS clock), in time order. A sample out of order,
  // not finite, or beyond any unit's range is rejected with an error naming
  // it. Without any, the window is GPS/INS-only, as without an IMU.
  Status AddImu(const ImuSample& s);
  struct ImuCounters {
    uint64_t accepted = 0, rejected = 0;
    uint64_t linked = 0;     // frame pairs held by the IMU
    uint64_t gaps = 0;       // pairs the samples did not cover (gap, ended, not yet arrived)
    uint64_t disagreed = 0;  // pairs whose IMU motion the GPS/INS contradicted
    uint64_t probation = 0;  // agreeing pairs left unused after a disagreement
  };
  const ImuCounters& imu_counters() const { return imu_counters_; }
  // The newest frame's gyro and accelerometer bias estimates; nullopt without an IMU.
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> imu_bias() const;
  // A tracked frame (its GPS/INS around its time should have been added).
  // Returns the stamps of frames that became final.
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f);
  // Finalises every frame still in the window.
  std::vector<StampResult> Flush();

  // Newest frame's current estimate (lag 0).
  std::optional<Rigid3d> Latest() const;
  // Camera pose extrapolated to time t (constant velocity from the last two estimates).
  std::optional<Rigid3d> PredictPose(double t) const;
  // Where a track's landmark should appear in a camera at `pose`: the
  // tracker's predicted search start (seed ch. 4). nullopt when the track
  // has no landmark yet or it is behind the camera.
  std::optional<Eigen::Vector2d> PredictPixel(uint64_t track_id, const Rigid3d& pose) const;
  // Landmarks in the window (sparse 3-D feature points for the depth reference plane).
  std::vector<Eigen::Vector3d> Landmarks() const;
  const GpsInsHistory& gps() const { return gps_; }
  double last_solve_ms() const { return last_solve_ms_; }
  // Times the window slid away from the GPS/INS and was reset to it.
  int resets() const { return resets_; }
  // Final stamps the chain fitted, and those it predicted (ConsistentChain).
  int chain_fitted() const { return chain_.fitted(); }
  int chain_predicted() const { return chain_.predicted(); }
  int chain_followed() const { return chain_.followed(); }  // along the IMU-tied increments
  // The newest frame's GPS position bias estimate (ENU); nullopt when not estimated.
  std::optional<Eigen::Vector3d> gps_bias() const;
  // The newest frame's INS attitude bias estimate (body axes, rad); nullopt when not estimated.
  std::optional<Eigen::Vector3d> gps_attitude_bias() const;
  // The time offset's current estimate; nullopt when it is not estimated.
  std::optional<TimeOffsetEstimate> time_offset() const;

 private:
  struct FrameState {
    uint64_t index = 0;
    double t = 0;
    double q[4] = {0, 0, 0, 1};  // world_from_cam rotation, Eigen order (x, y, z, w)
    double p[3] = {0, 0, 0};     // camera centre
    double bias[3] = {0, 0, 0};  // GPS position bias (ENU), when gps_bias_sigma_m > 0
    double abias[3] = {0, 0, 0};  // INS attitude bias (body axes), when gps_attitude_walk_rad_per_sqrt_s > 0
    // With an IMU: body velocity (ENU) and the gyro and accelerometer biases,
    // and the preintegrated IMU from the previous frame (imu_from).
    double v[3] = {0, 0, 0}, bg[3] = {0, 0, 0}, ba[3] = {0, 0, 0};
    std::shared_ptr<const ImuPreintegration> imu;
    uint64_t imu_from = 0;
    double imu_offset = 0;  // the time offset the preintegration's span was taken with
    Eigen::Vector3d imu_wa = Eigen::Vector3d::Zero(), imu_wb = Eigen::Vector3d::Zero();  // rate at the span's ends
    Eigen::Vector3d imu_fa = Eigen::Vector3d::Zero(), imu_fb = Eigen::Vector3d::Zero();  // specific force there
    std::string imu_note;   // why the frame has no IMU link to the previous one (empty: linked, or no IMU)
    // Its pose relative to the IMU-linked previous frame from the solve that
    // finalised that one (for the chain).
    bool has_inc = false;
    Rigid3d inc;
    bool imu_disagreed = false;
    bool fixed = false, has_gps = false, estimated = false, gps_outlier = false;
    Eigen::Vector3d gps_p = Eigen::Vector3d::Zero();  // body position
    double gps_p_sigma = 1;
    Eigen::Quaterniond gps_q = Eigen::Quaterniond::Identity();  // world_from_body
    double gps_q_sigma = 1;
    // GPS/INS body velocity (ENU) and body-frame angular rate at the frame's
    // stamp: how its priors move with the time offset.
    Eigen::Vector3d gps_v = Eigen::Vector3d::Zero(), gps_w = Eigen::Vector3d::Zero();
    // Body displacement from the previous frame (index disp_from) by the
    // GPS/INS velocities, taken when this frame arrives (the history is
    // trimmed later; the offline solve needs it at Flush).
    bool has_disp = false;
    uint64_t disp_from = 0;
    double disp_t0 = 0;  // disp_from's time
    Eigen::Vector3d disp = Eigen::Vector3d::Zero();
    Eigen::Vector3d disp_dv = Eigen::Vector3d::Zero();  // velocity at this frame minus at disp_from (time offset)
    int disp_samples = 0;
    double anchor_q[4] = {0, 0, 0, 1}, anchor_p[3] = {0, 0, 0};  // the final pose, once fixed
    std::vector<std::pair<uint64_t, Eigen::Vector2d>> obs;  // track id, normalised xy
    std::vector<std::pair<uint64_t, Eigen::Vector2d>> all_obs;  // as tracked (obs loses spent landmarks)
    int features = 0;
    std::string status;
  };
  struct Landmark {
    double X[3] = {0, 0, 0};
    bool initialised = false;
  };

  struct OwnedFactor {
    std::unique_ptr<ceres::CostFunction> cost;
    bool robust = false;  // Huber on the reprojection
    std::vector<double*> blocks;
  };

  void GpsPrior(FrameState* f) const;
  // Preintegrates the IMU from frame a to frame b (at the current time
  // offset and a's biases), checked against the GPS/INS; b.imu stays empty
  // (and b says why) when the samples do not cover the span or disagree,
  // there or over [long_t0, b] (NaN: not checked).
  void LinkImu(const FrameState& a, FrameState* b, double long_t0 = NAN);
  void Triangulate();
  // Every factor over the active frames and the landmarks chosen for the solve.
  void BuildFactors(const std::vector<FrameState*>& active, std::vector<OwnedFactor>* out);
  void Solve();
  void Marginalize();
  StampResult Result(const FrameState& f) const;
  // The final stamp: Result, through the chain when it is on.
  StampResult Final(const FrameState& f);
  // Before frame a leaves: b's pose relative to it in the current solve, when the IMU links them.
  void KeepIncrement(const FrameState& a, FrameState* b) const;
  static Rigid3d Pose(const FrameState& f);

  WindowOptions o_;
  PinholeCamera camera_;
  Rigid3d cam_from_body_;
  GpsInsHistory gps_;
  std::deque<FrameState> frames_;
  std::map<uint64_t, Landmark> landmarks_;
  std::set<uint64_t> used_;  // landmarks in the last solve
  std::unique_ptr<ceres::LossFunction> huber_;
  bool estimating_offset() const { return o_.estimate_time_offset && !offset_held_; }
  // The time-offset state (one block, in every GPS/INS factor when estimated).
  double offset_[1] = {0};
  double offset_sigma_ = NAN;
  bool offset_held_ = false;
  uint64_t offset_solves_ = 0;
  bool estimating_bias() const { return o_.gps_bias_sigma_m > 0; }
  bool estimating_abias() const { return o_.gps_attitude_walk_rad_per_sqrt_s > 0; }
  bool estimating_vbias() const { return o_.gps_velocity_bias_sigma_mps > 0 && o_.gps_velocity_sigma_mps > 0; }
  double vbias_[3] = {0, 0, 0};  // the GPS/INS velocity bias (ENU), when estimated
  // IMU samples (bounded like the GPS/INS history); the window carries the
  // IMU states from the first sample on.
  std::vector<ImuSample> imu_samples_;
  bool using_imu_ = false;
  ImuCounters imu_counters_;
  int imu_probation_ = 0;
  Eigen::Vector3d last_bg_ = Eigen::Vector3d::Zero(), last_ba_ = Eigen::Vector3d::Zero();  // the newest frame's, kept past Flush
  Eigen::Vector3d last_abias_ = Eigen::Vector3d::Zero();  // the newest frame's INS attitude bias, kept past Flush
  // What the marginalised frames left: a prior over (frame index, 0 = q / 1 = p / 2 = time offset / 3 = GPS bias /
  // 4 = velocity / 5 = gyro bias / 6 = accelerometer bias / 7 = INS attitude bias /
  // 8 = GPS/INS velocity bias) blocks.
  std::optional<MarginalPrior> prior_;
  std::vector<std::pair<uint64_t, int>> prior_keys_;
  double last_solve_ms_ = 0;
  int resets_ = 0;
  ConsistentChain chain_;
};

}  // namespace touchdown::stamping
