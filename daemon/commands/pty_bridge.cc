#include "daemon/commands/commands.h"

#include <atomic>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <thread>

#include <glog/logging.h>

#include "daemon/commands/cli_args.h"
#include "daemon/commands/stop_signals.h"
#include "daemon/options/planner_config.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"

namespace touchdown {

int PtyBridgeCommand(int argc, char** argv) {
  Args args(argc, argv, 2, {});
  if (!args.error().empty()) return UsageError(args.error());
  if (args.positional().size() != 2) return UsageError("pty-bridge needs two paths: PATH_A PATH_B");
  StopSignals signals("pty-bridge");  // before the bridge's threads start
  link::PtyBridge bridge(args.positional()[0], args.positional()[1]);
  if (const Status s = bridge.Start(); !s.ok()) return Fail(s);
  LOG(INFO) << "pty-bridge: " << args.positional()[0] << " <-> " << args.positional()[1] << " (Ctrl-C stops)";
  while (!signals.flag()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  bridge.Stop();
  LOG(INFO) << "pty-bridge: forwarded " << bridge.bytes_forwarded() << " bytes, dropped " << bridge.bytes_dropped();
  return 0;
}

}  // namespace touchdown
