#pragma once
// `touchdown planner`, `touchdown flightsim`, `touchdown pty-bridge` (issue 7),
// and the planner/link config sections they share with touchdownd.

#include <string>

#include "daemon/config_node.h"
#include "daemon/planner_stage.h"

namespace touchdown {

// Reads the `planner:` and `link:` sections of a config (keys in README
// "Planner and link config"); other top-level sections are left alone.
void ReadPlannerStageConfig(ConfigNode& root, PlannerStageOptions* o);
StatusOr<PlannerStageOptions> LoadPlannerStageConfig(const std::string& path);

int PlannerCommand(int argc, char** argv);
int FlightSimCommand(int argc, char** argv);
int PtyBridgeCommand(int argc, char** argv);

}  // namespace touchdown
