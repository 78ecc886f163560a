#pragma once
// A live camera as the pipeline's frame source (touchdownd flight mode), and
// the vehicle link's STATE stream as its GPS/INS: frames stamped in GPS
// time through the host-to-GPS clock offset the STATE messages give,
// recorded as a sequence when asked.

#include <atomic>
#include <cmath>
#include <deque>
#include <mutex>
#include <optional>
#include <vector>

#include "daemon/pipeline/pipeline.h"
#include "modules/capture/camera.h"
#include "modules/capture/recorder.h"
#include "modules/common/geodesy.h"
#include "modules/common/vehicle_state.h"
#include "modules/link/protocol.h"

namespace touchdown {

// A STATE message as a GPS/INS sample.
GpsInsSample FromState(const link::StateMsg& s);
// Host real time [s since the epoch].
double RealtimeNowS();

// The vehicle link's side of the run, fed on the planner thread: GPS/INS
// samples for the pipeline, the host-to-GPS clock offset, the first fix
// (the world origin when nothing else gives one) and the track.
class StateFeed {
 public:
  void Observe(const link::StateMsg& s) {
    const double host = RealtimeNowS();
    const GpsInsSample g = FromState(s);
    std::lock_guard lock(mutex_);
    offsets_.push_back(host - s.gps_time);  // transport delay + clock offset; the smallest is the least delayed
    if (offsets_.size() > 64) offsets_.pop_front();
    samples_.push_back(g);
    if (!first_) first_ = g.position;
    if (track_.empty() || s.gps_time - last_track_t_ >= 1.0) {
      track_.push_back(g.position);
      last_track_t_ = s.gps_time;
    }
    last_ = g;
    if (recorder_) recorder_->AddGpsIns(g);
  }
  // An IMU sample from the link (same clock as the STATE's GPS time).
  void ObserveImu(const ImuSample& s) {
    std::lock_guard lock(mutex_);
    if (imu_.size() >= 8192) imu_.erase(imu_.begin(), imu_.begin() + 4096);  // nobody drains: keep the newest
    imu_.push_back(s);
    if (recorder_) recorder_->AddImu(s);
  }
  std::vector<ImuSample> DrainImu() {
    std::lock_guard lock(mutex_);
    std::vector<ImuSample> out;
    out.swap(imu_);
    return out;
  }
  std::vector<GpsInsSample> Drain() {
    std::lock_guard lock(mutex_);
    std::vector<GpsInsSample> out;
    out.swap(samples_);
    return out;
  }
  // Host real time minus GPS time (nullopt before the first STATE).
  std::optional<double> Offset() const {
    std::lock_guard lock(mutex_);
    if (offsets_.empty()) return std::nullopt;
    return *std::min_element(offsets_.begin(), offsets_.end());
  }
  std::optional<Geodetic> first() const {
    std::lock_guard lock(mutex_);
    return first_;
  }
  std::optional<GpsInsSample> last() const {
    std::lock_guard lock(mutex_);
    return last_;
  }
  std::vector<Geodetic> track() const {
    std::lock_guard lock(mutex_);
    return track_;
  }
  void SetRecorder(SequenceRecorder* r) {
    std::lock_guard lock(mutex_);
    recorder_ = r;
  }

 private:
  mutable std::mutex mutex_;
  std::deque<double> offsets_;
  std::vector<GpsInsSample> samples_;
  std::vector<ImuSample> imu_;
  std::optional<Geodetic> first_;
  std::optional<GpsInsSample> last_;
  std::vector<Geodetic> track_;
  double last_track_t_ = -1e300;
  SequenceRecorder* recorder_ = nullptr;
};

// The live camera as the pipeline's source: each complete frame stamped in
// GPS time, with the GPS/INS that arrived since the last one; recorded when
// asked. Frames before the first STATE (no clock offset yet) or before the
// first GPS/INS sample the pipeline has cannot be stamped: dropped, counted.
class FlightSource final : public FrameSource {
 public:
  FlightSource(capture::Camera& camera, StateFeed& feed, double latency_s, double frame_rate_hz, SequenceRecorder* recorder,
               const std::atomic<bool>& done)
      : camera_(camera), feed_(feed), latency_s_(latency_s), frame_rate_hz_(frame_rate_hz), recorder_(recorder), done_(done) {}
  // The configured rate (capture.frame_rate_hz); 0 leaves it to the stamping driver's estimate.
  double frame_interval_s() const override { return frame_rate_hz_ > 0 ? 1 / frame_rate_hz_ : 0; }

  StatusOr<std::optional<SourceItem>> Next() override {
    while (!done_.load()) {
      std::optional<Frame> f = camera_.Grab();
      if (!f) continue;
      const std::optional<double> offset = feed_.Offset();
      if (!offset) {
        unstamped_.fetch_add(1);
        continue;
      }
      double t = f->timestamp.seconds() - *offset - latency_s_;
      if (t <= last_t_) t = last_t_ + 1e-6;  // the offset estimate only ever improves: keep time increasing
      std::vector<GpsInsSample> gps = feed_.Drain();
      std::vector<ImuSample> imu = feed_.DrainImu();
      held_imu_.insert(held_imu_.end(), imu.begin(), imu.end());
      if (!gps.empty() && !std::isfinite(first_gps_t_)) first_gps_t_ = gps.front().timestamp.seconds();
      if (!(t >= first_gps_t_)) {
        held_gps_.insert(held_gps_.end(), gps.begin(), gps.end());
        unstamped_.fetch_add(1);
        continue;
      }
      last_t_ = t;
      SourceItem item;
      item.frame.sequence = next_++;
      item.frame.timestamp = Timestamp::FromSeconds(t);
      item.frame.image = std::move(f->image);
      item.gps = std::move(held_gps_);
      held_gps_.clear();
      item.gps.insert(item.gps.end(), gps.begin(), gps.end());
      item.imu = std::move(held_imu_);
      held_imu_.clear();
      if (recorder_) recorder_->AddFrame(item.frame);
      frames_.fetch_add(1);
      return std::optional<SourceItem>(std::move(item));
    }
    return std::optional<SourceItem>();
  }
  bool live() const override { return true; }
  int frames() const { return static_cast<int>(frames_.load()); }
  uint64_t unstamped() const { return unstamped_.load(); }

 private:
  capture::Camera& camera_;
  StateFeed& feed_;
  double latency_s_, frame_rate_hz_;
  SequenceRecorder* recorder_;
  const std::atomic<bool>& done_;
  uint64_t next_ = 0;
  double last_t_ = -1e300, first_gps_t_ = NAN;
  std::vector<GpsInsSample> held_gps_;  // drained with dropped frames, for the next item
  std::vector<ImuSample> held_imu_;     // likewise
  std::atomic<uint64_t> frames_{0}, unstamped_{0};
};

}  // namespace touchdown
