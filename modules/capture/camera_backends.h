#pragma once
// Internal to modules/capture: the backends behind OpenCamera() and the
// reconnect/counting logic they share.

#include <memory>
#include <mutex>

#include "modules/capture/camera.h"

namespace touchdown::capture {

StatusOr<std::unique_ptr<Camera>> OpenAravisCamera(const CameraOptions& options);
StatusOr<std::unique_ptr<Camera>> OpenDc1394Camera(const CameraOptions& options);

// Monotonic seconds (reconnect timing) and CLOCK_REALTIME seconds (frame stamps).
double MonotonicSeconds();
double RealtimeSeconds();

// A camera that re-opens itself: Grab() waits for a frame from the open
// device; after `reconnect_after_s` without one, or when the backend says
// the device is gone, it closes it and retries Connect() every
// `reconnect_interval_s` from inside later Grab() calls. Counters and the
// description are published for other threads after every call.
class ReconnectingCamera : public Camera {
 public:
  explicit ReconnectingCamera(const CameraOptions& options) : o_(options) {}
  // The first Connect(): its error is the start-up error.
  Status Start();

  std::optional<Frame> Grab() final;
  CameraCounters counters() const final;
  bool connected() const final;
  std::string description() const final;

 protected:
  // Opens, configures and starts the device; sets description_. On failure
  // it leaves the device closed.
  virtual Status Connect() = 0;
  virtual void Close() = 0;
  virtual bool is_open() const = 0;
  // A complete frame before `deadline` (monotonic seconds), or nullopt;
  // counts damaged and wrong-size frames; sets *gone when the device is lost.
  virtual std::optional<Frame> GrabFrame(double deadline, bool* gone) = 0;
  // A returned frame: numbered, stamped (host real time; 0 = now).
  Frame NewFrame(double realtime_s, cv::Mat image);

  const CameraOptions o_;
  CameraCounters counters_;  // the grabbing thread's
  std::string description_;

 private:
  std::optional<Frame> GrabOnce();
  void Publish();

  double last_alive_ = 0, next_attempt_ = 0;
  mutable std::mutex mutex_;
  CameraCounters published_;
  bool connected_ = false;
  std::string published_description_;
};

}  // namespace touchdown::capture
