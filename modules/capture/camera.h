#pragma once
// Live cameras (DESIGN §1, §2; issue 8): GigE Vision / USB3 Vision through
// Aravis and FireWire (IIDC) through libdc1394, behind one small interface
// with no SDK type in it. A camera is opened once at start-up, where a frame
// size other than the configured intrinsics' is refused; after that Grab()
// never fails for a camera that goes away: it reports "no frame" while the
// camera is reconnected in the background of the calls (every
// `reconnect_interval_s`), and counts what it dropped.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "modules/common/image.h"
#include "modules/common/status.h"

namespace touchdown::capture {

struct CameraOptions {
  std::string backend = "aravis";  // aravis | dc1394
  // aravis: the device id ("Aravis-Fake-GV01", "Basler-21234567") or its IP
  // address; dc1394: the GUID in hex. Empty: the first camera found.
  std::string device;
  std::string pixel_format = "Mono8";  // Mono8 | Mono16
  int width = 0, height = 0;           // the intrinsics' image size; a camera delivering another size is refused
  double exposure_us = 0;              // 0: leave the camera's setting
  double frame_rate_hz = 0;            // 0: leave the camera's setting
  int packet_size = 0;                 // GigE Vision stream packet size in bytes; 0: negotiated with the camera
  int buffers = 8;                     // driver buffers in flight
  double grab_timeout_s = 0.5;         // Grab() waits at most this long for a frame
  double reconnect_after_s = 2.0;      // no complete frame for this long (or control lost): close and re-open
  double reconnect_interval_s = 0.5;   // between attempts to re-open a camera that went away
  Status Validate() const;             // errors name the key, prefixed "camera."
};

struct CameraCounters {
  uint64_t frames = 0;         // complete frames returned
  uint64_t incomplete = 0;     // frames the driver delivered damaged (lost packets, corrupt): dropped
  uint64_t wrong_size = 0;     // frames of another size than configured (the camera was reconfigured): dropped
  uint64_t timeouts = 0;       // Grab() calls that returned no frame
  uint64_t disconnects = 0;    // times the camera was lost
  uint64_t reconnects = 0;     // times it was opened again afterwards
};

class Camera {
 public:
  virtual ~Camera() = default;
  // The next complete frame, or nullopt after grab_timeout_s without one (or
  // while the camera is away). `sequence` counts returned frames from 0;
  // `timestamp` is the host's CLOCK_REALTIME when the frame arrived (the
  // daemon maps it to GPS time).
  virtual std::optional<Frame> Grab() = 0;
  virtual CameraCounters counters() const = 0;
  virtual bool connected() const = 0;
  // "aravis Aravis-Fake-GV01 (127.0.0.1) 512x512 Mono8" and the like.
  virtual std::string description() const = 0;
};

// Validates the options, opens the camera, applies the settings, checks the
// frame size and starts acquisition; every failure names the camera and the
// setting. A backend this build was made without is an error saying so.
StatusOr<std::unique_ptr<Camera>> OpenCamera(const CameraOptions& options);

// Whether this build has the backend ("aravis", "dc1394").
bool CameraBackendBuilt(const std::string& backend);

// Parses touchdownd's --camera forms "aravis:ID" and "dc1394:GUID" (ID may be
// empty) into backend and device; other forms are an error.
Status ParseCameraSpec(const std::string& spec, CameraOptions* options);

}  // namespace touchdown::capture
