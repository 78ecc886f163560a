#include "daemon/link_commands.h"

#include <atomic>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <thread>

#include "daemon/cli_args.h"
#include "daemon/planner_config.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"

namespace touchdown {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void OnSignal(int) { g_stop = true; }

void InstallSignalHandlers() {
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

void LogLine(const Clock& clock, const std::string& who, const std::string& s) {
  char t[32];
  std::snprintf(t, sizeof t, "%9.2f", clock.Now().seconds());
  std::cerr << "[" << t << " s] " << who << ": " << s << "\n";
}

bool ParseTriple(const std::string& s, double v[3]) {
  std::istringstream in(s);
  char c1 = 0, c2 = 0;
  if (!(in >> v[0] >> c1 >> v[1] >> c2 >> v[2]) || c1 != ',' || c2 != ',') return false;
  in >> std::ws;
  return in.eof() && std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

}  // namespace

int PlannerCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {{"serial", true}, {"baud", true}, {"config", true}, {"candidate", true}, {"ground-height", true}});
  if (!args.error().empty()) return UsageError(args.error());
  PlannerStageOptions o;
  if (args.Has("config")) {
    auto loaded = LoadPlannerStageConfig(args.Str("config"));
    if (!loaded.ok()) return Fail(loaded.status());
    o = *loaded;
  }
  if (args.Has("serial")) o.serial.device = args.Str("serial");
  if (o.serial.device.empty()) return UsageError("planner needs --serial DEVICE (or link.device in --config)");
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
  if (const Status s = o.Validate(); !s.ok()) return Fail(s);

  InstallSignalHandlers();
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
  LogLine(clock, "planner", "link " + o.serial.device + " at " + std::to_string(o.serial.baud) + " baud; waiting for STATE");
  if (const Status s = stage.Open(); !s.ok()) return Fail(s);
  stage.Run(g_stop);
  const auto& c = stage.counters();
  const auto& d = stage.link().decoder_counters();
  std::ostringstream os;
  os << "stopped in phase " << planner::PhaseName(stage.phase()) << "; states " << c.states << " (rejected "
     << c.states_rejected << "), waypoints sent " << c.waypoints_sent << ", send failures " << c.send_failures
     << ", operator commands " << c.operator_commands << " (ignored " << c.operator_ignored << "); decoder: frames "
     << d.frames_ok << ", garbage bytes " << d.garbage_bytes << ", bad crc " << d.bad_crc << ", bad length "
     << d.bad_length << ", bad checksum " << d.bad_checksum << ", bad value " << d.bad_value << "; port reopens "
     << (stage.link().port().counters().opens > 0 ? stage.link().port().counters().opens - 1 : 0);
  LogLine(clock, "planner", os.str());
  return 0;
}

int FlightSimCommand(int argc, char** argv) {
  Args args(argc, argv, 2,
            {{"serial", true}, {"baud", true}, {"lat", true}, {"lon", true}, {"height", true}, {"ground-height", true},
             {"yaw-deg", true}, {"seed", true}, {"position-sigma", true}, {"auto-approve", true}, {"exit-on-landed", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.Has("serial")) return UsageError("flightsim needs --serial DEVICE");
  sim::FlightSimOptions o;
  link::SerialOptions serial;
  serial.device = args.Str("serial");
  int baud = 115200, seed = 1;
  double auto_approve = -1;
  bool ok = args.Int("baud", &baud) && args.Num("lat", &o.start.lat_deg) && args.Num("lon", &o.start.lon_deg) &&
            args.Num("height", &o.start.height_m) && args.Num("yaw-deg", &o.start_yaw_deg) && args.Int("seed", &seed) &&
            args.Num("position-sigma", &o.position_sigma_m) && args.Num("auto-approve", &auto_approve);
  if (!args.Has("ground-height")) o.ground_height_m = o.start.height_m - 60;  // 60 m AGL by default
  ok = ok && args.Num("ground-height", &o.ground_height_m);
  if (!ok) return UsageError(args.error());
  serial.baud = baud > 0 ? static_cast<unsigned>(baud) : 0;
  o.seed = static_cast<uint64_t>(seed);
  if (const Status s = serial.Validate(); !s.ok()) return Fail(s);

  InstallSignalHandlers();
  WallClock clock;
  sim::FlightComputerSim fc(o, serial, &clock);
  if (const Status s = fc.Start(); !s.ok()) return Fail(s);
  std::ostringstream os;
  os.precision(9);
  os << "flight computer on " << serial.device << ": start lat " << o.start.lat_deg << " lon " << o.start.lon_deg
     << " height " << o.start.height_m << " m, ground " << o.ground_height_m << " m";
  LogLine(clock, "flightsim", os.str());
  double hold_since = -1, landed_at = -1, next_report = 0;
  bool approved = false;
  link::FlightMode last_mode = link::FlightMode::kHold;
  uint64_t last_waypoints = 0;
  while (!g_stop) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const auto s = fc.snapshot();
    const double now = clock.Now().seconds();
    if (s.waypoints > 0 && (s.mode != last_mode || last_waypoints == 0)) {
      LogLine(clock, "flightsim", "flight mode " + std::to_string(static_cast<int>(s.mode)));
      last_mode = s.mode;
    }
    last_waypoints = s.waypoints;
    if (auto_approve >= 0 && !approved) {
      if (s.mode == link::FlightMode::kHold && !s.link_lost) {
        if (hold_since < 0) hold_since = now;
        if (now - hold_since >= auto_approve) {
          fc.RelayOperator(link::OperatorCommand::kApproveLanding);
          LogLine(clock, "flightsim", "relayed operator approval (--auto-approve)");
          approved = true;
        }
      } else {
        hold_since = -1;
      }
    }
    if (now >= next_report) {
      char line[160];
      std::snprintf(line, sizeof line, "E %.1f N %.1f U %.1f m, speed %.1f m/s%s%s", s.enu.x(), s.enu.y(), s.enu.z(),
                    s.velocity.norm(), s.landed ? ", landed" : "", s.link_lost ? ", no waypoints (hovering)" : "");
      LogLine(clock, "flightsim", line);
      next_report = now + 5;
    }
    if (s.landed && landed_at < 0) {
      landed_at = now;
      LogLine(clock, "flightsim", "landed");
    }
    if (args.Has("exit-on-landed") && landed_at >= 0 && now - landed_at > 2) break;
  }
  fc.Stop();
  return 0;
}

int PtyBridgeCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 2) return UsageError("pty-bridge needs two paths: PATH_A PATH_B");
  link::PtyBridge bridge(args.positional()[0], args.positional()[1]);
  if (const Status s = bridge.Start(); !s.ok()) return Fail(s);
  InstallSignalHandlers();
  std::cerr << "pty-bridge: " << args.positional()[0] << " <-> " << args.positional()[1] << " (Ctrl-C stops)\n";
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  bridge.Stop();
  std::cerr << "pty-bridge: forwarded " << bridge.bytes_forwarded() << " bytes, dropped " << bridge.bytes_dropped() << "\n";
  return 0;
}

}  // namespace touchdown
