#pragma once
// `touchdown planner`, `touchdown flightsim`, `touchdown pty-bridge` (issue 7).

#include <string>

namespace touchdown {

int PlannerCommand(int argc, char** argv);
int FlightSimCommand(int argc, char** argv);
int PtyBridgeCommand(int argc, char** argv);

}  // namespace touchdown
