#pragma once
// touchdownd's config file (README "touchdownd config"): the mode, the camera
// source, state and output folders, and the pipeline / planner / link
// sections. Every key is read strictly: an unknown key or a bad value is an
// error naming it, and the whole file is validated before anything starts.

#include <string>

#include "daemon/pipeline/pipeline.h"
#include "daemon/monitor/monitor.h"
#include "daemon/pipeline/planner_stage.h"
#include "daemon/mission/flight_mission.h"
#include "daemon/mission/sim_mission.h"
#include "modules/common/status.h"

namespace touchdown {

struct DaemonConfig {
  std::string mode = "replay";   // replay | sim | flight
  std::string camera;            // replay:SEQDIR | sim | aravis:ID | dc1394:GUID
  std::string state_dir = "touchdown-state";
  double snapshot_interval_s = 30;
  std::string on_corrupt = "quarantine";  // state.on_corrupt: a snapshot that cannot be loaded at start: quarantine | refuse
  std::string out_dir = "touchdown-out";  // replay: the map, candidates, poses and report at the end
  std::string record_dir;        // flight: raw frames and state as a sequence (empty = off)
  std::string serial;            // vehicle link device (sim: the daemon's end of the pty)
  MonitorOptions monitor;        // monitor.bind, port, token, max_commands_per_s
  // sim mode (README "touchdownd config"): the `sim:` keys; SimOptions() adds the rest.
  SimMissionOptions sim;
  // flight mode: the `capture:` keys (camera settings, intrinsics, latency, origin); FlightOptions() adds the rest.
  FlightOptions flight;
  PipelineOptions pipeline;
  PlannerStageOptions planner;
  Status Validate() const;
  // The mission of mode sim: the `sim:` keys with this config's state, output,
  // snapshot interval, pipeline, planner/link and monitor.
  SimMissionOptions SimOptions() const;
  // The run of mode flight: the `capture:` keys, the camera from `camera`
  // (aravis:ID / dc1394:GUID), and this config's state, output, recording,
  // snapshot interval, pipeline, planner/link and monitor.
  FlightOptions FlightRunOptions() const;
  // The part after "replay:" etc.
  std::string camera_kind() const { return camera.substr(0, camera.find(':')); }
  std::string camera_arg() const { return camera.find(':') == std::string::npos ? "" : camera.substr(camera.find(':') + 1); }
};

StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path);
// --check-config beyond Validate() (which already reads the sim world with
// its DEM and ortho, and the flight intrinsics): the replay sequence is
// opened and its frame list checked, as the run would.
Status CheckConfigFiles(const DaemonConfig& config);
// Every key with the value the run will use, as YAML (`touchdownd
// --check-config` prints it; the monitor token is not shown).
std::string EffectiveConfigYaml(const DaemonConfig& config);

}  // namespace touchdown
