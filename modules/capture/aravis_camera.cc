// The Aravis backend (GigE Vision and USB3 Vision). All Aravis/GLib types
// stay in this file.
#include <atomic>
#include <cstring>
#include <mutex>
#include <thread>

#include "modules/capture/camera_backends.h"

#ifdef TOUCHDOWN_HAVE_ARAVIS
#include <arv.h>
#endif

namespace touchdown::capture {

#ifndef TOUCHDOWN_HAVE_ARAVIS

StatusOr<std::unique_ptr<Camera>> OpenAravisCamera(const CameraOptions&) {
  return Status::Error("camera backend aravis: this build has no Aravis (install libaravis-dev libusb-1.0-0-dev and rebuild)");
}

#else

namespace {

std::string TakeError(GError** e, const std::string& what) {
  std::string m = what;
  if (*e) {
    m += ": " + std::string((*e)->message);
    g_clear_error(e);
  }
  return m;
}

class AravisCamera final : public ReconnectingCamera {
 public:
  using ReconnectingCamera::ReconnectingCamera;
  ~AravisCamera() override { Close(); }

 private:
  Status Connect() override {
    GError* e = nullptr;
    const char* id = o_.device.empty() ? nullptr : o_.device.c_str();
    camera_ = arv_camera_new(id, &e);
    if (!camera_) {
      return Status::Error(TakeError(&e, "camera aravis:" + o_.device + ": not found" +
                                             std::string(o_.device.empty() ? " (no camera on any interface)" : "")));
    }
    const std::string name = Name();
    auto fail = [&](const std::string& what) {
      const Status s = Status::Error(TakeError(&e, name + ": " + what));
      Close();
      return s;
    };
    arv_camera_set_pixel_format_from_string(camera_, o_.pixel_format.c_str(), &e);
    if (e) return fail("cannot set pixel_format " + o_.pixel_format);
    if (o_.frame_rate_hz > 0) {
      arv_camera_set_frame_rate(camera_, o_.frame_rate_hz, &e);
      if (e) return fail("cannot set frame_rate_hz " + std::to_string(o_.frame_rate_hz));
    }
    if (o_.exposure_us > 0) {
      arv_camera_set_exposure_time(camera_, o_.exposure_us, &e);
      if (e) return fail("cannot set exposure_us " + std::to_string(o_.exposure_us));
    }
    if (arv_camera_is_gv_device(camera_)) {
      if (o_.packet_size > 0) {
        arv_camera_gv_set_packet_size(camera_, o_.packet_size, &e);
        if (e) return fail("cannot set packet_size " + std::to_string(o_.packet_size));
      } else {
        arv_camera_gv_auto_packet_size(camera_, &e);
        if (e) g_clear_error(&e);  // the camera's default packet size then
      }
    }
    gint x = 0, y = 0, w = 0, h = 0;
    arv_camera_get_region(camera_, &x, &y, &w, &h, &e);
    if (e) return fail("cannot read the image region");
    if (w != o_.width || h != o_.height) {
      return fail("delivers " + std::to_string(w) + "x" + std::to_string(h) + " frames but the intrinsics are " +
                  std::to_string(o_.width) + "x" + std::to_string(o_.height) +
                  " (calibrate this camera, or set its region to the calibrated size)");
    }
    const char* pf = arv_camera_get_pixel_format_as_string(camera_, &e);
    if (e || !pf) return fail("cannot read the pixel format");
    if (o_.pixel_format != pf) return fail("reports pixel format " + std::string(pf) + " after setting " + o_.pixel_format);
    arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
    if (e) return fail("cannot set continuous acquisition");
    const guint payload = arv_camera_get_payload(camera_, &e);
    if (e || payload == 0) return fail("cannot read the payload size");
    stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &e);
    if (!stream_) return fail("cannot create the stream");
    for (int i = 0; i < o_.buffers; ++i) arv_stream_push_buffer(stream_, arv_buffer_new(payload, nullptr));
    lost_.store(false);
    lost_handler_ = g_signal_connect(arv_camera_get_device(camera_), "control-lost", G_CALLBACK(&AravisCamera::OnControlLost), this);
    arv_camera_start_acquisition(camera_, &e);
    if (e) return fail("cannot start acquisition");
    last_buffer_ = MonotonicSeconds();
    description_ = name + " " + std::to_string(w) + "x" + std::to_string(h) + " " + o_.pixel_format;
    return Status::Ok();
  }

  bool is_open() const override { return camera_ != nullptr; }

  std::optional<Frame> GrabFrame(double deadline, bool* gone) override {
    while (true) {
      const double left = deadline - MonotonicSeconds();
      ArvBuffer* b = left > 0 ? arv_stream_timeout_pop_buffer(stream_, static_cast<guint64>(left * 1e6)) : nullptr;
      if (!b) break;
      last_buffer_ = MonotonicSeconds();
      std::optional<Frame> f = Take(b);
      arv_stream_push_buffer(stream_, b);
      if (f) return f;
    }
    *gone = lost_.load();
    return std::nullopt;
  }

  static void OnControlLost(ArvGvDevice*, gpointer self) { static_cast<AravisCamera*>(self)->lost_.store(true); }

  std::string Name() {
    const char* id = arv_camera_get_device_id(camera_, nullptr);
    return "camera aravis:" + std::string(id ? id : "?") + (o_.device.empty() || (id && o_.device == id) ? "" : " (" + o_.device + ")");
  }

  std::optional<Frame> Take(ArvBuffer* b) {
    if (arv_buffer_get_status(b) != ARV_BUFFER_STATUS_SUCCESS) {
      ++counters_.incomplete;
      return std::nullopt;
    }
    const int w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
    const ArvPixelFormat pf = arv_buffer_get_image_pixel_format(b);
    const int type = pf == ARV_PIXEL_FORMAT_MONO_8 ? CV_8UC1 : pf == ARV_PIXEL_FORMAT_MONO_16 ? CV_16UC1 : -1;
    size_t size = 0;
    const void* data = arv_buffer_get_data(b, &size);
    if (w != o_.width || h != o_.height || type < 0 || !data ||
        size < static_cast<size_t>(w) * h * (type == CV_8UC1 ? 1 : 2)) {
      ++counters_.wrong_size;
      return std::nullopt;
    }
    const guint64 sys = arv_buffer_get_system_timestamp(b);  // ns, host real time at arrival
    return NewFrame(static_cast<double>(sys) * 1e-9, cv::Mat(h, w, type, const_cast<void*>(data)).clone());
  }

  void Close() override {
    if (camera_) {
      if (lost_handler_) g_signal_handler_disconnect(arv_camera_get_device(camera_), lost_handler_);
      lost_handler_ = 0;
      // Stopping a camera that is gone costs the GVCP retries (~5 s); the
      // stream's and device's own farewells below cost another ~7 s then,
      // and end early when the camera answers again.
      if (stream_ && !lost_.load() && MonotonicSeconds() - last_buffer_ < o_.reconnect_after_s) {
        GError* e = nullptr;
        arv_camera_stop_acquisition(camera_, &e);
        g_clear_error(&e);
      }
    }
    if (stream_) g_object_unref(stream_);
    if (camera_) g_object_unref(camera_);
    stream_ = nullptr;
    camera_ = nullptr;
  }

  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  gulong lost_handler_ = 0;
  std::atomic<bool> lost_{false};
  double last_buffer_ = 0;  // any buffer, complete or not
};

}  // namespace

StatusOr<std::unique_ptr<Camera>> OpenAravisCamera(const CameraOptions& o) {
  auto c = std::make_unique<AravisCamera>(o);
  TD_RETURN_IF_ERROR(c->Start());
  return std::unique_ptr<Camera>(std::move(c));
}

#endif  // TOUCHDOWN_HAVE_ARAVIS

}  // namespace touchdown::capture
