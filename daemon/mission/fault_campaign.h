#pragma once
// The sim mission's fault campaign (issue 25, `make chaos`): faults
// injected into the closed loop on a schedule (the config's sim.faults),
// each with its expected outcome checked while the mission flies. Each row
// is written to OUT/faults.json and OUT/faults.md as soon as it is decided,
// so a run that is killed keeps what it found.

#include <functional>
#include <future>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/status.h"
#include "planner/planner.h"

namespace touchdown {

class Json;

struct SimFault {
  enum class Kind { kCameraStall, kCorruptFrames, kGpsInsGap, kGpsJump, kStateLoss, kLinkGarbage, kMonitorFlood };
  Kind kind = Kind::kCameraStall;
  double at_s = 0;        // simulated seconds after the mission starts
  double duration_s = 0;  // camera_stall, gpsins_gap, gps_jump, state_loss, monitor_flood
  int count = 0;          // corrupt_frames: frames; link_garbage: bytes; monitor_flood: idle connections
  double offset_m = 50;   // gps_jump: how far east the STATE position jumps
};
const char* FaultKindName(SimFault::Kind kind);
StatusOr<SimFault::Kind> ParseFaultKind(const std::string& name);
// Each fault's ranges, and the schedule: in time order, each starting at
// least 10 s after the one before ended (its outcome is judged alone).
Status ValidateFaults(const std::vector<SimFault>& faults);

// What the campaign watches, sampled by the mission loop at every tick.
struct MissionProbe {
  planner::Phase phase = planner::Phase::kDisabled;
  uint64_t frames_mapped = 0;  // frames through the mapping (depth) stage (a hovering vehicle maps frames, not points)
  int frames_lost = 0;         // frames skipped before tracking (any cause) plus frames refused by depth
  int frames_flagged = 0;      // frames stamped with a flag (GPS/INS missing, coasting, ...)
  uint64_t jumps_rejected = 0, jumps_accepted = 0, garbage_bytes = 0, bad_crc = 0;
};

// What a monitor flood measured: its status probes while the idle
// connections were held open.
struct FloodResult {
  int connections = 0;  // idle connections that were open
  int probes = 0, failures = 0;
  double worst_ms = 0, median_ms = 0;
};

// How the campaign injects (the sim rig's hooks) and what it reads besides the probe.
struct FaultHooks {
  std::function<void(double until_s)> stall_camera, withhold_gpsins;  // clock seconds
  std::function<void(int frames)> corrupt_frames;
  std::function<void(const Eigen::Vector3d& offset_enu_m)> state_offset;
  std::function<void(bool on)> state_output;
  std::function<void(int bytes, int bad_crc_frames)> link_garbage;
  std::function<std::future<FloodResult>(int connections, double sim_s)> monitor_flood;
  std::function<std::vector<uint64_t>()> candidates;  // the ids of the map's certified landing sites now
};

class FaultCampaign {
 public:
  // `hold_timeout_s` / `abort_timeout_s`: the planner's STATE-loss limits, which the expectations follow.
  FaultCampaign(std::vector<SimFault> faults, FaultHooks hooks, double hold_timeout_s, double abort_timeout_s,
                std::string out_dir);
  // Injects what is due, follows what is running, decides what has played
  // out. `t0` is the mission's start on the same clock as `now`.
  void Tick(double t0, double now, const MissionProbe& probe);
  // Ends whatever still runs (STATE back on, no offset), deciding rows not yet decided as not observed.
  void Finish(double now, const MissionProbe& probe);

  bool empty() const { return rows_.empty(); }
  bool all_decided() const;
  int failed() const;
  // An injected abort happened as expected: the mission may end.
  bool expected_abort_seen() const;
  // "faults": {"injected", "decided", "failed", "rows": [...]} as a key of an open object.
  void WriteJson(Json& j) const;

 private:
  struct Row {
    SimFault fault;
    enum class State { kPending, kActive, kWatching, kDone } state = State::kPending;
    double start = 0, end = 0;  // clock seconds
    MissionProbe before, at_end;
    planner::Phase phase_before = planner::Phase::kDisabled;
    std::vector<uint64_t> candidates_before;
    uint64_t mapped_mark = 0;
    double hold_at = -1, abort_at = -1, resumed_at = -1, progress_at = -1;
    bool held = false, aborted = false;
    std::future<FloodResult> flood;
    bool pass = false;
    std::string expected, observed;
    double recover_s = -1;  // < 0: not applicable
  };
  void Inject(Row& r, double now, const MissionProbe& p);
  void EndFault(Row& r, double now, const MissionProbe& p);
  // True when the row is decided (pass set, observed written).
  bool Judge(Row& r, double now, const MissionProbe& p, bool final_call);
  void Decide(Row& r, bool pass, const std::string& observed, double recover_s);
  // Whether the sites certified before the fault are still certified (a
  // share kKeptShare of them: the map's own re-scoring retires a few), and the text saying so.
  std::pair<bool, std::string> SitesKept(const Row& r) const;
  void Save() const;

  std::vector<Row> rows_;
  FaultHooks hooks_;
  double hold_timeout_s_, abort_timeout_s_;
  std::string out_dir_;
};

}  // namespace touchdown
