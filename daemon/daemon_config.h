#pragma once
// touchdownd's config file (README "touchdownd config"): the mode, the camera
// source, state and output folders, and the pipeline / planner / link
// sections. Every key is read strictly: an unknown key or a bad value is an
// error naming it, and the whole file is validated before anything starts.

#include <string>

#include "daemon/pipeline.h"
#include "daemon/planner_stage.h"
#include "modules/common/status.h"

namespace touchdown {

struct DaemonConfig {
  std::string mode = "replay";   // replay | sim | flight
  std::string camera;            // replay:SEQDIR | sim | aravis:ID | dc1394:GUID
  std::string state_dir = "touchdown-state";
  double snapshot_interval_s = 30;
  std::string out_dir = "touchdown-out";  // replay: the map, candidates, poses and report at the end
  std::string record_dir;        // flight: raw frames and state as a sequence (empty = off)
  std::string serial;            // vehicle link device (sim: the daemon's end of the pty)
  int monitor_port = 8080;
  std::string monitor_bind = "127.0.0.1";
  std::string monitor_token;      // operator actions need `Authorization: Bearer <token>`; empty: refused
  double monitor_max_commands_per_s = 1;
  // sim mode (README "touchdownd config"): the world and the mission.
  std::string sim_world;
  double sim_enable_agl_m = 120, sim_clock_rate = 4, sim_auto_approve_s = 5, sim_max_mission_s = 1200;
  PipelineOptions pipeline;
  PlannerStageOptions planner;
  Status Validate() const;
  // The part after "replay:" etc.
  std::string camera_kind() const { return camera.substr(0, camera.find(':')); }
  std::string camera_arg() const { return camera.find(':') == std::string::npos ? "" : camera.substr(camera.find(':') + 1); }
};

StatusOr<DaemonConfig> LoadDaemonConfig(const std::string& path);

}  // namespace touchdown
