// `touchdown`: the offline tool (DESIGN §12). This file only dispatches; each
// subcommand is a file of its own here (commands.h). Exit status: 0 success,
// 1 failure (message on stderr), 2 bad command line.

#include <cstring>
#include <exception>
#include <iostream>
#include <string>

#include <glog/logging.h>

#include "daemon/commands/cli_args.h"
#include "daemon/commands/commands.h"

int main(int argc, char** argv) {
  touchdown::InitLogging(&argc, argv);
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    std::cout << touchdown::kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  // `touchdown CMD [SUB] ... --help` (or -h): that command's entries of the usage, exit 0.
  if (touchdown::WantsHelp(argc, argv, 2)) {
    std::string text;
    if (argc > 2 && argv[2][0] != '-') text = touchdown::UsageFor(cmd + " " + argv[2]);
    if (text.empty()) text = touchdown::UsageFor(cmd);
    if (text.empty()) return touchdown::UsageError("unknown command '" + cmd + "'");
    std::cout << "usage:\n" << text;
    return 0;
  }
  try {
    if (cmd == "render") return touchdown::RenderCommand(argc, argv);
    if (cmd == "contact-sheet") return touchdown::ContactSheetCommand(argc, argv);
    if (cmd == "eval") return touchdown::EvalCommand(argc, argv);
    if (cmd == "export") return touchdown::ExportCommand(argc, argv);
    if (cmd == "replay") return touchdown::ReplayCommand(argc, argv);
    if (cmd == "calib") return touchdown::CalibCommand(argc, argv);
    if (cmd == "render-calib") return touchdown::RenderCalibCommand(argc, argv);
    if (cmd == "detect") return touchdown::DetectCommand(argc, argv);
    if (cmd == "planner") return touchdown::PlannerCommand(argc, argv);
    if (cmd == "flightsim") return touchdown::FlightSimCommand(argc, argv);
    if (cmd == "pty-bridge") return touchdown::PtyBridgeCommand(argc, argv);
  } catch (const std::exception& e) {
    LOG(ERROR) << "touchdown: " << cmd << ": " << e.what();
    return 1;
  }
  return touchdown::UsageError("unknown command '" + cmd + "'");
}
