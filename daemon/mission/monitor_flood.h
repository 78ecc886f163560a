#pragma once
// The fault campaign's monitor flood (sim.faults kind monitor_flood): holds
// idle connections open against the daemon's own monitor while probing its
// status endpoint, as an operator's browser would, to see it stay answerable.

#include <future>

#include "daemon/mission/fault_campaign.h"

namespace touchdown {

// On its own thread: opens `connections` TCP connections to 127.0.0.1:port,
// each with half a request sent (then idle), and for `wall_s` seconds sends
// GET /api/status every 100 ms on a fresh connection, timing each answer
// (no answer within 2 s, or not a 200: a failure). Then closes everything.
std::future<FloodResult> StartMonitorFlood(int port, int connections, double wall_s);

}  // namespace touchdown
