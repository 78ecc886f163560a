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
  if ((kind == "replay" || kind == "aravis" || kind == "dc1394") && camera_arg().empty()) {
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

SimMissionOptions DaemonConfig::SimOptions() const {
  SimMissionOptions o = sim;
  o.out_dir = out_dir;
  o.state_dir = state_dir;
  o.snapshot_interval_s = snapshot_interval_s;
  o.pipeline = pipeline;
  o.planner = planner;
  o.monitor = monitor;
  return o;
}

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
    s.Get("max_mission_s", &c.sim.max_mission_s);
    s.RejectUnknownKeys();
    // A relative world path is relative to the config file.
    if (!c.sim.world_yaml.empty() && c.sim.world_yaml[0] != '/') {
      const size_t slash = path.rfind('/');
      if (slash != std::string::npos) c.sim.world_yaml = path.substr(0, slash + 1) + c.sim.world_yaml;
    }
  }
  ReadPipelineConfig(root, &c.pipeline);
  ReadPlannerStageConfig(root, &c.planner);
  root.RejectUnknownKeys();
  TD_RETURN_IF_ERROR(root.status());
  c.serial = c.planner.serial.device;
  return c;
}

}  // namespace touchdown
