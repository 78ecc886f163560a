// touchdownd: the onboard daemon (DESIGN §1, §12; issue 8).
//   touchdownd --config FILE [--camera replay:SEQDIR|sim|aravis:ID|dc1394:GUID] [--serial DEVICE | --mavlink URL]
//              [--record DIR] [--state-dir DIR] [--monitor-port P] [--check-config]
// The whole config is validated before anything starts; SIGINT/SIGTERM end
// the run cleanly (the map is saved) with exit status 0.
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstring>
#include <iostream>
#include <thread>

#include <glog/logging.h>

#include "daemon/commands/cli_args.h"
#include "daemon/commands/stop_signals.h"
#include "daemon/options/daemon_config.h"
#include "daemon/mission/replay.h"
#include "daemon/mission/sim_mission.h"

namespace touchdown {
namespace {

constexpr const char* kDaemonUsage =
    "usage: touchdownd --config FILE [--camera replay:SEQDIR|sim|aravis:ID|dc1394:GUID]\n"
    "                  [--serial DEVICE | --mavlink URL] [--record DIR] [--state-dir DIR] [--monitor-port P]\n"
    "                  [--check-config]\n"
    "  --mavlink URL: the vehicle link is MAVLink 2 (link.protocol mavlink) on udpin://HOST:PORT,\n"
    "                 udpout://HOST:PORT or serial:///dev/DEV:BAUD.\n"
    "  Modes (config key `mode`): replay (a sequence directory through the pipeline), sim, flight.\n"
    "  SIGINT/SIGTERM: the map is saved to STATE/map.tdmap and the daemon exits 0.\n"
    "  -v N: more log detail on stderr (1: a line per frame).\n";

int Main(int argc, char** argv) {
  SetProgram("touchdownd", kDaemonUsage);
  if ((argc >= 2 && !std::strcmp(argv[1], "help")) || WantsHelp(argc, argv, 1)) {
    std::cout << kDaemonUsage;
    return 0;
  }
  Args args(argc, argv, 1,
            {{"config", true}, {"camera", true}, {"serial", true}, {"record", true}, {"state-dir", true},
             {"monitor-port", true}, {"mavlink", true}, {"check-config", false}});
  if (!args.error().empty()) return UsageError(args.error());
  if (!args.positional().empty()) return UsageError("touchdownd takes no positional arguments");
  if (!args.Has("config")) return UsageError("touchdownd needs --config FILE");
  auto cfg_or = LoadDaemonConfig(args.Str("config"));
  if (!cfg_or.ok()) return Fail(cfg_or.status());
  DaemonConfig c = *cfg_or;
  if (args.Has("camera")) c.camera = args.Str("camera");
  if (args.Has("serial") && args.Has("mavlink")) return UsageError("touchdownd takes --serial or --mavlink, not both");
  if (args.Has("serial")) {
    c.serial = c.planner.serial.device = args.Str("serial");
    c.planner.protocol = link::Protocol::kTouchdown;
  }
  if (args.Has("mavlink")) {  // overrides link.protocol and link.mavlink.url
    c.planner.mavlink.url = args.Str("mavlink");
    c.planner.protocol = link::Protocol::kMavlink;
  }
  if (args.Has("record")) c.record_dir = args.Str("record");
  if (args.Has("state-dir")) c.state_dir = args.Str("state-dir");
  if (!args.Int("monitor-port", &c.monitor.port)) return UsageError(args.error());
  if (const Status s = c.Validate(); !s.ok()) return Fail(s.WithContext(args.Str("config")));
  if (args.Has("check-config")) {
    if (const Status s = CheckConfigFiles(c); !s.ok()) return Fail(s.WithContext(args.Str("config")));
    std::cout << "# " << args.Str("config") << ": OK (mode " << c.mode << ", camera " << c.camera << "); the effective config:\n"
              << EffectiveConfigYaml(c);
    return 0;
  }

  // SIGINT/SIGTERM: the run stops, the map is saved (stop_signals.h).
  StopSignals signals("touchdownd", "stopping, saving the map");
  const std::atomic<bool>& stop = signals.flag();

  if (c.mode == "replay") {
    ReplayOptions o;
    o.sequence_dir = c.camera_arg();
    o.out_dir = c.out_dir;
    o.pipeline = c.pipeline;
    o.state_dir = c.state_dir;
    o.snapshot_interval_s = c.snapshot_interval_s;
    o.on_corrupt = c.on_corrupt;
    o.stop = &stop;
    LOG(INFO) << "touchdownd: replay of " << o.sequence_dir << ", poses " << o.pipeline.poses << ", state in " << c.state_dir
              << ", outputs in " << c.out_dir;
    const Status s = RunReplay(o, ProgressBar("touchdownd"));
    if (!s.ok()) return Fail(s);
    return 0;
  }
  if (c.mode == "sim") {
    SimMissionOptions o = c.SimOptions();
    o.stop = &stop;
    const Status s = RunSimMission(o);
    if (!s.ok()) return Fail(s);
    return 0;
  }
  FlightOptions o = c.FlightRunOptions();
  o.stop = &stop;
  LOG(INFO) << "touchdownd: flight with camera " << c.camera << ", link " << o.planner.serial.device << ", state in "
            << c.state_dir << (c.record_dir.empty() ? "" : ", recording to " + c.record_dir);
  const Status s = RunFlight(o);
  if (!s.ok()) return Fail(s);
  return 0;
}

}  // namespace
}  // namespace touchdown

int main(int argc, char** argv) {
  touchdown::InitLogging(&argc, argv);
  try {
    return touchdown::Main(argc, argv);
  } catch (const std::exception& e) {
    LOG(ERROR) << "touchdownd: " << e.what();
    return 1;
  }
}
