// The libdc1394 backend (IIDC cameras on FireWire). All dc1394 types stay in
// this file.
#include <poll.h>

#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <thread>

#include "modules/capture/camera_backends.h"

#ifdef TOUCHDOWN_HAVE_DC1394
#include <dc1394/dc1394.h>
#endif

namespace touchdown::capture {

#ifndef TOUCHDOWN_HAVE_DC1394

StatusOr<std::unique_ptr<Camera>> OpenDc1394Camera(const CameraOptions&) {
  return Status::Error("camera backend dc1394: this build has no libdc1394 (install libdc1394-dev and rebuild)");
}

#else

namespace {

std::string Hex(uint64_t guid) {
  char b[32];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(guid));
  return b;
}

class Dc1394Camera final : public ReconnectingCamera {
 public:
  using ReconnectingCamera::ReconnectingCamera;
  ~Dc1394Camera() override {
    Close();
    if (bus_) dc1394_free(bus_);
  }

 private:
  Status Connect() override {
    if (!bus_) bus_ = dc1394_new();
    if (!bus_) return Status::Error("camera dc1394: cannot initialise libdc1394 (no FireWire controller or no access to /dev/fw*)");
    uint64_t guid = 0;
    if (!o_.device.empty()) {
      char* end = nullptr;
      guid = std::strtoull(o_.device.c_str(), &end, 16);
      if (!end || *end || guid == 0) return Status::Error("camera dc1394:" + o_.device + ": the GUID must be a non-zero hex number");
    } else {
      dc1394camera_list_t* list = nullptr;
      if (dc1394_camera_enumerate(bus_, &list) != DC1394_SUCCESS || !list)
        return Status::Error("camera dc1394: cannot enumerate the FireWire bus");
      if (list->num > 0) guid = list->ids[0].guid;
      dc1394_camera_free_list(list);
      if (guid == 0) return Status::Error("camera dc1394: no camera on the bus");
    }
    const std::string name = "camera dc1394:" + Hex(guid);
    camera_ = dc1394_camera_new(bus_, guid);
    if (!camera_) return Status::Error(name + ": not found");
    auto fail = [&](const std::string& what) {
      Close();
      return Status::Error(name + ": " + what);
    };
    // The video mode: the camera's mode of the calibrated size and pixel format.
    dc1394video_modes_t modes;
    if (dc1394_video_get_supported_modes(camera_, &modes) != DC1394_SUCCESS) return fail("cannot list the video modes");
    const dc1394color_coding_t want = o_.pixel_format == "Mono8" ? DC1394_COLOR_CODING_MONO8 : DC1394_COLOR_CODING_MONO16;
    std::string sizes;
    bool found = false;
    dc1394video_mode_t mode{};
    for (uint32_t i = 0; i < modes.num && !found; ++i) {
      uint32_t w = 0, h = 0;
      dc1394color_coding_t cc{};
      if (dc1394_get_image_size_from_video_mode(camera_, modes.modes[i], &w, &h) != DC1394_SUCCESS) continue;
      if (dc1394_get_color_coding_from_video_mode(camera_, modes.modes[i], &cc) != DC1394_SUCCESS) continue;
      if (cc == want && static_cast<int>(w) == o_.width && static_cast<int>(h) == o_.height) {
        mode = modes.modes[i];
        found = true;
      } else if (cc == want) {
        sizes += (sizes.empty() ? "" : ", ") + std::to_string(w) + "x" + std::to_string(h);
      }
    }
    if (!found) {
      return fail("has no " + o_.pixel_format + " mode of the intrinsics' size " + std::to_string(o_.width) + "x" +
                  std::to_string(o_.height) + (sizes.empty() ? "" : " (its " + o_.pixel_format + " sizes: " + sizes + ")"));
    }
    if (dc1394_video_set_iso_speed(camera_, DC1394_ISO_SPEED_400) != DC1394_SUCCESS) return fail("cannot set ISO speed 400");
    if (dc1394_video_set_mode(camera_, mode) != DC1394_SUCCESS) return fail("cannot set the video mode");
    if (o_.frame_rate_hz > 0) {
      if (dc1394_is_video_mode_scalable(mode)) {
        if (dc1394_feature_set_absolute_control(camera_, DC1394_FEATURE_FRAME_RATE, DC1394_ON) != DC1394_SUCCESS ||
            dc1394_feature_set_absolute_value(camera_, DC1394_FEATURE_FRAME_RATE, static_cast<float>(o_.frame_rate_hz)) != DC1394_SUCCESS)
          return fail("cannot set frame_rate_hz");
      } else {
        dc1394framerates_t rates;
        if (dc1394_video_get_supported_framerates(camera_, mode, &rates) != DC1394_SUCCESS || rates.num == 0)
          return fail("cannot list the frame rates");
        dc1394framerate_t best = rates.framerates[0];
        float best_err = 1e9f;
        for (uint32_t i = 0; i < rates.num; ++i) {
          float r = 0;
          dc1394_framerate_as_float(rates.framerates[i], &r);
          const float err = std::abs(r - static_cast<float>(o_.frame_rate_hz));
          if (err < best_err) best_err = err, best = rates.framerates[i];
        }
        if (dc1394_video_set_framerate(camera_, best) != DC1394_SUCCESS) return fail("cannot set the frame rate");
      }
    }
    if (o_.exposure_us > 0) {
      if (dc1394_feature_set_mode(camera_, DC1394_FEATURE_SHUTTER, DC1394_FEATURE_MODE_MANUAL) != DC1394_SUCCESS ||
          dc1394_feature_set_absolute_control(camera_, DC1394_FEATURE_SHUTTER, DC1394_ON) != DC1394_SUCCESS ||
          dc1394_feature_set_absolute_value(camera_, DC1394_FEATURE_SHUTTER, static_cast<float>(o_.exposure_us * 1e-6)) != DC1394_SUCCESS)
        return fail("cannot set exposure_us");
    }
    if (dc1394_capture_setup(camera_, static_cast<uint32_t>(o_.buffers), DC1394_CAPTURE_FLAGS_DEFAULT) != DC1394_SUCCESS)
      return fail("cannot set up capture (DMA buffers)");
    capturing_ = true;
    if (dc1394_video_set_transmission(camera_, DC1394_ON) != DC1394_SUCCESS) return fail("cannot start transmission");
    description_ = name + " " + std::to_string(o_.width) + "x" + std::to_string(o_.height) + " " + o_.pixel_format;
    return Status::Ok();
  }

  bool is_open() const override { return camera_ != nullptr; }

  std::optional<Frame> GrabFrame(double deadline, bool* gone) override {
    while (!*gone) {
      const double left = deadline - MonotonicSeconds();
      if (left <= 0) break;
      pollfd p{dc1394_capture_get_fileno(camera_), POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left * 1000) + 1) <= 0) continue;
      dc1394video_frame_t* vf = nullptr;
      if (dc1394_capture_dequeue(camera_, DC1394_CAPTURE_POLICY_POLL, &vf) != DC1394_SUCCESS) {
        *gone = true;  // the camera went away
        break;
      }
      if (!vf) continue;
      std::optional<Frame> f;
      const int type = o_.pixel_format == "Mono8" ? CV_8UC1 : CV_16UC1;
      if (dc1394_capture_is_frame_corrupt(camera_, vf)) {
        ++counters_.incomplete;
      } else if (static_cast<int>(vf->size[0]) != o_.width || static_cast<int>(vf->size[1]) != o_.height) {
        ++counters_.wrong_size;
      } else {
        cv::Mat image;
        cv::Mat view(o_.height, o_.width, type, vf->image, vf->stride > 0 ? static_cast<size_t>(vf->stride) : static_cast<size_t>(cv::Mat::AUTO_STEP));
        if (type == CV_16UC1 && vf->little_endian == DC1394_FALSE) {
          image.create(o_.height, o_.width, CV_16UC1);
          for (int y = 0; y < o_.height; ++y)
            for (int x = 0; x < o_.width; ++x) {
              const uint16_t v = view.at<uint16_t>(y, x);
              image.at<uint16_t>(y, x) = static_cast<uint16_t>((v >> 8) | (v << 8));  // IIDC sends big-endian
            }
        } else {
          image = view.clone();
        }
        f = NewFrame(static_cast<double>(vf->timestamp) * 1e-6, std::move(image));  // µs, host real time
      }
      dc1394_capture_enqueue(camera_, vf);
      if (f) return f;
    }
    return std::nullopt;
  }

  void Close() override {
    if (camera_) {
      dc1394_video_set_transmission(camera_, DC1394_OFF);
      if (capturing_) dc1394_capture_stop(camera_);
      dc1394_camera_free(camera_);
    }
    camera_ = nullptr;
    capturing_ = false;
  }

  dc1394_t* bus_ = nullptr;
  dc1394camera_t* camera_ = nullptr;
  bool capturing_ = false;
};

}  // namespace

StatusOr<std::unique_ptr<Camera>> OpenDc1394Camera(const CameraOptions& o) {
  auto c = std::make_unique<Dc1394Camera>(o);
  TD_RETURN_IF_ERROR(c->Start());
  return std::unique_ptr<Camera>(std::move(c));
}

#endif  // TOUCHDOWN_HAVE_DC1394

}  // namespace touchdown::capture
