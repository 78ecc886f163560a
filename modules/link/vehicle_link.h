#pragma once
// The vehicle link as the planner stage and the flight-computer simulator
// see it: messages in the seed protocol's terms (DESIGN §10: STATE,
// HEARTBEAT, OPERATOR in; WAYPOINT, HEARTBEAT out), whatever the wire
// speaks. Two implementations: SerialLink (the seed's RS-232 protocol) and
// mavlink::VehicleAdapter (MAVLink 2 to a PX4 or ArduPilot autopilot, issue
// 24), chosen by `link.protocol`. One thread uses a link.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "modules/common/status.h"
#include "modules/common/vehicle_state.h"
#include "modules/link/protocol.h"

namespace touchdown::link {

class VehicleLink {
 public:
  virtual ~VehicleLink() = default;
  // Opens the transport now; a missing device or port is retried by Poll.
  virtual Status Open() = 0;
  // Reads for up to `timeout_s`; every valid message that arrived.
  virtual std::vector<Message> Poll(double timeout_s) = 0;
  virtual Status Send(const Message& m) = 0;
  // The wire decoder's counters in the seed protocol's classes (a MAVLink
  // adapter maps its own onto them: signature refusals count as bad_value).
  virtual Decoder::Counters decoder_counters() const = 0;
  virtual bool is_open() const = 0;
  virtual uint64_t opens() const = 0;  // successful opens so far (reconnects = opens - 1)
  // Notable link events (the autopilot heard, a mode engaged or left, a
  // command refused) as log lines, on the polling thread.
  virtual void SetLogger(std::function<void(const std::string&)> log) { (void)log; }
  // IMU samples that arrived since the last call, on the STATE's clock (a
  // MAVLink adapter: HIGHRES_IMU; the seed's protocol has none), in time
  // order, on the polling thread.
  virtual std::vector<ImuSample> TakeImu() { return {}; }
};

}  // namespace touchdown::link
