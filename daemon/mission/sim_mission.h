#pragma once
// touchdownd's sim mode (issue 8): the closed-loop landing mission on a
// simulated world. The flight-computer simulator sits on the far end of a
// pseudo-terminal pair, so the daemon's planner talks to it through its real
// serial code; a capture source renders each frame from the simulated
// vehicle's true pose (and synthesises its GPS/INS); the pipeline maps the
// terrain; the planner flies the box search, takes the map's best landing
// candidate, spirals down, holds for approval (given by the config after a
// delay, or by an operator), descends and lands. All of it on one clock,
// real time or faster.

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "daemon/mission/fault_campaign.h"
#include "daemon/monitor/monitor.h"
#include "daemon/pipeline/pipeline.h"
#include "daemon/pipeline/planner_stage.h"
#include "modules/common/status.h"

namespace touchdown {

struct SimMissionOptions {
  std::string world_yaml;        // the world, camera, GPS/INS and image options (README "World YAML")
  std::string out_dir = "mission";
  std::string state_dir = "touchdown-state";  // the pty pair lives here; map snapshots too
  double enable_agl_m = 120;     // the vehicle starts hovering this high above the world's flight.start_m
  double clock_rate = 4;         // simulated seconds per real second
  bool pace_to_pipeline = false; // hold the clock while the pipeline has not taken the last frame: no frame dropped, the
                                 // simulation slows instead (tests, sanitizers); off: real time, a slow pipeline drops frames
  double auto_approve_s = 5;     // approve this long after the planner starts holding (< 0: wait for an operator)
  double auto_reject_s = -1;     // reject each held site this long into the hold, so the search goes on (soak; < 0: off)
  double resource_sample_s = 10; // simulated seconds between memory samples (report.json "resources")
  double max_mission_s = 1200;   // simulated seconds before giving up
  double snapshot_interval_s = 30;
  // Continue the map in state_dir/map.tdmap when there is one (a restart
  // after a crash: `make chaos`); off, every mission maps afresh. A snapshot
  // that cannot be loaded is handled by on_corrupt (state.on_corrupt); one
  // of another world (origin) is an error.
  bool resume = false;
  std::string on_corrupt = "quarantine";
  // The fault campaign (README "Fault campaign"): injected on the mission's
  // clock, each outcome judged and written to OUT/faults.{json,md}.
  std::vector<SimFault> faults;
  PipelineOptions pipeline;
  PlannerStageOptions planner;
  bool monitor_enabled = true;
  MonitorOptions monitor;  // the status page and operator actions (approve feeds the planner)
  std::function<void(int port)> monitor_started;  // optional: told the bound port
  const std::atomic<bool>* stop = nullptr;
  Status Validate() const;
};

// Writes OUT/report.json (end: landed|aborted|timed_out|stopped, landed, landing_east_m, landing_north_m,
// landing_site_truth_safe, mission_s, frames, phases, candidates, stages with
// their deepest queues, resources: the daemon's resident memory over the
// mission; resumed; faults), OUT/map.png
// (the map with the trajectory and the landing point), OUT/map.tif,
// OUT/candidates.json, OUT/poses.tum and OUT/truth/{dem,safe_mask}.tif.
Status RunSimMission(const SimMissionOptions& options);

}  // namespace touchdown
