#pragma once
// touchdownd's flight mode (issue 8): a live camera (Aravis or libdc1394)
// into the pipeline, the vehicle link on a serial device, the planner flying
// the vehicle. GPS/INS comes from the flight computer's STATE packets; frames
// are stamped on the host's clock at arrival and mapped to GPS time through
// the STATE stream (the smallest host-minus-GPS offset seen lately, i.e. the
// least-delayed packet, minus the configured camera latency). The world frame
// is the previous map snapshot's origin when one exists (a restart continues
// the same map), else `origin` from the config, else the first valid STATE.
// Optionally records the raw frames and GPS/INS as a sequence directory.

#include <atomic>
#include <functional>
#include <optional>
#include <string>

#include "daemon/monitor/monitor.h"
#include "daemon/pipeline/pipeline.h"
#include "daemon/pipeline/planner_stage.h"
#include "modules/capture/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/status.h"

namespace touchdown {

struct FlightOptions {
  capture::CameraOptions camera;     // width/height are taken from the intrinsics
  std::string intrinsics_yaml;       // camera.yaml (sequence format): K, distortion, size, cam_from_body
  double camera_latency_s = 0;       // exposure to host arrival
  std::optional<Geodetic> origin;    // world frame (see above)
  std::string state_dir = "touchdown-state";
  std::string on_corrupt = "quarantine";  // a snapshot that cannot be loaded at start: quarantine | refuse
  std::string out_dir = "touchdown-out";
  std::string record_dir;            // empty: no recording; one holding a recording: the first free of DIR-2, DIR-3, ...
  double snapshot_interval_s = 30;
  double max_run_s = 0;              // 0: until stopped or landed (tests bound it)
  PipelineOptions pipeline;
  PlannerStageOptions planner;       // planner.serial.device: the vehicle link
  bool monitor_enabled = true;
  MonitorOptions monitor;
  std::function<void(int port)> monitor_started;
  const std::atomic<bool>* stop = nullptr;
  // Everything but the devices: the intrinsics file is read and checked, the
  // camera options validated.
  Status Validate() const;
};

// Runs until stopped (SIGINT/SIGTERM), landed, or max_run_s; saves the map
// to STATE/map.tdmap (also every snapshot_interval_s) and writes
// OUT/report.json (frames, camera and recording counters, stage statistics,
// planner counters and phase), OUT/map.tif, map.png, candidates.json,
// poses.tum. A camera that cannot be opened, or delivers another frame size
// than the intrinsics, is a start-up error.
Status RunFlight(const FlightOptions& options);

}  // namespace touchdown
