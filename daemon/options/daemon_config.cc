#include "daemon/options/daemon_config.h"

#include <cmath>

#include <yaml-cpp/yaml.h>

#include "daemon/mission/mission_support.h"
#include "modules/capture/sequence.h"
#include "daemon/options/config_node.h"
#include "daemon/options/key_table.h"
#include "daemon/options/pipeline_config.h"
#include "daemon/options/planner_config.h"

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
  TD_RETURN_IF_ERROR(ValidateOnCorrupt(on_corrupt));
  TD_RETURN_IF_ERROR(InRange("state.snapshot_interval_s", snapshot_interval_s, 0, 86400));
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
    if (mode == "sim" && p.mavlink.url.empty()) p.mavlink.url = "serial:///the-sims-pty";  // the sim sets it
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

Status CheckConfigFiles(const DaemonConfig& c) {
  if (c.mode == "replay") {
    auto seq = SequenceReader::Open(c.camera_arg());
    if (!seq.ok()) return seq.status().WithContext("camera replay:" + c.camera_arg());
  }
  return Status::Ok();
}

SimMissionOptions DaemonConfig::SimOptions() const {
  SimMissionOptions o = WithCommonKeys(sim, *this);
  o.on_corrupt = on_corrupt;
  return o;
}

FlightOptions DaemonConfig::FlightRunOptions() const {
  FlightOptions o = WithCommonKeys(flight, *this);
  o.on_corrupt = on_corrupt;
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

// Every key of touchdownd's config (README "touchdownd config"), each once.
void BindDaemonKeys(KeyTable& t, DaemonConfig* c) {
  t.Add("mode", &c->mode).Add("camera", &c->camera);
  t.Add("state.dir", &c->state_dir).Add("state.snapshot_interval_s", &c->snapshot_interval_s);
  t.Add("state.on_corrupt", &c->on_corrupt);
  t.Add("output.dir", &c->out_dir).Add("output.record_dir", &c->record_dir);
  MonitorOptions& m = c->monitor;
  t.Add("monitor.port", &m.port).Add("monitor.bind", &m.bind);
  t.AddCustom(
      "monitor.token", [&m](ConfigNode& n, const std::string& key) { n.Get(key, &m.token); },
      [&m](YAML::Emitter& e) { e << (m.token.empty() ? "" : "(set, not shown)"); });
  t.Add("monitor.max_commands_per_s", &m.max_commands_per_s).Add("monitor.allow_remote", &m.allow_remote);
  SimMissionOptions& s = c->sim;
  t.Add("sim.world", &s.world_yaml).Add("sim.enable_agl_m", &s.enable_agl_m).Add("sim.clock_rate", &s.clock_rate);
  t.Add("sim.pace_to_pipeline", &s.pace_to_pipeline);
  t.Add("sim.auto_approve_s", &s.auto_approve_s).Add("sim.auto_reject_s", &s.auto_reject_s);
  t.Add("sim.resource_sample_s", &s.resource_sample_s).Add("sim.max_mission_s", &s.max_mission_s);
  t.Add("sim.resume", &s.resume);
  t.AddCustom(
      "sim.faults",
      [&s](ConfigNode& n, const std::string& key) {
        s.faults.clear();
        for (ConfigNode& e : n.Elements(key)) {
          SimFault f;
          std::string kind;
          e.Get("kind", &kind);
          e.Get("at_s", &f.at_s);
          e.Get("duration_s", &f.duration_s);
          e.Get("count", &f.count);
          e.Get("offset_m", &f.offset_m);
          e.RejectUnknownKeys();
          // A bad kind is named with its place in the list; Validate() judges the rest.
          auto k = ParseFaultKind(kind);
          if (!k.ok()) e.AddError("kind", k.status().message());
          f.kind = k.ok() ? *k : SimFault::Kind::kCameraStall;
          s.faults.push_back(f);
        }
      },
      [&s](YAML::Emitter& e) {
        e << YAML::BeginSeq;
        for (const SimFault& f : s.faults) {
          e << YAML::Flow << YAML::BeginMap << YAML::Key << "kind" << YAML::Value << FaultKindName(f.kind) << YAML::Key << "at_s"
            << YAML::Value << f.at_s;
          if (f.duration_s != 0) e << YAML::Key << "duration_s" << YAML::Value << f.duration_s;
          if (f.count != 0) e << YAML::Key << "count" << YAML::Value << f.count;
          if (f.kind == SimFault::Kind::kGpsJump) e << YAML::Key << "offset_m" << YAML::Value << f.offset_m;
          e << YAML::EndMap;
        }
        e << YAML::EndSeq;
      });
  FlightOptions& f = c->flight;
  capture::CameraOptions& cam = f.camera;
  t.Add("capture.intrinsics", &f.intrinsics_yaml).Add("capture.pixel_format", &cam.pixel_format);
  t.Add("capture.exposure_us", &cam.exposure_us).Add("capture.frame_rate_hz", &cam.frame_rate_hz);
  t.Add("capture.packet_size", &cam.packet_size).Add("capture.buffers", &cam.buffers);
  t.Add("capture.grab_timeout_s", &cam.grab_timeout_s).Add("capture.reconnect_after_s", &cam.reconnect_after_s);
  t.Add("capture.reconnect_interval_s", &cam.reconnect_interval_s).Add("capture.latency_s", &f.camera_latency_s);
  t.AddCustom(
      "capture.origin",
      [&f](ConfigNode& n, const std::string& key) {
        if (!n.HasValue(key)) return;  // absent or ~: the map's or the first fix's
        ConfigNode g = n.Child(key);
        Geodetic origin;
        g.Get("lat_deg", &origin.lat_deg);
        g.Get("lon_deg", &origin.lon_deg);
        g.Get("height_m", &origin.height_m);
        g.RejectUnknownKeys();
        f.origin = origin;
      },
      [&f](YAML::Emitter& e) {
        if (!f.origin) {
          e << YAML::Null;
          return;
        }
        e << YAML::Flow << YAML::BeginMap << YAML::Key << "lat_deg" << YAML::Value << f.origin->lat_deg << YAML::Key
          << "lon_deg" << YAML::Value << f.origin->lon_deg << YAML::Key << "height_m" << YAML::Value << f.origin->height_m
          << YAML::EndMap;
      });
  BindPipelineKeys(t, &c->pipeline);
  BindPlannerStageKeys(t, &c->planner);
}

}  // namespace

StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path) {
  auto node = LoadYamlMap(path);
  if (!node.ok()) return node.status();
  ConfigNode root = ConfigNode::Root(*node, path);
  DaemonConfig c;
  KeyTable t;
  BindDaemonKeys(t, &c);
  t.Read(root);
  TD_RETURN_IF_ERROR(root.status());
  RelativeToConfig(path, &c.sim.world_yaml);
  RelativeToConfig(path, &c.flight.intrinsics_yaml);
  c.serial = c.planner.serial.device;
  return c;
}

std::string EffectiveConfigYaml(const DaemonConfig& config) {
  DaemonConfig c = config;
  KeyTable t;
  BindDaemonKeys(t, &c);
  return t.ToYaml();
}

}  // namespace touchdown
