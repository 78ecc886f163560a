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

int FlightSimCommand(int argc, char** argv) {
  Args args(argc, argv, 2,
            {{"serial", true}, {"baud", true}, {"protocol", true}, {"mavlink", true}, {"autopilot", true}, {"lat", true}, {"lon", true}, {"height", true}, {"ground-height", true},
             {"yaw-deg", true}, {"seed", true}, {"position-sigma", true}, {"auto-approve", true}, {"exit-on-landed", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.Has("serial") && !args.Has("mavlink")) return UsageError("flightsim needs --serial DEVICE or --mavlink URL");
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
  // The wire: the seed's protocol, or MAVLink as a PX4 (ArduPilot) in offboard speaks it.
  const std::string protocol = args.Has("protocol") ? args.Str("protocol") : args.Has("mavlink") ? "mavlink" : "touchdown";
  if (protocol != "touchdown" && protocol != "mavlink") return UsageError("--protocol must be touchdown or mavlink, got '" + protocol + "'");
  if (protocol == "mavlink") {
    o.protocol = link::Protocol::kMavlink;
    // The autopilot end of a MAVLink link: udpout to the companion's udpin, or the serial device.
    o.mavlink.url = args.Has("mavlink") ? args.Str("mavlink") : "serial://" + serial.device + ":" + std::to_string(serial.baud);
    const std::string ap = args.Has("autopilot") ? args.Str("autopilot") : "px4";
    if (ap != "px4" && ap != "ardupilot") return UsageError("--autopilot must be px4 or ardupilot, got '" + ap + "'");
    o.mavlink.autopilot = o.autopilot.autopilot = ap == "px4" ? link::mavlink::Autopilot::kPx4 : link::mavlink::Autopilot::kArduPilot;
    if (const Status s = o.mavlink.Validate(); !s.ok()) return Fail(s);
    if (auto_approve >= 0) {
      return UsageError("--auto-approve relays an OPERATOR packet, which MAVLink does not carry: approve at the companion "
                        "(its monitor, or planner --auto-approve S)");
    }
  } else if (args.Has("mavlink") || args.Has("autopilot")) {
    return UsageError("--mavlink and --autopilot need --protocol mavlink");
  } else if (const Status s = serial.Validate(); !s.ok()) {
    return Fail(s);
  }

  StopSignals signals("flightsim");
  WallClock clock;
  sim::FlightComputerSim fc(o, serial, &clock);
  if (const Status s = fc.Start(); !s.ok()) return Fail(s);
  std::ostringstream os;
  os.precision(9);
  os << "flight computer on " << (o.protocol == link::Protocol::kMavlink ? o.mavlink.url + " (MAVLink)" : serial.device) << ": start lat " << o.start.lat_deg << " lon " << o.start.lon_deg
     << " height " << o.start.height_m << " m, ground " << o.ground_height_m << " m";
  LogLine(clock, "flightsim", os.str());
  double hold_since = -1, landed_at = -1, next_report = 0;
  bool approved = false;
  link::FlightMode last_mode = link::FlightMode::kHold;
  uint64_t last_waypoints = 0;
  while (!signals.flag()) {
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

}  // namespace touchdown
