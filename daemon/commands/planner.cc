#include "daemon/commands/commands.h"

#include <atomic>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <thread>

#include "daemon/commands/cli_args.h"
#include "daemon/commands/stop_signals.h"
#include "daemon/options/planner_config.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"

namespace touchdown {
int PlannerCommand(int argc, char** argv) {
  Args args(argc, argv, 2,
            {{"serial", true}, {"baud", true}, {"mavlink", true}, {"config", true}, {"candidate", true}, {"ground-height", true},
             {"auto-approve", true}});
  if (!args.error().empty()) return UsageError(args.error());
  PlannerStageOptions o;
  if (args.Has("config")) {
    auto loaded = LoadPlannerStageConfig(args.Str("config"));
    if (!loaded.ok()) return Fail(loaded.status());
    o = *loaded;
  }
  if (args.Has("serial") && args.Has("mavlink")) return UsageError("planner takes --serial or --mavlink, not both");
  if (args.Has("serial")) {
    o.serial.device = args.Str("serial");
    o.protocol = link::Protocol::kTouchdown;
  }
  if (args.Has("mavlink")) {
    o.mavlink.url = args.Str("mavlink");
    o.protocol = link::Protocol::kMavlink;
  }
  if (o.protocol == link::Protocol::kTouchdown && o.serial.device.empty()) {
    return UsageError("planner needs --serial DEVICE or --mavlink URL (or link.device / link.mavlink.url in --config)");
  }
  int baud = static_cast<int>(o.serial.baud);
  if (!args.Int("baud", &baud)) return UsageError(args.error());
  o.serial.baud = baud > 0 ? static_cast<unsigned>(baud) : 0;
  double cand[3] = {0, 0, 0};
  const bool has_candidate = args.Has("candidate");
  if (has_candidate && !ParseTriple(args.Str("candidate"), cand)) {
    return UsageError("--candidate must be EAST_M,NORTH_M,GROUND_HEIGHT_M, got '" + args.Str("candidate") + "'");
  }
  if (args.Has("ground-height")) {
    double h = 0;
    if (!args.Num("ground-height", &h)) return UsageError(args.error());
    o.enable_ground_height_m = h;
  } else if (has_candidate && !o.enable_ground_height_m) {
    o.enable_ground_height_m = cand[2];  // no better knowledge of the ground under the enable point
  }
  double auto_approve = -1;
  if (!args.Num("auto-approve", &auto_approve)) return UsageError(args.error());
  if (args.Has("auto-approve") && !(auto_approve >= 0)) return UsageError("--auto-approve must be >= 0 seconds");
  if (const Status s = o.Validate(); !s.ok()) return Fail(s);

  StopSignals signals("planner");
  WallClock clock;
  // The --candidate site: metres east/north of the enable point (the world origin), ground height WGS84.
  SiteCandidate candidate([&](const LocalFrame& world) {
    Geodetic g = world.ToGeodetic(Eigen::Vector3d(cand[0], cand[1], 0));
    g.height_m = cand[2];
    return world.ToEnu(g);
  });
  PlannerStage stage(o, &clock, has_candidate ? &candidate : nullptr);
  candidate.Watch(&stage);
  stage.SetLogger([&](const std::string& s) { LogLine(clock, "planner", s); });
  LogLine(clock, "planner",
          o.protocol == link::Protocol::kMavlink
              ? "MAVLink link " + o.mavlink.url + "; heartbeat at 1 Hz; waiting for the autopilot's position"
              : "link " + o.serial.device + " at " + std::to_string(o.serial.baud) + " baud; waiting for STATE");
  if (const Status s = stage.Open(); !s.ok()) return Fail(s);
  // --auto-approve S: the operator's approval S seconds into the hold, through
  // the same path as the monitor's button (MAVLink carries no OPERATOR).
  std::atomic<bool> done{false};
  std::thread approver;
  if (auto_approve >= 0) {
    approver = std::thread([&] {
      double hold_since = -1;
      while (!done) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        const double now = clock.Now().seconds();
        if (stage.published_phase() != planner::Phase::kHoldForApproval) {
          hold_since = -1;
          continue;
        }
        if (hold_since < 0) hold_since = now;
        if (now - hold_since >= auto_approve) {
          (void)stage.InjectOperator(link::OperatorCommand::kApproveLanding);
          LogLine(clock, "planner", "operator approval (--auto-approve)");
          return;
        }
      }
    });
  }
  stage.Run(signals.flag());
  done = true;
  if (approver.joinable()) approver.join();
  const auto& c = stage.counters();
  const auto& d = stage.link().decoder_counters();
  std::ostringstream os;
  os << "stopped in phase " << planner::PhaseName(stage.phase()) << "; states " << c.states << " (rejected "
     << c.states_rejected << "), waypoints sent " << c.waypoints_sent << ", send failures " << c.send_failures
     << ", operator commands " << c.operator_commands << " (ignored " << c.operator_ignored << "); decoder: frames "
     << d.frames_ok << ", garbage bytes " << d.garbage_bytes << ", bad crc " << d.bad_crc << ", bad length "
     << d.bad_length << ", bad checksum " << d.bad_checksum << ", bad value " << d.bad_value << "; port reopens "
     << (stage.link().opens() > 0 ? stage.link().opens() - 1 : 0);
  if (const auto* m = stage.mavlink()) {
    const auto& a = m->counters();
    const auto& mc = m->mavlink_counters();
    os << "; MAVLink: heartbeats " << a.heartbeats_in << ", states " << a.states_out << " (gated " << a.states_gated
       << "), setpoints " << a.setpoints_sent << ", mode requests " << a.mode_requests << ", commands " << a.commands_sent
       << " (acked " << a.commands_acked << ", refused " << a.commands_refused << ", unanswered " << a.commands_unanswered
       << "), frames lost " << mc.frames_lost << ", bad signature " << mc.bad_signature << ", unsigned refused "
       << mc.unsigned_refused << (m->status().pilot_override ? "; the pilot took over" : "");
  }
  LogLine(clock, "planner", os.str());
  return 0;
}

}  // namespace touchdown
