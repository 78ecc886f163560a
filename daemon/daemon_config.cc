#include "daemon/daemon_config.h"

#include <cmath>

#include "daemon/config_node.h"
#include "daemon/pipeline_config.h"
#include "daemon/planner_config.h"

namespace touchdown {

Status DaemonConfig::Validate() const {
  if (mode != "replay" && mode != "sim" && mode != "flight") return Status::Error("mode must be replay|sim|flight, got '" + mode + "'");
  const std::string kind = camera_kind();
  if (kind != "replay" && kind != "sim" && kind != "aravis" && kind != "dc1394") {
    return Status::Error("camera must be replay:SEQDIR|sim|aravis:ID|dc1394:GUID, got '" + camera + "'");
  }
  if (kind == "replay" && camera_arg().empty()) {
    return Status::Error("camera '" + camera + "' needs its argument after ':'");
  }
  if (mode == "replay" && kind != "replay") return Status::Error("mode replay needs camera replay:SEQDIR, got '" + camera + "'");
  if (mode == "sim" && kind != "sim") return Status::Error("mode sim needs camera sim, got '" + camera + "'");
  if (mode == "flight" && kind != "aravis" && kind != "dc1394") {
    return Status::Error("mode flight needs camera aravis:ID or dc1394:GUID, got '" + camera + "'");
  }
  if (state_dir.empty()) return Status::Error("state.dir must not be empty");
  if (!(snapshot_interval_s > 0) || !std::isfinite(snapshot_interval_s)) return Status::Error("state.snapshot_interval_s must be > 0");
  if (mode == "sim") {
    TD_RETURN_IF_ERROR(SimOptions().Validate());  // pipeline and monitor included
  } else if (mode == "flight") {
    TD_RETURN_IF_ERROR(FlightRunOptions().Validate());  // camera, intrinsics, pipeline, planner/link, monitor
  } else {
    TD_RETURN_IF_ERROR(monitor.Validate());
    TD_RETURN_IF_ERROR(pipeline.Validate().WithContext("pipeline"));
  }
  if (mode != "replay") {
    PlannerStageOptions p = planner;
    if (mode == "sim" && p.serial.device.empty()) p.serial.device = "(the sim's pty)";
    TD_RETURN_IF_ERROR(p.Validate().WithContext("planner/link"));
  }
  return Status::Ok();
}

namespace {
// The keys every live mode takes from the top level of the config.
template <typename RunOptions>
RunOptions WithCommonKeys(RunOptions o, const DaemonConfig& c) {
  o.out_dir = c.out_dir;
  o.state_dir = c.state_dir;
  o.snapshot_interval_s = c.snapshot_interval_s;
  o.pipeline = c.pipeline;
  o.planner = c.planner;
  o.monitor = c.monitor;
  return o;
}
}  // namespace

SimMissionOptions DaemonConfig::SimOptions() const { return WithCommonKeys(sim, *this); }

FlightOptions DaemonConfig::FlightRunOptions() const {
  FlightOptions o = WithCommonKeys(flight, *this);
  (void)capture::ParseCameraSpec(camera, &o.camera);  // Validate() checked the form
  o.record_dir = record_dir;
  return o;
}

namespace {
// A relative path in a config is relative to the config file.
void RelativeToConfig(const std::string& config_path, std::string* p) {
  if (p->empty() || (*p)[0] == '/') return;
  const size_t slash = config_path.rfind('/');
  if (slash != std::string::npos) *p = config_path.substr(0, slash + 1) + *p;
}
}  // namespace

StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path) {
  auto node = LoadYamlMap(path);
  if (!node.ok()) return node.status();
  ConfigNode root = ConfigNode::Root(*node, path);
  DaemonConfig c;
  root.Get("mode", &c.mode);
  root.Get("camera", &c.camera);
  if (root.Has("state")) {
    ConfigNode s = root.Child("state");
    s.Get("dir", &c.state_dir);
    s.Get("snapshot_interval_s", &c.snapshot_interval_s);
    s.RejectUnknownKeys();
  }
  if (root.Has("output")) {
    ConfigNode s = root.Child("output");
    s.Get("dir", &c.out_dir);
    s.Get("record_dir", &c.record_dir);
    s.RejectUnknownKeys();
  }
  if (root.Has("monitor")) {
    ConfigNode s = root.Child("monitor");
    s.Get("port", &c.monitor.port);
    s.Get("bind", &c.monitor.bind);
    s.Get("token", &c.monitor.token);
    s.Get("max_commands_per_s", &c.monitor.max_commands_per_s);
    s.RejectUnknownKeys();
  }
  if (root.Has("sim")) {
    ConfigNode s = root.Child("sim");
    s.Get("world", &c.sim.world_yaml);
    s.Get("enable_agl_m", &c.sim.enable_agl_m);
    s.Get("clock_rate", &c.sim.clock_rate);
    s.Get("auto_approve_s", &c.sim.auto_approve_s);
    s.Get("auto_reject_s", &c.sim.auto_reject_s);
    s.Get("resource_sample_s", &c.sim.resource_sample_s);
    s.Get("max_mission_s", &c.sim.max_mission_s);
    s.RejectUnknownKeys();
    RelativeToConfig(path, &c.sim.world_yaml);
  }
  if (root.Has("capture")) {
    ConfigNode s = root.Child("capture");
    capture::CameraOptions& cam = c.flight.camera;
    s.Get("intrinsics", &c.flight.intrinsics_yaml);
    s.Get("pixel_format", &cam.pixel_format);
    s.Get("exposure_us", &cam.exposure_us);
    s.Get("frame_rate_hz", &cam.frame_rate_hz);
    s.Get("packet_size", &cam.packet_size);
    s.Get("buffers", &cam.buffers);
    s.Get("grab_timeout_s", &cam.grab_timeout_s);
    s.Get("reconnect_after_s", &cam.reconnect_after_s);
    s.Get("reconnect_interval_s", &cam.reconnect_interval_s);
    s.Get("latency_s", &c.flight.camera_latency_s);
    if (s.Has("origin")) {
      ConfigNode g = s.Child("origin");
      Geodetic origin;
      g.Get("lat_deg", &origin.lat_deg);
      g.Get("lon_deg", &origin.lon_deg);
      g.Get("height_m", &origin.height_m);
      g.RejectUnknownKeys();
      c.flight.origin = origin;
    }
    s.RejectUnknownKeys();
    RelativeToConfig(path, &c.flight.intrinsics_yaml);
  }
  ReadPipelineConfig(root, &c.pipeline);
  ReadPlannerStageConfig(root, &c.planner);
  root.RejectUnknownKeys();
  TD_RETURN_IF_ERROR(root.status());
  c.serial = c.planner.serial.device;
  return c;
}

}  // namespace touchdown
