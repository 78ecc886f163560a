#include "modules/capture/camera.h"

#include <chrono>
#include <cmath>
#include <thread>

#include "modules/capture/camera_backends.h"

namespace touchdown::capture {

Status CameraOptions::Validate() const {
  if (backend != "aravis" && backend != "dc1394") return Status::Error("camera.backend must be aravis or dc1394, not '" + backend + "'");
  if (pixel_format != "Mono8" && pixel_format != "Mono16")
    return Status::Error("camera.pixel_format must be Mono8 or Mono16, not '" + pixel_format + "'");
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384)
    return Status::Error("camera: the image size (from the intrinsics) must be in [1, 16384], got " + std::to_string(width) + "x" +
                         std::to_string(height));
  if (!(exposure_us >= 0 && exposure_us <= 1e7)) return Status::Error("camera.exposure_us must be in [0, 1e7] (0: the camera's)" + Got(exposure_us));
  if (!(frame_rate_hz >= 0 && frame_rate_hz <= 1000)) return Status::Error("camera.frame_rate_hz must be in [0, 1000] (0: the camera's)" + Got(frame_rate_hz));
  if (packet_size != 0 && (packet_size < 576 || packet_size > 16384))
    return Status::Error("camera.packet_size must be 0 (negotiate) or in [576, 16384] bytes" + Got(packet_size));
  if (buffers < 2 || buffers > 256) return Status::Error("camera.buffers must be in [2, 256]" + Got(buffers));
  if (!(grab_timeout_s > 0 && grab_timeout_s <= 10)) return Status::Error("camera.grab_timeout_s must be in (0, 10]" + Got(grab_timeout_s));
  if (!(reconnect_after_s >= grab_timeout_s && reconnect_after_s <= 60))
    return Status::Error("camera.reconnect_after_s must be in [grab_timeout_s, 60]" + Got(reconnect_after_s));
  if (!(reconnect_interval_s > 0 && reconnect_interval_s <= 60)) return Status::Error("camera.reconnect_interval_s must be in (0, 60]" + Got(reconnect_interval_s));
  return Status::Ok();
}

Status ParseCameraSpec(const std::string& spec, CameraOptions* o) {
  const size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  if (kind != "aravis" && kind != "dc1394")
    return Status::Error("camera '" + spec + "': a live camera is aravis:ID or dc1394:GUID");
  o->backend = kind;
  o->device = colon == std::string::npos ? "" : spec.substr(colon + 1);
  return Status::Ok();
}

bool CameraBackendBuilt(const std::string& backend) {
#ifdef TOUCHDOWN_HAVE_ARAVIS
  if (backend == "aravis") return true;
#endif
#ifdef TOUCHDOWN_HAVE_DC1394
  if (backend == "dc1394") return true;
#endif
  return false;
}

StatusOr<std::unique_ptr<Camera>> OpenCamera(const CameraOptions& o) {
  TD_RETURN_IF_ERROR(o.Validate());
  return o.backend == "aravis" ? OpenAravisCamera(o) : OpenDc1394Camera(o);
}

double MonotonicSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
double RealtimeSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace touchdown::capture

namespace touchdown::capture {

Status ReconnectingCamera::Start() {
  const Status s = Connect();
  last_alive_ = MonotonicSeconds();
  Publish();
  return s;
}

std::optional<Frame> ReconnectingCamera::Grab() {
  std::optional<Frame> f = GrabOnce();
  Publish();
  return f;
}

std::optional<Frame> ReconnectingCamera::GrabOnce() {
  const double now = MonotonicSeconds();
  if (!is_open()) {
    if (now >= next_attempt_) {
      next_attempt_ = now + o_.reconnect_interval_s;
      if (Connect().ok()) {
        ++counters_.reconnects;
        last_alive_ = MonotonicSeconds();
      }
    }
    if (!is_open()) {
      std::this_thread::sleep_for(std::chrono::duration<double>(std::min(o_.grab_timeout_s, o_.reconnect_interval_s)));
      ++counters_.timeouts;
      return std::nullopt;
    }
  }
  bool gone = false;
  const uint64_t damaged = counters_.incomplete + counters_.wrong_size;
  std::optional<Frame> f = GrabFrame(MonotonicSeconds() + o_.grab_timeout_s, &gone);
  // Damaged frames still show the camera is there (a lossy link is not a lost camera).
  if (f || counters_.incomplete + counters_.wrong_size != damaged) last_alive_ = MonotonicSeconds();
  if (f) return f;
  ++counters_.timeouts;
  if (gone || MonotonicSeconds() - last_alive_ > o_.reconnect_after_s) {
    ++counters_.disconnects;
    Close();
    next_attempt_ = MonotonicSeconds();
  }
  return std::nullopt;
}

Frame ReconnectingCamera::NewFrame(double realtime_s, cv::Mat image) {
  Frame f;
  f.sequence = counters_.frames++;
  f.timestamp = Timestamp::FromSeconds(realtime_s > 0 ? realtime_s : RealtimeSeconds());
  f.image = std::move(image);
  return f;
}

void ReconnectingCamera::Publish() {
  std::lock_guard lock(mutex_);
  published_ = counters_;
  connected_ = is_open();
  published_description_ = description_;
}

CameraCounters ReconnectingCamera::counters() const {
  std::lock_guard lock(mutex_);
  return published_;
}
bool ReconnectingCamera::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}
std::string ReconnectingCamera::description() const {
  std::lock_guard lock(mutex_);
  return published_description_;
}

}  // namespace touchdown::capture
