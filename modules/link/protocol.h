#pragma once
// Vehicle link protocol (DESIGN §10, issue 7 — exact; other implementations
// talk to it). Frame:
//   0x55 0xAA | id u8 | length u16 LE | payload | CRC-16/CCITT-FALSE u16 LE
// with the CRC (poly 0x1021, init 0xFFFF, no reflection, no xor-out) over
// id, length and payload. Payloads are packed little-endian.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <variant>
#include <vector>

#include "modules/common/geodesy.h"

namespace touchdown::link {

uint16_t Crc16CcittFalse(const uint8_t* data, size_t n);

enum class MsgId : uint8_t { kWaypoint = 0x01, kState = 0x02, kHeartbeat = 0x03, kOperator = 0x04 };
enum class FlightMode : uint16_t { kAbort = 0, kBoxSearch = 1, kSpiralSearch = 2, kLanding = 3, kHold = 4 };
enum class OperatorCommand : uint8_t { kApproveLanding = 1, kRejectSite = 2, kAbort = 3, kResumeSearch = 4 };

constexpr size_t kWaypointPayload = 100, kStatePayload = 70, kHeartbeatPayload = 10, kOperatorPayload = 5;

struct GeoPoint {
  double lat_rad = 0, lon_rad = 0, height_m = 0;  // WGS84
};
// The wire carries radians, the rest of the system degrees.
inline GeoPoint ToGeoPoint(const Geodetic& g) { return {g.lat_deg * M_PI / 180, g.lon_deg * M_PI / 180, g.height_m}; }
inline Geodetic ToGeodetic(const GeoPoint& g) { return {g.lat_rad * 180 / M_PI, g.lon_rad * 180 / M_PI, g.height_m}; }

// 0x01, vision -> flight computer (the seed's MESSAGEBODY).
struct WaypointMsg {
  double gps_time = 0;
  GeoPoint past, current, next;
  float v_cruise1 = 0, v_cruise2 = 0, v_vert = 0;  // [m/s]
  float yaw_rate = 0;                              // [rad/s]
  FlightMode mode = FlightMode::kHold;
  // DataChecksum (sum of the preceding 98 payload bytes mod 65536) is computed on encode, checked on decode.
};

// A WAYPOINT in the local world frame (ENU metres): what the planner
// commands and the flight computer flies. The one conversion to and from the
// wire (waypoint.cc; GeographicLib through LocalFrame).
struct EnuWaypoint {
  Eigen::Vector3d past = Eigen::Vector3d::Zero(), current = Eigen::Vector3d::Zero(), next = Eigen::Vector3d::Zero();
  float v_cruise1 = 0, v_cruise2 = 0, v_vert = 0, yaw_rate = 0;
  FlightMode mode = FlightMode::kHold;
};
WaypointMsg ToWaypointMsg(const EnuWaypoint& w, const LocalFrame& frame, double gps_time);
EnuWaypoint FromWaypointMsg(const WaypointMsg& m, const LocalFrame& frame);

// 0x02, flight computer -> vision, 10 Hz.
struct StateMsg {
  double gps_time = 0, lat_rad = 0, lon_rad = 0, height_m = 0;
  float vel_n = 0, vel_e = 0, vel_d = 0;  // [m/s]
  float roll = 0, pitch = 0, yaw = 0;     // [rad] body FRD w.r.t. NED
  float p = 0, q = 0, r = 0;              // [rad/s]
  uint16_t status = 0;                    // bit 0 autopilot engaged, bit 1 GPS valid
};

// 0x03, both ways, 1 Hz.
struct HeartbeatMsg {
  double time = 0;
  uint8_t source = 0;  // 0 vision, 1 flight computer
  uint8_t health = 0;  // 0 ok
};

// 0x04, ground station -> vision (relayed).
struct OperatorMsg {
  OperatorCommand command = OperatorCommand::kAbort;
  uint32_t sequence = 0;
};

using Message = std::variant<WaypointMsg, StateMsg, HeartbeatMsg, OperatorMsg>;

// Whole frames, ready to write to the serial port.
std::vector<uint8_t> Encode(const Message& m);

// Streaming decoder: feed bytes as they arrive, take messages out. Garbage
// is skipped (resynchronising on 0x55 0xAA); frames with a wrong length for
// their id, a bad CRC, a wrong DataChecksum, or non-finite / out-of-range
// fields are rejected and counted, and never returned.
class Decoder {
 public:
  struct Counters {
    uint64_t bytes = 0, frames_ok = 0;
    uint64_t garbage_bytes = 0;  // skipped while resynchronising
    uint64_t unknown_id = 0, bad_length = 0, bad_crc = 0, bad_checksum = 0, bad_value = 0;
  };
  void Feed(const uint8_t* data, size_t n);
  std::optional<Message> Next();
  // Drops buffered bytes (a partial frame from before a reconnect); keeps the counters.
  void Reset() { buf_.clear(); pos_ = 0; }
  const Counters& counters() const { return counters_; }
  size_t buffered() const { return buf_.size() - pos_; }

 private:
  std::vector<uint8_t> buf_;
  size_t pos_ = 0;
  Counters counters_;
};

// Field checks shared by encoder callers and the decoder.
bool Valid(const WaypointMsg& m);
bool Valid(const StateMsg& m);
bool Valid(const HeartbeatMsg& m);
bool Valid(const OperatorMsg& m);

}  // namespace touchdown::link
