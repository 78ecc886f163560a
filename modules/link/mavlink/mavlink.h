#pragma once
// MAVLink 2 codec (issue 24), written from the public protocol specification
// (mavlink.io: serialization, packet signing; common.xml for the messages).
// No generated headers: the messages the companion uses are declared here,
// each with its fields in wire order, and serialised by one field list per
// message (mavlink.cc).
//
// Frame (MAVLink 2):
//   0xFD | len | incompat | compat | seq | sysid | compid | msgid u24 LE |
//   payload[len] | CRC-16/MCRF4XX u16 LE | [signature: link id, 48-bit
//   timestamp (10 us since 2015-01-01 UTC), first 6 bytes of SHA-256]
// The CRC covers len..payload and then the message's CRC_EXTRA byte; the
// payload's trailing zeros are truncated (the first byte always stays).
// MAVLink 1 frames (0xFE | len | seq | sysid | compid | msgid u8 | payload |
// CRC) are decoded too; the encoder writes them only when asked.

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace touchdown::link::mavlink {

// CRC-16/MCRF4XX (the X.25 CRC MAVLink calls crc_accumulate): poly 0x1021
// reflected (0x8408), init 0xFFFF, no xor-out.
uint16_t CrcMcrf4xx(const uint8_t* data, size_t n, uint16_t crc = 0xFFFF);

// A message the link can check: its CRC_EXTRA and payload lengths (without
// and with the extension fields). Messages the companion does not use but
// autopilots stream (VFR_HUD, BATTERY_STATUS, ...) are listed too, so that
// their frames are verified and skipped whole instead of resynchronised through.
struct MessageInfo {
  uint32_t id;
  const char* name;
  uint8_t crc_extra;
  uint8_t min_length, max_length;
  bool decoded;  // a typed message below
};
const MessageInfo* FindMessage(uint32_t id);
const std::vector<MessageInfo>& KnownMessages();

// Enumerations (values from common.xml / minimal.xml) the companion uses.
enum : uint8_t {
  kMavTypeQuadrotor = 2, kMavTypeHelicopter = 4, kMavTypeGcs = 6, kMavTypeOnboardController = 18,
  kMavAutopilotGeneric = 0, kMavAutopilotArdupilotmega = 3, kMavAutopilotInvalid = 8, kMavAutopilotPx4 = 12,
  kMavStateStandby = 3, kMavStateActive = 4, kMavStateCritical = 5,
  kMavFrameGlobal = 0, kMavFrameLocalNed = 1, kMavFrameGlobalRelativeAlt = 3, kMavFrameGlobalInt = 5,
  kMavFrameGlobalRelativeAltInt = 6, kMavFrameGlobalTerrainAltInt = 11,
  kMavLandedStateUndefined = 0, kMavLandedStateOnGround = 1, kMavLandedStateInAir = 2, kMavLandedStateTakeoff = 3,
  kMavLandedStateLanding = 4,
  kMavResultAccepted = 0, kMavResultTemporarilyRejected = 1, kMavResultDenied = 2, kMavResultUnsupported = 3,
  kMavResultFailed = 4, kMavResultInProgress = 5,
  kMavSeverityEmergency = 0, kMavSeverityAlert = 1, kMavSeverityCritical = 2, kMavSeverityError = 3,
  kMavSeverityWarning = 4, kMavSeverityNotice = 5, kMavSeverityInfo = 6, kMavSeverityDebug = 7,
  kLandingTargetTypeVisionOther = 3,
  kMavCompIdAutopilot1 = 1, kMavCompIdOnboardComputer = 191,
};
enum : uint8_t { kModeFlagCustomModeEnabled = 1, kModeFlagGuidedEnabled = 8, kModeFlagSafetyArmed = 128 };
enum : uint16_t {
  kMavCmdNavLoiterUnlim = 17, kMavCmdNavLand = 21, kMavCmdDoSetMode = 176,
};

// Incoming.
struct Heartbeat {  // 0
  uint32_t custom_mode = 0;
  uint8_t type = 0, autopilot = 0, base_mode = 0, system_status = 0, mavlink_version = 3;
};
struct SysStatus {  // 1
  uint32_t onboard_control_sensors_present = 0, onboard_control_sensors_enabled = 0, onboard_control_sensors_health = 0;
  uint16_t load = 0, voltage_battery = 0;
  int16_t current_battery = 0;
  uint16_t drop_rate_comm = 0, errors_comm = 0, errors_count1 = 0, errors_count2 = 0, errors_count3 = 0,
           errors_count4 = 0;
  int8_t battery_remaining = 0;
  uint32_t onboard_control_sensors_present_extended = 0, onboard_control_sensors_enabled_extended = 0,
           onboard_control_sensors_health_extended = 0;
};
struct Attitude {  // 30
  uint32_t time_boot_ms = 0;
  float roll = 0, pitch = 0, yaw = 0, rollspeed = 0, pitchspeed = 0, yawspeed = 0;  // [rad], [rad/s]
};
struct AttitudeQuaternion {  // 31
  uint32_t time_boot_ms = 0;
  float q1 = 1, q2 = 0, q3 = 0, q4 = 0;  // w, x, y, z (body FRD w.r.t. NED)
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;
  std::array<float, 4> repr_offset_q = {0, 0, 0, 0};
};
struct LocalPositionNed {  // 32
  uint32_t time_boot_ms = 0;
  float x = 0, y = 0, z = 0, vx = 0, vy = 0, vz = 0;  // [m], [m/s]
};
struct GlobalPositionInt {  // 33
  uint32_t time_boot_ms = 0;
  int32_t lat = 0, lon = 0;            // [degE7]
  int32_t alt = 0, relative_alt = 0;   // [mm] (MSL, above home)
  int16_t vx = 0, vy = 0, vz = 0;      // [cm/s] NED
  uint16_t hdg = 0;                    // [cdeg], UINT16_MAX unknown
};
struct CommandAck {  // 77
  uint16_t command = 0;
  uint8_t result = 0, progress = 0;
  int32_t result_param2 = 0;
  uint8_t target_system = 0, target_component = 0;
};
struct HighresImu {  // 105
  uint64_t time_usec = 0;
  float xacc = 0, yacc = 0, zacc = 0, xgyro = 0, ygyro = 0, zgyro = 0, xmag = 0, ymag = 0, zmag = 0;
  float abs_pressure = 0, diff_pressure = 0, pressure_alt = 0, temperature = 0;
  uint16_t fields_updated = 0;
  uint8_t id = 0;
};
struct HomePosition {  // 242
  int32_t latitude = 0, longitude = 0, altitude = 0;  // [degE7], [mm]
  float x = 0, y = 0, z = 0;
  std::array<float, 4> q = {1, 0, 0, 0};
  float approach_x = 0, approach_y = 0, approach_z = 0;
  uint64_t time_usec = 0;
};
struct ExtendedSysState {  // 245
  uint8_t vtol_state = 0, landed_state = 0;
};

// Outgoing.
struct SetPositionTargetLocalNed {  // 84
  uint32_t time_boot_ms = 0;
  float x = 0, y = 0, z = 0, vx = 0, vy = 0, vz = 0, afx = 0, afy = 0, afz = 0, yaw = 0, yaw_rate = 0;
  uint16_t type_mask = 0;
  uint8_t target_system = 0, target_component = 0, coordinate_frame = kMavFrameLocalNed;
};
struct SetPositionTargetGlobalInt {  // 86
  uint32_t time_boot_ms = 0;
  int32_t lat_int = 0, lon_int = 0;  // [degE7]
  float alt = 0;                     // [m] in coordinate_frame's datum
  float vx = 0, vy = 0, vz = 0, afx = 0, afy = 0, afz = 0, yaw = 0, yaw_rate = 0;
  uint16_t type_mask = 0;
  uint8_t target_system = 0, target_component = 0, coordinate_frame = kMavFrameGlobalInt;
};
struct CommandLong {  // 76
  float param1 = 0, param2 = 0, param3 = 0, param4 = 0, param5 = 0, param6 = 0, param7 = 0;
  uint16_t command = 0;
  uint8_t target_system = 0, target_component = 0, confirmation = 0;
};
struct LandingTarget {  // 149
  uint64_t time_usec = 0;
  float angle_x = 0, angle_y = 0, distance = 0, size_x = 0, size_y = 0;
  uint8_t target_num = 0, frame = kMavFrameLocalNed;
  float x = 0, y = 0, z = 0;
  std::array<float, 4> q = {1, 0, 0, 0};
  uint8_t type = kLandingTargetTypeVisionOther, position_valid = 0;
};
struct StatusText {  // 253
  uint8_t severity = kMavSeverityInfo;
  std::string text;  // at most 50 bytes on the wire (longer is cut)
  uint16_t id = 0;
  uint8_t chunk_seq = 0;
};

using Message = std::variant<Heartbeat, SysStatus, Attitude, AttitudeQuaternion, LocalPositionNed, GlobalPositionInt,
                             CommandAck, HighresImu, HomePosition, ExtendedSysState, SetPositionTargetLocalNed,
                             SetPositionTargetGlobalInt, CommandLong, LandingTarget, StatusText>;
uint32_t MessageId(const Message& m);
const char* MessageName(const Message& m);

// The payload of one message, untruncated (its max_length), and its inverse
// (the payload zero-extended to max_length first, as a truncated frame's is).
std::vector<uint8_t> EncodePayload(const Message& m);
std::optional<Message> DecodePayload(uint32_t id, const uint8_t* payload, size_t n);
// Range checks on a decoded message (finite floats, latitudes within +-90 deg,
// unit quaternions, ...): a frame with a good CRC and nonsense in it is refused.
bool Valid(const Message& m);

// Every field of a message by its common.xml name, in wire order: for
// logs, tools and the interop test (the codec itself does not go through it).
class FieldVisitor {
 public:
  virtual ~FieldVisitor() = default;
  virtual void Field(const char* name, uint8_t& v) = 0;
  virtual void Field(const char* name, int8_t& v) = 0;
  virtual void Field(const char* name, uint16_t& v) = 0;
  virtual void Field(const char* name, int16_t& v) = 0;
  virtual void Field(const char* name, uint32_t& v) = 0;
  virtual void Field(const char* name, int32_t& v) = 0;
  virtual void Field(const char* name, uint64_t& v) = 0;
  virtual void Field(const char* name, float& v) = 0;
  virtual void Field(const char* name, std::array<float, 4>& v) = 0;
  virtual void Field(const char* name, std::string& v, size_t width) = 0;
};
void VisitFields(Message& m, FieldVisitor& v);
// {"name": value, ...}; floats with 9 significant digits (exact), NaN as null.
std::string ToJson(const Message& m);

// The signing secret: 32 bytes (Mission Planner and node-mavlink derive it
// as SHA-256 of a passphrase; KeyFromPassphrase does the same).
using SecretKey = std::array<uint8_t, 32>;
SecretKey KeyFromPassphrase(const std::string& passphrase);
// Parses 64 hex digits; nullopt when it is not exactly that.
std::optional<SecretKey> KeyFromHex(const std::string& hex);
// 10 us ticks since 2015-01-01 00:00:00 UTC, from Unix seconds.
uint64_t SigningTimestamp(double unix_s);

class Encoder {
 public:
  Encoder(uint8_t system_id, uint8_t component_id) : system_id_(system_id), component_id_(component_id) {}
  // Sign every MAVLink 2 frame from now on. Each frame's timestamp is the
  // larger of unix_s's and the last one's plus one, as the spec requires.
  void EnableSigning(const SecretKey& key, uint8_t link_id) {
    key_ = key;
    link_id_ = link_id;
  }
  // One whole frame; the sequence number advances. version 1 writes a
  // MAVLink 1 frame (only for ids < 256; extensions dropped, never signed).
  std::vector<uint8_t> Encode(const Message& m, double unix_s = 0, int version = 2);
  uint8_t next_sequence() const { return seq_; }
  void set_next_sequence(uint8_t s) { seq_ = s; }

 private:
  uint8_t system_id_, component_id_, seq_ = 0;
  std::optional<SecretKey> key_;
  uint8_t link_id_ = 0;
  uint64_t last_timestamp_ = 0;
};

struct Packet {
  int version = 2;
  uint8_t seq = 0, system_id = 0, component_id = 0;
  uint32_t message_id = 0;
  bool is_signed = false;  // verified, when true
  uint8_t link_id = 0;
  uint64_t timestamp = 0;  // the signature's, when signed
  Message message;
};

struct DecoderOptions {
  std::optional<SecretKey> key;  // with a key, signatures are verified
  // With a key, unsigned frames are refused unless this is set (the
  // autopilots' default when signing is on). Without a key every signed frame
  // is refused: it cannot be checked.
  bool accept_unsigned = false;
};

// Streaming decoder, the same contract as the seed protocol's: feed bytes as
// they arrive, take packets out; garbage is skipped and counted, a frame with
// a bad CRC or a value out of range is refused, counted and never returned.
class Decoder {
 public:
  struct Counters {
    uint64_t bytes = 0, frames_ok = 0;
    uint64_t garbage_bytes = 0;   // skipped while resynchronising
    uint64_t v1_frames = 0;       // of frames_ok
    uint64_t ignored = 0;         // good frames of messages known but not decoded (VFR_HUD, ...)
    uint64_t unknown_id = 0;      // frame starts with an id the link cannot check: resynchronised past
    uint64_t bad_length = 0;      // longer than the message's payload
    uint64_t bad_crc = 0;
    uint64_t bad_incompat = 0;    // incompat flags other than signing: must not be parsed
    uint64_t bad_value = 0;
    uint64_t signed_ok = 0;       // of frames_ok
    uint64_t signed_no_key = 0;   // refused: signed, and no key to check it
    uint64_t bad_signature = 0;   // refused: the signature does not match the key
    uint64_t replayed = 0;        // refused: a signed timestamp not newer than its stream's last
    uint64_t unsigned_refused = 0;
    uint64_t sequence_gaps = 0, frames_lost = 0;  // per (system, component) sequence numbers
  };
  explicit Decoder(DecoderOptions options = {}) : options_(std::move(options)) {}
  void Feed(const uint8_t* data, size_t n);
  std::optional<Packet> Next();
  void Reset() {
    buf_.clear();
    pos_ = 0;
  }
  const Counters& counters() const { return counters_; }
  size_t buffered() const { return buf_.size() - pos_; }

 private:
  void CountSequence(uint8_t system, uint8_t component, uint8_t seq);
  DecoderOptions options_;
  std::vector<uint8_t> buf_;
  size_t pos_ = 0;
  Counters counters_;
  std::map<uint16_t, uint8_t> last_seq_;                 // (system << 8 | component) -> seq
  std::map<uint32_t, uint64_t> last_signed_timestamp_;   // (link << 16 | system << 8 | component)
};

}  // namespace touchdown::link::mavlink
