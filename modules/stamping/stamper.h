#pragma once
// One interface for every motion-stamping method (DESIGN §6) and the one
// driver that feeds it, used alike by the daemon's pipeline and by
// `touchdown eval motion`, so both give the same stamps on the same input:
//
//   GPS/INS ─▶ StampingDriver ─(up to t + lookahead)─▶ Stamper
//   frame t ─▶ BeginFrame(t) ─predicted pixels─▶ tracker ─tracks─▶ AddFrame ─▶ stamps
//
// A method may hold frames back (the window keeps them until they leave it),
// so AddFrame returns the stamps that became final, in any order, and Flush
// the rest at the end of the stream.

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "modules/stamping/analytic.h"
#include "modules/stamping/iekf.h"
#include "modules/stamping/window_ba.h"
#include "modules/tracking/feature_tracker.h"

namespace touchdown::stamping {

// The online methods and the offline one; "truth" is the simulator's and not a stamper.
const std::vector<std::string>& StampingMethods();  // gpsins, iekf, analytic, window, offline

struct StamperOptions {
  std::string method = "window";  // one of StampingMethods()
  IekfOptions iekf;
  AnalyticOptions analytic;
  WindowOptions window;  // window and offline (offline: one full bundle adjustment at Flush)
  Status Validate() const;
};

class Stamper {
 public:
  virtual ~Stamper() = default;
  virtual Status AddGpsIns(const GpsInsSample& s) = 0;
  // IMU samples (the GPS/INS clock); methods that do not fuse an IMU ignore them.
  virtual Status AddImu(const ImuSample& /*s*/) { return Status::Ok(); }
  // Window with an IMU: its counters (nullopt when the method takes no IMU).
  virtual std::optional<WindowStamper::ImuCounters> imu_counters() const { return std::nullopt; }
  // Window with an IMU: the newest gyro and accelerometer bias estimates.
  virtual std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> imu_bias() const { return std::nullopt; }
  // Window with the INS attitude bias a state: its newest estimate (body axes, rad).
  virtual std::optional<Eigen::Vector3d> gps_attitude_bias() const { return std::nullopt; }
  // How far past a frame's time the GPS/INS must reach before the frame is
  // stamped (the method's fixed delay), given the running frame interval.
  virtual double lookahead_s(double frame_dt_s) const = 0;
  // Interpolating methods need the first sample after the frame as well.
  virtual bool needs_sample_after() const { return false; }
  // Whether AddFrame reads the tracks (raw GPS/INS needs only the frame's time and index).
  virtual bool uses_tracks() const { return true; }
  // Called before the frame at t is tracked: the stamp's prediction of where
  // a track's landmark appears in it (the KLT search starts there). Empty
  // when the method predicts nothing.
  virtual tracking::FeatureTracker::Predictor Predict(double /*t*/) { return {}; }
  virtual std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f) = 0;
  virtual std::vector<StampResult> Flush() { return {}; }
  // Window: times it slid off the GPS/INS and was reset; iekf: re-initialisations after divergence.
  virtual int resets() const { return 0; }
  // Window: final stamps the consistent chain fitted to the tracks, and those it predicted.
  virtual int chain_fitted() const { return 0; }
  virtual int chain_predicted() const { return 0; }
  virtual int chain_followed() const { return 0; }  // along the IMU-tied increments
  // Window with estimate_time_offset: the camera-to-GPS/INS time offset's estimate.
  virtual std::optional<TimeOffsetEstimate> time_offset() const { return std::nullopt; }
};

StatusOr<std::unique_ptr<Stamper>> MakeStamper(const StamperOptions& options, const PinholeCamera& camera,
                                               const Rigid3d& cam_from_body, const LocalFrame& frame);

// Feeds a Stamper its GPS/INS in time order up to each frame's lookahead,
// keeps the running frame interval, and stamps frames one at a time.
class StampingDriver {
 public:
  // `frame_interval_s`: the expected frame interval (0: 0.4 s until frames tell).
  explicit StampingDriver(Stamper& stamper, double frame_interval_s = 0);
  // Buffers a sample (samples in time order; the stamper rejects and counts the rest).
  void AddGpsIns(const GpsInsSample& s);
  // Buffers an IMU sample, fed with the GPS/INS up to each frame's lookahead.
  void AddImu(const ImuSample& s);
  // Whether the buffered GPS/INS reaches far enough past t to stamp the frame at t.
  bool Ready(double t) const;
  // Starts the frame at t: feeds the GPS/INS its stamp may use and returns the
  // tracker's predictor (may be empty). Frames must begin in time order.
  tracking::FeatureTracker::Predictor BeginFrame(double t);
  // The frame begun last, tracked: the stamps that became final.
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f);
  // End of stream: the stamps still held.
  std::vector<StampResult> Flush();
  double frame_interval_s() const { return frame_dt_; }
  Stamper& stamper() { return stamper_; }

 private:
  void FeedUntil(double t);
  Stamper& stamper_;
  std::vector<GpsInsSample> pending_;  // buffered, not yet fed
  size_t next_ = 0;                    // first pending sample not fed
  std::vector<ImuSample> imu_pending_;
  size_t imu_next_ = 0;
  double fed_last_ = -INFINITY;        // time of the last sample fed
  double latest_ = -INFINITY;
  double frame_dt_ = 0.4, last_frame_t_ = NAN;
  bool fixed_dt_ = false;
};

}  // namespace touchdown::stamping
