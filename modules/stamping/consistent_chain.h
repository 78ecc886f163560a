#pragma once
// Stamps that agree with each other over an RMFPP reference's span (issue 21).
//
// RMFPP folds each frame in with its pose relative to the reference, 8 to 40
// frames back. What it needs is not an absolute pose but relative ones that
// agree to a tenth of a pixel. The sliding-window stamps do not: each frame
// is finalised by a different solve, and from solve to solve the window moves
// as a whole by what the new GPS/INS and tracks tell it (seq120: relative
// centres off by 0.1-0.7 m and rotations by 0.2-1.7 px across a reference,
// where the GPS/INS velocities alone integrate to 1-4 cm).
//
// The chain re-stamps each final frame against the frames before it, which
// stay where they were put. Its centre is the previous chain frame's plus
// the body displacement the GPS/INS velocities integrate to. Its rotation
// is fitted to the tracks it shares with up to `pairs` earlier chain frames
// by the coplanarity of each track's two rays with the baseline between
// their centres (Gauss-Newton, Huber), with the stamps' relative rotation
// as the prior. Coplanarity needs no landmark depth, so nothing about the
// structure is inherited from frame to frame; it fixes the rotation about
// the motion and about the optical axis, not about the image-plane axis
// across the motion, whose image shift runs along the epipolar lines (a
// pitch error there reads as a terrain height error; no track geometry
// separates the two). That one keeps the stamps' increments. The chain is
// pulled toward the window's stamps with time constant `follow_s`, so it
// neither drifts off nor shifts between frames by more than the pull's
// share of their difference.

#include <cstdint>
#include <deque>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::stamping {

struct ChainOptions {
  bool enabled = true;
  int frames = 48;                   // earlier chain frames kept to pair with (>= a reference's 40)
  int pairs = 6;                     // earlier frames each frame is fitted against (1, 2, 4, ... back)
  double pixel_sigma = 0.2;          // track noise [px]
  double huber_sigmas = 3;
  double follow_s = 60;              // pull toward the window's stamps, time constant [s]
  double step_rotation_deg = 0.05;   // prior: the stamps' relative rotation from the previous frame, per axis
  double min_baseline_m = 1.0;       // shorter baselines are not paired
  int min_tracks = 20;               // fewer shared tracks (over all pairs) and the frame is predicted, not fitted
  double max_correction_deg = 0.5;   // a fit moving the prediction further is not used
  // Hold the rotation about the image-plane axis across the motion at the
  // stamps' increments (off: left to the fit's prior, which cannot hold it).
  bool hold_gauge = true;
  Status Validate() const;
};

class ConsistentChain {
 public:
  struct Input {
    uint64_t index = 0;
    double t = 0;
    Rigid3d stamp;  // world_from_cam, the window's final stamp
    const std::vector<std::pair<uint64_t, Eigen::Vector2d>>* obs = nullptr;  // track id, normalised xy
    // Body displacement from the previous frame by the GPS/INS velocities.
    bool has_disp = false;
    uint64_t disp_from = 0;
    Eigen::Vector3d disp = Eigen::Vector3d::Zero();
    // With an IMU: the frame's pose relative to the previous frame
    // (prev_cam_from_cam) from one solve that held both, the two tied by the
    // preintegrated IMU. The chain then follows it, not the tracks' fit.
    bool has_increment = false;
    uint64_t increment_from = 0;
    Rigid3d increment;
  };
  struct Output {
    Rigid3d pose;         // world_from_cam
    bool fitted = false;  // by the tracks; else predicted (start, a gap, too few tracks, a bad fit)
    bool followed = false;  // along the IMU-tied increment
    std::string note;     // why not fitted (logged at -v 1)
  };

  ConsistentChain(const ChainOptions& options, double fx, const Rigid3d& cam_from_body);

  Output Add(const Input& in);
  void Reset();
  int fitted() const { return fitted_; }
  int predicted() const { return predicted_; }
  int followed() const { return followed_; }  // frames that followed the IMU-tied increment

 private:
  struct Frame {
    uint64_t index;
    double t;
    Rigid3d pose, stamp;
    std::unordered_map<uint64_t, Eigen::Vector3d> rays;  // track id -> world ray direction (unit)
  };

  ChainOptions o_;
  double fx_;
  Rigid3d cam_from_body_;
  std::deque<Frame> frames_;
  int fitted_ = 0, predicted_ = 0, followed_ = 0;
};

}  // namespace touchdown::stamping
