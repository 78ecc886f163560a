#include "modules/stamping/stamper.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "modules/stamping/gpsins_history.h"

namespace touchdown::stamping {

const std::vector<std::string>& StampingMethods() {
  static const std::vector<std::string> m = {"gpsins", "iekf", "analytic", "window", "offline"};
  return m;
}

Status StamperOptions::Validate() const {
  if (std::find(StampingMethods().begin(), StampingMethods().end(), method) == StampingMethods().end()) {
    return Status::Error("stamping method must be gpsins|iekf|analytic|window|offline, got '" + method + "'");
  }
  TD_RETURN_IF_ERROR(iekf.Validate());
  TD_RETURN_IF_ERROR(analytic.Validate());
  return window.Validate();
}

namespace {

// Raw GPS/INS through cam_from_body, interpolated to the frame time: the
// baseline every other method must beat.
class GpsInsStamper final : public Stamper {
 public:
  GpsInsStamper(const Rigid3d& cam_from_body, const LocalFrame& frame)
      : body_from_cam_(cam_from_body.Inverse()), history_(frame) {}
  Status AddGpsIns(const GpsInsSample& s) override { return history_.Add(s); }
  double lookahead_s(double) const override { return 0; }
  bool needs_sample_after() const override { return true; }
  bool uses_tracks() const override { return false; }
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f) override {
    const double t = f.timestamp.seconds();
    history_.DropBefore(t - kGpsHistoryHorizonS);
    StampResult r;
    r.frame_index = f.frame_index;
    r.t_s = t;
    if (const auto world_from_body = history_.WorldFromBodyAt(t)) {
      r.ok = true;
      r.world_from_cam = *world_from_body * body_from_cam_;
      r.status = "ok";
      return {r};
    }
    const auto& e = history_.entries();
    char why[160];
    if (e.empty()) {
      std::snprintf(why, sizeof why, "no GPS/INS around it (frame t = %.3f s; GPS/INS covers nothing)", t);
    } else {
      std::snprintf(why, sizeof why, "no GPS/INS around it (frame t = %.3f s; GPS/INS covers %.3f .. %.3f s)", t,
                    e.front().t, e.back().t);
    }
    r.status = why;
    r.outside_gps = e.empty() || t < e.front().t || t > e.back().t;  // else a gap in it: a failure
    return {r};
  }

 private:
  Rigid3d body_from_cam_;
  GpsInsHistory history_;
};

class IekfMethod final : public Stamper {
 public:
  IekfMethod(const IekfOptions& o, const PinholeCamera& camera, const Rigid3d& cam_from_body, const LocalFrame& frame)
      : filter_(o, camera, cam_from_body, frame) {}
  Status AddGpsIns(const GpsInsSample& s) override { return filter_.AddGpsIns(s); }
  double lookahead_s(double) const override { return 0; }  // a filter: nothing from after the frame
  tracking::FeatureTracker::Predictor Predict(double t) override {
    (void)filter_.EvolveTo(t);  // feature evolution: predicted positions for the tracker
    return [this](uint64_t id, const Eigen::Vector2d&) { return filter_.PredictPixel(id); };
  }
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f) override { return {filter_.AddFrame(f)}; }
  int resets() const override { return static_cast<int>(filter_.counters().reinitialised); }

 private:
  IekfStamper filter_;
};

class AnalyticMethod final : public Stamper {
 public:
  AnalyticMethod(const AnalyticOptions& o, const PinholeCamera& camera, const Rigid3d& cam_from_body,
                 const LocalFrame& frame)
      : future_frames_(o.future_frames), fit_(o, camera, cam_from_body, frame) {}
  Status AddGpsIns(const GpsInsSample& s) override { return fit_.AddGpsIns(s); }
  // The polynomial fit waits M_f frames past the frame (seed ch. 5.2.1).
  double lookahead_s(double frame_dt_s) const override { return future_frames_ * frame_dt_s + 1e-6; }
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f) override { return {fit_.AddFrame(f)}; }

 private:
  int future_frames_;
  AnalyticStamper fit_;
};

class WindowMethod final : public Stamper {
 public:
  WindowMethod(const WindowOptions& o, const PinholeCamera& camera, const Rigid3d& cam_from_body, const LocalFrame& frame)
      : gps_window_s_(o.gps_window_s), window_(o, camera, cam_from_body, frame) {}
  Status AddGpsIns(const GpsInsSample& s) override { return window_.AddGpsIns(s); }
  Status AddImu(const ImuSample& s) override { return window_.AddImu(s); }
  std::optional<WindowStamper::ImuCounters> imu_counters() const override { return window_.imu_counters(); }
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> imu_bias() const override { return window_.imu_bias(); }
  std::optional<Eigen::Vector3d> gps_attitude_bias() const override { return window_.gps_attitude_bias(); }
  // The frame's GPS/INS prior takes samples within gps_window_s of it.
  double lookahead_s(double) const override { return gps_window_s_; }
  tracking::FeatureTracker::Predictor Predict(double t) override {
    const std::optional<Rigid3d> world_from_cam = window_.PredictPose(t);
    if (!world_from_cam) return {};
    return [this, world_from_cam](uint64_t id, const Eigen::Vector2d&) { return window_.PredictPixel(id, *world_from_cam); };
  }
  std::vector<StampResult> AddFrame(const tracking::TrackedFrame& f) override { return window_.AddFrame(f); }
  std::vector<StampResult> Flush() override { return window_.Flush(); }
  int resets() const override { return window_.resets(); }
  int chain_fitted() const override { return window_.chain_fitted(); }
  int chain_predicted() const override { return window_.chain_predicted(); }
  int chain_followed() const override { return window_.chain_followed(); }
  std::optional<TimeOffsetEstimate> time_offset() const override { return window_.time_offset(); }

 private:
  double gps_window_s_;
  WindowStamper window_;
};

}  // namespace

StatusOr<std::unique_ptr<Stamper>> MakeStamper(const StamperOptions& o, const PinholeCamera& camera,
                                               const Rigid3d& cam_from_body, const LocalFrame& frame) {
  TD_RETURN_IF_ERROR(o.Validate());
  if (o.method == "gpsins") return std::unique_ptr<Stamper>(std::make_unique<GpsInsStamper>(cam_from_body, frame));
  if (o.method == "iekf") return std::unique_ptr<Stamper>(std::make_unique<IekfMethod>(o.iekf, camera, cam_from_body, frame));
  if (o.method == "analytic") {
    return std::unique_ptr<Stamper>(std::make_unique<AnalyticMethod>(o.analytic, camera, cam_from_body, frame));
  }
  WindowOptions w = o.window;
  w.batch = o.method == "offline";
  return std::unique_ptr<Stamper>(std::make_unique<WindowMethod>(w, camera, cam_from_body, frame));
}

StampingDriver::StampingDriver(Stamper& stamper, double frame_interval_s) : stamper_(stamper) {
  if (frame_interval_s > 0) {
    frame_dt_ = frame_interval_s;
    fixed_dt_ = true;
  }
}

void StampingDriver::AddGpsIns(const GpsInsSample& s) {
  pending_.push_back(s);
  latest_ = std::max(latest_, s.timestamp.seconds());
}

void StampingDriver::AddImu(const ImuSample& s) { imu_pending_.push_back(s); }

bool StampingDriver::Ready(double t) const {
  return latest_ >= t + stamper_.lookahead_s(frame_dt_);
}

void StampingDriver::FeedUntil(double until) {
  const bool through_next = stamper_.needs_sample_after();
  while (next_ < pending_.size()) {
    const GpsInsSample& s = pending_[next_];
    // Up to `until`; an interpolating method also takes the first sample at or after it.
    if (!(s.timestamp.seconds() <= until || (through_next && fed_last_ < until))) break;
    (void)stamper_.AddGpsIns(s);  // the stamper validates and counts bad samples
    fed_last_ = s.timestamp.seconds();
    ++next_;
  }
  if (next_ > 1024 && 2 * next_ > pending_.size()) {
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(next_));
    next_ = 0;
  }
  // The IMU up to the same time (the stamper validates and counts bad samples).
  while (imu_next_ < imu_pending_.size() && !(imu_pending_[imu_next_].timestamp.seconds() > until)) {
    (void)stamper_.AddImu(imu_pending_[imu_next_++]);
  }
  if (imu_next_ > 4096 && 2 * imu_next_ > imu_pending_.size()) {
    imu_pending_.erase(imu_pending_.begin(), imu_pending_.begin() + static_cast<std::ptrdiff_t>(imu_next_));
    imu_next_ = 0;
  }
}

tracking::FeatureTracker::Predictor StampingDriver::BeginFrame(double t) {
  if (!fixed_dt_ && std::isfinite(last_frame_t_) && t > last_frame_t_) frame_dt_ = 0.9 * frame_dt_ + 0.1 * (t - last_frame_t_);
  last_frame_t_ = t;
  FeedUntil(t + stamper_.lookahead_s(frame_dt_));
  return stamper_.Predict(t);
}

std::vector<StampResult> StampingDriver::AddFrame(const tracking::TrackedFrame& f) { return stamper_.AddFrame(f); }

std::vector<StampResult> StampingDriver::Flush() { return stamper_.Flush(); }

}  // namespace touchdown::stamping
