#pragma once
// The touchdownd vision pipeline (DESIGN §1, seed fig. 2.1): one thread per
// stage — capture, motion (feature tracking and stamping), mapping (RMFPP +
// map update), target detection — joined by bounded queues:
//
//   capture ─frames─▶ motion ─stamped─▶ mapping ◀─targets─ detection
//                      │  ▲    └───────stamped (latest)──────▶┘
//                      └──┘ the stamp's prediction starts the next frame's tracking
//
// Tracking and stamping share one thread because each frame's tracking
// starts from the stamp of the frames before it (modules/stamping/stamper.h:
// the same driver as `eval motion`, so both give the same stamps); they are
// timed as the separate stages "tracking" and "stamping". The camera-fed
// queue drops the oldest frame when full (latest wins) for a live camera and
// blocks for replay (deterministic, nothing lost); the map queue always
// blocks. A stage that throws or fails is reported, keeps draining its input
// so nothing upstream stalls, and the pipeline degrades instead of dying.
// Stop() ends the source; the stages drain and exit upstream first; Run()
// returns when the map holds everything.

#include <atomic>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "map/batch_alignment.h"
#include "map/elevation_map.h"
#include "map/landing.h"
#include "modules/capture/frame_gate.h"
#include "modules/common/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/image.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "modules/depth/depth_mapper.h"
#include "modules/detection/target_detector.h"
#include "modules/stamping/stamper.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown {

// One frame from a source with the GPS/INS (and IMU) samples that arrived
// since the previous one (in time order) and, from a simulator or a recorded
// sequence with truth, the true camera pose.
struct SourceItem {
  Frame frame;
  // Non-empty: the frame could not be read (a truncated or corrupt file, a
  // failed transfer); `frame` has its sequence number and time but no image.
  // The pipeline skips it, counts it, and still takes its GPS/INS.
  std::string unreadable;
  std::vector<GpsInsSample> gps;
  // IMU samples that arrived since the previous item (time order; empty without an IMU).
  std::vector<ImuSample> imu;
  std::optional<Rigid3d> truth_world_from_cam;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next item; nullopt at the end of the stream. An error ends the run.
  virtual StatusOr<std::optional<SourceItem>> Next() = 0;
  // Approximate number of frames (0 unknown), for progress.
  virtual size_t size_hint() const { return 0; }
  // The nominal frame interval, when the source knows it (0: unknown; the
  // stamping driver then estimates it from the frames).
  virtual double frame_interval_s() const { return 0; }
  // A live camera drops frames when the pipeline falls behind; a replay never does.
  virtual bool live() const { return false; }
};

struct PipelineOptions {
  PipelineOptions() { depth.filter.max_rel_sigma = 1e-3; }  // as eval landing: emit only points with sigma_z / z < 0.1 %
  std::string poses = "window";  // truth | gpsins | iekf | analytic | window
  capture::FrameGateOptions frame_gate;  // before tracking: black, blown-out, uniform frames are skipped
  tracking::TrackerOptions tracker;
  stamping::IekfOptions iekf;
  stamping::AnalyticOptions analytic;
  stamping::WindowOptions window;
  depth::DepthMapper::Options depth;
  map::MapOptions map;
  map::AlignmentOptions align;  // each reference's height correction against the map before it is fused
  map::LandingCriteria landing;
  detection::DetectorOptions detector;
  int detect_every = 5;      // frames between target-detector runs (0 = off)
  int frame_queue = 8;       // capacity of the camera-fed queue
  // Frames waiting for the GPS/INS to reach past them before they can be
  // tracked and stamped. When it stops (no STATE from the flight computer,
  // a GPS/INS outage) the oldest are dropped beyond this many, counted in
  // frames_skipped as "no GPS/INS": memory stays flat however long it lasts.
  int max_waiting_frames = 64;
  int stage_queue = 16;      // capacity of the others
  Status Validate() const;
  // The stamping method's options (for "truth", those of the default method: no stamper runs).
  stamping::StamperOptions Stamping() const;
};

struct StageStats {
  std::string name;
  uint64_t items = 0, drops = 0, errors = 0;
  double total_ms = 0, max_ms = 0;
  size_t max_queue = 0;  // deepest the stage's input queue got
  size_t queue = 0;      // its input queue when it took its last item
  std::string last_error;
  double mean_ms() const { return items ? total_ms / static_cast<double>(items) : 0; }
};

class Pipeline {
 public:
  Pipeline(const PipelineOptions& options, const PinholeCamera& camera, const Rigid3d& cam_from_body,
           const Geodetic& origin);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // Runs every stage on its own thread until the source ends (or Stop), then
  // drains and joins. `progress(done, total)` is called from the mapping
  // stage. The first stage failure that stopped the run is returned; stage
  // errors that only degraded it are in stats().
  Status Run(FrameSource& source, const std::function<void(int, int)>& progress = {});
  // Before Run: continue from a saved map (the origin must match); on error the map is untouched.
  Status LoadMap(const std::string& snapshot_path);
  // Any time: an atomic snapshot of the map as it is (briefly holds the map lock).
  Status SaveMap(const std::string& snapshot_path) const;
  // Called from the mapping thread with every batch the map took (before Run).
  void SetBatchObserver(std::function<void(const PointBatch&)> f) { batch_observer_ = std::move(f); }
  // Ends the source at the next frame (signal handlers, the monitor); thread-safe.
  void Stop() { stop_.store(true); }
  // Frames captured and not yet taken by the motion stage (0 outside Run);
  // thread-safe. A simulation paces its clock on it (sim pace_to_pipeline).
  size_t capture_backlog() const {
    const int64_t n = queued_frames_.load() - taken_frames_.load();
    return n > 0 ? static_cast<size_t>(n) : 0;
  }

  std::vector<StageStats> stats() const;
  // Batch-to-map alignment so far: aligned, too little overlap, refused.
  map::AlignmentCounters alignment() const;
  // Per frame sequence number, the motion stamp the map used.
  std::map<uint64_t, Rigid3d> poses() const;
  std::optional<Rigid3d> pose(uint64_t sequence) const;  // one of them, without copying the rest
  std::map<uint64_t, Rigid3d> truth_poses() const;
  std::map<uint64_t, Timestamp> frame_times() const;
  // The map and scorer; read them after Run (or under map_mutex()).
  const map::ElevationMap& elevation_map() const { return *map_; }
  const map::LandingScorer& scorer() const { return *scorer_; }
  std::mutex& map_mutex() const { return map_mutex_; }
  int target_detections() const { return targets_.load(); }
  // Frames the stamper stamped with a remark (no GPS/INS, GPS outlier, few features, reset...), by remark.
  std::map<std::string, int> stamp_flags() const;
  uint64_t points_inserted() const { return points_.load(); }
  // Frames skipped before tracking, by cause: "unreadable", "wrong size",
  // "wrong format", the frame gate's "dark", "saturated", "no contrast", and
  // "no GPS/INS" (PipelineOptions::max_waiting_frames).
  std::map<std::string, int> frames_skipped() const;
  // Frames an RMFPP reference refused (PlanarParallax::Options::max_gain_ratio, max_sigma_ratio).
  int depth_frames_refused() const { return depth_refused_.load(); }
  // References retired because they refused a frame another reference took
  // (depth::DepthMapper::FrameResult::retired_on_refusal).
  int depth_references_retired_on_refusal() const { return depth_retired_on_refusal_.load(); }
  // Streaks of frames every reference refused that retired them all
  // (depth::DepthMapper::Options::max_refused_streak).
  int depth_restarts_on_refusal() const { return depth_restarts_on_refusal_.load(); }
  // Photometric pose refinement (pipeline.depth.refine): frames a reference
  // tried to refine, those whose refined pose was used (the rest kept the
  // stamp), and the refinement's mean cost per tried frame.
  struct PoseRefinementStats {
    int tried = 0, refined = 0;
    double mean_ms = 0;
  };
  PoseRefinementStats pose_refinement() const;
  // The window's consistent chain (stamping::ConsistentChain): final stamps
  // fitted to the tracks, and those predicted (no velocities, too few
  // tracks, a fit too far from the stamps). Both 0 for other methods.
  struct ChainStats {
    int fitted = 0, predicted = 0;
    int followed = 0;  // along the IMU-tied increments
  };
  ChainStats chain() const { return {chain_fitted_.load(), chain_predicted_.load(), chain_followed_.load()}; }
  // The window's camera-to-GPS/INS time offset (pipeline.window.estimate_time_offset).
  struct TimeOffsetStats {
    bool estimated = false;  // false: not estimated (the other fields are unset)
    double offset_s = NAN, sigma_s = NAN;
    bool held_at_prior = false;
  };
  // The IMU (stamping::WindowStamper::ImuCounters), when the source gives one to the window.
  struct ImuStats {
    bool used = false;  // false: no IMU samples reached the window (the rest are 0)
    uint64_t accepted = 0, rejected = 0, linked = 0, gaps = 0, disagreed = 0, probation = 0;
  };
  ImuStats imu() const {
    std::lock_guard lock(stats_mutex_);
    return imu_stats_;
  }
  TimeOffsetStats time_offset() const {
    const int state = time_offset_state_.load();
    return {state > 0, time_offset_s_.load(), time_offset_sigma_s_.load(), state == 2};
  }
  // The last frame the tracker took and the pixels of its tracked features
  // (the monitor's camera view); nullopt before the first. The image shares
  // the frame's pixels (frames are never written after capture).
  struct CameraView {
    uint64_t sequence = 0;
    cv::Mat image;
    std::vector<Eigen::Vector2f> features;
  };
  std::optional<CameraView> camera_view() const;

 private:
  struct Impl;
  PipelineOptions o_;
  PinholeCamera camera_;
  Rigid3d cam_from_body_;
  Geodetic origin_;
  std::function<void(const PointBatch&)> batch_observer_;
  std::atomic<bool> stop_{false};
  map::AlignmentCounters alignment_;  // under results_mutex_
  std::atomic<int64_t> queued_frames_{0};  // pushed to the capture queue and not dropped from it
  std::atomic<int64_t> taken_frames_{0};   // popped from it by the motion stage
  std::atomic<int> targets_{0};
  std::atomic<int> depth_refused_{0};
  std::atomic<int> depth_retired_on_refusal_{0};
  std::atomic<int> depth_restarts_on_refusal_{0};
  std::atomic<int> refine_tried_{0}, refine_used_{0};
  std::atomic<int> chain_fitted_{0}, chain_predicted_{0}, chain_followed_{0};
  std::atomic<int> time_offset_state_{0};  // 0 not estimated, 1 estimated, 2 held at its prior
  ImuStats imu_stats_;                     // under stats_mutex_
  std::atomic<double> time_offset_s_{NAN}, time_offset_sigma_s_{NAN};
  std::atomic<int64_t> refine_us_{0};
  std::atomic<uint64_t> points_{0};
  mutable std::mutex map_mutex_;
  std::unique_ptr<map::ElevationMap> map_;
  std::unique_ptr<map::LandingScorer> scorer_;
  mutable std::mutex results_mutex_;
  std::map<uint64_t, Rigid3d> poses_, truth_;
  std::map<uint64_t, Timestamp> times_;
  std::map<std::string, int> flags_;
  std::map<std::string, int> skipped_;
  mutable std::mutex stats_mutex_;
  mutable std::mutex view_mutex_;
  std::optional<CameraView> view_;  // under view_mutex_
  std::vector<StageStats> stats_;
};

}  // namespace touchdown
