#include "modules/link/mavlink/mavlink.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <type_traits>

namespace touchdown::link::mavlink {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the MAVLink codec assumes a little-endian host");

// id, name, CRC_EXTRA, payload length without / with extensions, decoded.
// The numbers are the protocol's (common.xml, ardupilotmega.xml); the
// interop test checks each against node-mavlink's registry.
const std::vector<MessageInfo> kMessages = {
    {0, "HEARTBEAT", 50, 9, 9, true},
    {1, "SYS_STATUS", 124, 31, 43, true},
    {30, "ATTITUDE", 39, 28, 28, true},
    {31, "ATTITUDE_QUATERNION", 246, 32, 48, true},
    {32, "LOCAL_POSITION_NED", 185, 28, 28, true},
    {33, "GLOBAL_POSITION_INT", 104, 28, 28, true},
    {76, "COMMAND_LONG", 152, 33, 33, true},
    {77, "COMMAND_ACK", 143, 3, 10, true},
    {84, "SET_POSITION_TARGET_LOCAL_NED", 143, 53, 53, true},
    {86, "SET_POSITION_TARGET_GLOBAL_INT", 5, 53, 53, true},
    {105, "HIGHRES_IMU", 93, 62, 63, true},
    {149, "LANDING_TARGET", 200, 30, 60, true},
    {242, "HOME_POSITION", 104, 52, 60, true},
    {245, "EXTENDED_SYS_STATE", 130, 2, 2, true},
    {253, "STATUSTEXT", 83, 51, 54, true},
    // Streamed by PX4 / ArduPilot, checked and skipped.
    {2, "SYSTEM_TIME", 137, 12, 12, false},
    {4, "PING", 237, 14, 14, false},
    {22, "PARAM_VALUE", 220, 25, 25, false},
    {24, "GPS_RAW_INT", 24, 30, 52, false},
    {26, "SCALED_IMU", 170, 22, 24, false},
    {27, "RAW_IMU", 144, 26, 29, false},
    {29, "SCALED_PRESSURE", 115, 14, 16, false},
    {36, "SERVO_OUTPUT_RAW", 222, 21, 37, false},
    {42, "MISSION_CURRENT", 28, 2, 18, false},
    {46, "MISSION_ITEM_REACHED", 11, 2, 2, false},
    {47, "MISSION_ACK", 153, 3, 8, false},
    {62, "NAV_CONTROLLER_OUTPUT", 183, 26, 26, false},
    {65, "RC_CHANNELS", 118, 42, 42, false},
    {74, "VFR_HUD", 20, 20, 20, false},
    {83, "ATTITUDE_TARGET", 22, 37, 37, false},
    {85, "POSITION_TARGET_LOCAL_NED", 140, 51, 51, false},
    {87, "POSITION_TARGET_GLOBAL_INT", 150, 51, 51, false},
    {109, "RADIO_STATUS", 185, 9, 9, false},
    {111, "TIMESYNC", 34, 16, 18, false},
    {116, "SCALED_IMU2", 76, 22, 24, false},
    {125, "POWER_STATUS", 203, 6, 6, false},
    {136, "TERRAIN_REPORT", 1, 22, 22, false},
    {141, "ALTITUDE", 47, 32, 32, false},
    {147, "BATTERY_STATUS", 154, 36, 54, false},
    {150, "SENSOR_OFFSETS", 134, 42, 42, false},
    {152, "MEMINFO", 208, 4, 8, false},
    {163, "AHRS", 127, 28, 28, false},
    {168, "WIND", 1, 12, 12, false},
    {178, "AHRS2", 47, 24, 24, false},
    {193, "EKF_STATUS_REPORT", 71, 22, 26, false},
    {230, "ESTIMATOR_STATUS", 163, 42, 42, false},
    {241, "VIBRATION", 90, 32, 32, false},
    {244, "MESSAGE_INTERVAL", 95, 6, 6, false},
    {331, "ODOMETRY", 91, 230, 233, false},
    {340, "UTM_GLOBAL_POSITION", 99, 70, 70, false},
};

// One field list per message, in wire order (the base fields sorted by type
// size, largest first, then the extensions as declared). The same list
// writes and reads.
struct Writer {
  uint8_t* p;
  size_t n = 0;
  template <typename T>
  void operator()(const char*, const T& v) {
    static_assert(std::is_arithmetic_v<T>);
    std::memcpy(p + n, &v, sizeof(T));
    n += sizeof(T);
  }
  void operator()(const char* name, const std::array<float, 4>& a) {
    for (float f : a) (*this)(name, f);
  }
  void Chars(const char*, const std::string& s, size_t width) {
    std::memset(p + n, 0, width);
    std::memcpy(p + n, s.data(), std::min(width, s.size()));
    n += width;
  }
};
struct Reader {
  const uint8_t* p;
  size_t n = 0;
  template <typename T>
  void operator()(const char*, T& v) {
    static_assert(std::is_arithmetic_v<T>);
    std::memcpy(&v, p + n, sizeof(T));
    n += sizeof(T);
  }
  void operator()(const char* name, std::array<float, 4>& a) {
    for (float& f : a) (*this)(name, f);
  }
  void Chars(const char*, std::string& s, size_t width) {  // NUL-terminated unless it fills the width
    const char* c = reinterpret_cast<const char*>(p + n);
    s.assign(c, strnlen(c, width));
    n += width;
  }
};

template <typename V> void Fields(V& v, Heartbeat& m) {
  v("custom_mode", m.custom_mode); v("type", m.type); v("autopilot", m.autopilot); v("base_mode", m.base_mode);
  v("system_status", m.system_status); v("mavlink_version", m.mavlink_version);
}
template <typename V> void Fields(V& v, SysStatus& m) {
  v("onboard_control_sensors_present", m.onboard_control_sensors_present);
  v("onboard_control_sensors_enabled", m.onboard_control_sensors_enabled);
  v("onboard_control_sensors_health", m.onboard_control_sensors_health);
  v("load", m.load); v("voltage_battery", m.voltage_battery); v("current_battery", m.current_battery);
  v("drop_rate_comm", m.drop_rate_comm); v("errors_comm", m.errors_comm);
  v("errors_count1", m.errors_count1); v("errors_count2", m.errors_count2); v("errors_count3", m.errors_count3);
  v("errors_count4", m.errors_count4); v("battery_remaining", m.battery_remaining);
  v("onboard_control_sensors_present_extended", m.onboard_control_sensors_present_extended);
  v("onboard_control_sensors_enabled_extended", m.onboard_control_sensors_enabled_extended);
  v("onboard_control_sensors_health_extended", m.onboard_control_sensors_health_extended);
}
template <typename V> void Fields(V& v, Attitude& m) {
  v("time_boot_ms", m.time_boot_ms); v("roll", m.roll); v("pitch", m.pitch); v("yaw", m.yaw);
  v("rollspeed", m.rollspeed); v("pitchspeed", m.pitchspeed); v("yawspeed", m.yawspeed);
}
template <typename V> void Fields(V& v, AttitudeQuaternion& m) {
  v("time_boot_ms", m.time_boot_ms); v("q1", m.q1); v("q2", m.q2); v("q3", m.q3); v("q4", m.q4);
  v("rollspeed", m.rollspeed); v("pitchspeed", m.pitchspeed); v("yawspeed", m.yawspeed);
  v("repr_offset_q", m.repr_offset_q);
}
template <typename V> void Fields(V& v, LocalPositionNed& m) {
  v("time_boot_ms", m.time_boot_ms); v("x", m.x); v("y", m.y); v("z", m.z); v("vx", m.vx); v("vy", m.vy);
  v("vz", m.vz);
}
template <typename V> void Fields(V& v, GlobalPositionInt& m) {
  v("time_boot_ms", m.time_boot_ms); v("lat", m.lat); v("lon", m.lon); v("alt", m.alt);
  v("relative_alt", m.relative_alt); v("vx", m.vx); v("vy", m.vy); v("vz", m.vz); v("hdg", m.hdg);
}
template <typename V> void Fields(V& v, CommandAck& m) {
  v("command", m.command); v("result", m.result); v("progress", m.progress); v("result_param2", m.result_param2);
  v("target_system", m.target_system); v("target_component", m.target_component);
}
template <typename V> void Fields(V& v, HighresImu& m) {
  v("time_usec", m.time_usec); v("xacc", m.xacc); v("yacc", m.yacc); v("zacc", m.zacc); v("xgyro", m.xgyro);
  v("ygyro", m.ygyro); v("zgyro", m.zgyro); v("xmag", m.xmag); v("ymag", m.ymag);
  v("zmag", m.zmag); v("abs_pressure", m.abs_pressure); v("diff_pressure", m.diff_pressure);
  v("pressure_alt", m.pressure_alt); v("temperature", m.temperature); v("fields_updated", m.fields_updated);
  v("id", m.id);
}
template <typename V> void Fields(V& v, HomePosition& m) {
  v("latitude", m.latitude); v("longitude", m.longitude); v("altitude", m.altitude); v("x", m.x); v("y", m.y);
  v("z", m.z); v("q", m.q); v("approach_x", m.approach_x);
  v("approach_y", m.approach_y); v("approach_z", m.approach_z); v("time_usec", m.time_usec);
}
template <typename V> void Fields(V& v, ExtendedSysState& m) {
  v("vtol_state", m.vtol_state); v("landed_state", m.landed_state);
}
template <typename V> void Fields(V& v, SetPositionTargetLocalNed& m) {
  v("time_boot_ms", m.time_boot_ms); v("x", m.x); v("y", m.y); v("z", m.z); v("vx", m.vx); v("vy", m.vy);
  v("vz", m.vz); v("afx", m.afx); v("afy", m.afy); v("afz", m.afz);
  v("yaw", m.yaw); v("yaw_rate", m.yaw_rate); v("type_mask", m.type_mask); v("target_system", m.target_system);
  v("target_component", m.target_component); v("coordinate_frame", m.coordinate_frame);
}
template <typename V> void Fields(V& v, SetPositionTargetGlobalInt& m) {
  v("time_boot_ms", m.time_boot_ms); v("lat_int", m.lat_int); v("lon_int", m.lon_int); v("alt", m.alt);
  v("vx", m.vx); v("vy", m.vy); v("vz", m.vz); v("afx", m.afx); v("afy", m.afy);
  v("afz", m.afz); v("yaw", m.yaw); v("yaw_rate", m.yaw_rate); v("type_mask", m.type_mask);
  v("target_system", m.target_system); v("target_component", m.target_component);
  v("coordinate_frame", m.coordinate_frame);
}
template <typename V> void Fields(V& v, CommandLong& m) {
  v("param1", m.param1); v("param2", m.param2); v("param3", m.param3); v("param4", m.param4); v("param5", m.param5);
  v("param6", m.param6); v("param7", m.param7); v("command", m.command);
  v("target_system", m.target_system); v("target_component", m.target_component); v("confirmation", m.confirmation);
}
template <typename V> void Fields(V& v, LandingTarget& m) {
  v("time_usec", m.time_usec); v("angle_x", m.angle_x); v("angle_y", m.angle_y); v("distance", m.distance);
  v("size_x", m.size_x); v("size_y", m.size_y); v("target_num", m.target_num);
  v("frame", m.frame); v("x", m.x); v("y", m.y); v("z", m.z); v("q", m.q); v("type", m.type);
  v("position_valid", m.position_valid);
}
template <typename V> void Fields(V& v, StatusText& m) {
  v("severity", m.severity); v.Chars("text", m.text, 50); v("id", m.id); v("chunk_seq", m.chunk_seq);
}

constexpr uint32_t kIds[] = {0, 1, 30, 31, 32, 33, 77, 105, 242, 245, 84, 86, 76, 149, 253};  // Message's order
static_assert(std::size(kIds) == std::variant_size_v<Message>);

template <size_t I = 0>
std::optional<Message> DecodeAs(uint32_t id, const uint8_t* p) {
  if constexpr (I == std::variant_size_v<Message>) {
    return std::nullopt;
  } else {
    if (kIds[I] != id) return DecodeAs<I + 1>(id, p);
    std::variant_alternative_t<I, Message> m;
    Reader r{p};
    Fields(r, m);
    return Message(std::move(m));
  }
}

struct Virtual {  // the field lists through the public FieldVisitor
  FieldVisitor& v;
  template <typename T>
  void operator()(const char* name, T& x) {
    v.Field(name, x);
  }
  void Chars(const char* name, std::string& s, size_t width) { v.Field(name, s, width); }
};

class JsonWriter : public FieldVisitor {
 public:
  void Field(const char* n, uint8_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, int8_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, uint16_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, int16_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, uint32_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, int32_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, uint64_t& v) override { Number(n, std::to_string(v)); }
  void Field(const char* n, float& v) override { Number(n, Float(v)); }
  void Field(const char* n, std::array<float, 4>& v) override {
    Number(n, "[" + Float(v[0]) + "," + Float(v[1]) + "," + Float(v[2]) + "," + Float(v[3]) + "]");
  }
  void Field(const char* n, std::string& v, size_t) override {
    std::string q = "\"";
    for (unsigned char c : v) {
      if (c == '"' || c == '\\') {
        q += '\\';
        q += static_cast<char>(c);
      } else if (c < 0x20 || c >= 0x7F) {
        char b[8];
        std::snprintf(b, sizeof b, "\\u%04x", c);
        q += b;
      } else {
        q += static_cast<char>(c);
      }
    }
    Number(n, q + "\"");
  }
  std::string text() const { return out_ + "}"; }

 private:
  static std::string Float(float v) {
    if (!std::isfinite(v)) return "null";
    char b[32];
    std::snprintf(b, sizeof b, "%.9g", static_cast<double>(v));
    return b;
  }
  void Number(const char* n, const std::string& v) {
    out_ += out_.size() > 1 ? ",\"" : "\"";
    out_ += n;
    out_ += "\":" + v;
  }
  std::string out_ = "{";
};

bool Finite(std::initializer_list<float> v) {
  return std::all_of(v.begin(), v.end(), [](float f) { return std::isfinite(f); });
}
bool LatLonOk(int32_t lat, int32_t lon) { return std::abs(int64_t{lat}) <= 900000000 && std::abs(int64_t{lon}) <= 1800000000; }

bool Check(const Attitude& m) {
  return Finite({m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed}) && std::abs(m.roll) <= 3.1416f &&
         std::abs(m.pitch) <= 1.5708f && std::abs(m.yaw) <= 6.2832f;
}
bool Check(const AttitudeQuaternion& m) {
  const double n = std::sqrt(double{m.q1} * m.q1 + double{m.q2} * m.q2 + double{m.q3} * m.q3 + double{m.q4} * m.q4);
  return Finite({m.q1, m.q2, m.q3, m.q4, m.rollspeed, m.pitchspeed, m.yawspeed}) && std::abs(n - 1) < 0.01;
}
bool Check(const LocalPositionNed& m) {
  return Finite({m.x, m.y, m.z, m.vx, m.vy, m.vz}) && std::abs(m.x) < 1e7f && std::abs(m.y) < 1e7f &&
         std::abs(m.z) < 1e6f;
}
bool Check(const GlobalPositionInt& m) { return LatLonOk(m.lat, m.lon); }
bool Check(const HighresImu& m) { return Finite({m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro}); }
bool Check(const HomePosition& m) { return LatLonOk(m.latitude, m.longitude) && Finite({m.x, m.y, m.z}); }
bool Check(const ExtendedSysState& m) { return m.landed_state <= kMavLandedStateLanding; }
bool Check(const SetPositionTargetGlobalInt& m) { return LatLonOk(m.lat_int, m.lon_int); }
bool Check(const StatusText& m) { return m.severity <= kMavSeverityDebug; }
template <typename T>
bool Check(const T&) {  // no constraint beyond the types' (NaN means "unset" in command parameters)
  return true;
}

uint16_t Accumulate(uint16_t crc, uint8_t b) {
  uint8_t t = b ^ static_cast<uint8_t>(crc & 0xFF);
  t ^= static_cast<uint8_t>(t << 4);
  return static_cast<uint16_t>((crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4));
}

// The first 6 bytes of SHA-256(key | frame up to and including the signature's timestamp).
std::array<uint8_t, 6> Signature(const SecretKey& key, const uint8_t* frame, size_t n) {
  std::vector<uint8_t> in(key.begin(), key.end());
  in.insert(in.end(), frame, frame + n);
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(in.data(), in.size(), md, &len, EVP_sha256(), nullptr);
  std::array<uint8_t, 6> s;
  std::memcpy(s.data(), md, 6);
  return s;
}

}  // namespace

uint16_t CrcMcrf4xx(const uint8_t* data, size_t n, uint16_t crc) {
  for (size_t i = 0; i < n; ++i) crc = Accumulate(crc, data[i]);
  return crc;
}

const std::vector<MessageInfo>& KnownMessages() { return kMessages; }

const MessageInfo* FindMessage(uint32_t id) {
  for (const MessageInfo& m : kMessages)
    if (m.id == id) return &m;
  return nullptr;
}

uint32_t MessageId(const Message& m) { return kIds[m.index()]; }
const char* MessageName(const Message& m) { return FindMessage(MessageId(m))->name; }

std::vector<uint8_t> EncodePayload(const Message& m) {
  std::vector<uint8_t> out(FindMessage(MessageId(m))->max_length, 0);
  std::visit(
      [&](const auto& msg) {
        auto copy = msg;  // the field lists take references
        Writer w{out.data()};
        Fields(w, copy);
      },
      m);
  return out;
}

std::optional<Message> DecodePayload(uint32_t id, const uint8_t* payload, size_t n) {
  const MessageInfo* info = FindMessage(id);
  if (!info || !info->decoded || n > info->max_length) return std::nullopt;
  uint8_t full[256] = {};  // a truncated payload's missing tail is zeros
  std::memcpy(full, payload, n);
  return DecodeAs(id, full);
}

void VisitFields(Message& m, FieldVisitor& v) {
  std::visit(
      [&](auto& msg) {
        Virtual adapter{v};
        Fields(adapter, msg);
      },
      m);
}

std::string ToJson(const Message& m) {
  Message copy = m;
  JsonWriter w;
  VisitFields(copy, w);
  return w.text();
}

bool Valid(const Message& m) {
  return std::visit([](const auto& msg) { return Check(msg); }, m);
}

SecretKey KeyFromPassphrase(const std::string& passphrase) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(passphrase.data(), passphrase.size(), md, &len, EVP_sha256(), nullptr);
  SecretKey k;
  std::memcpy(k.data(), md, k.size());
  return k;
}

std::optional<SecretKey> KeyFromHex(const std::string& hex) {
  if (hex.size() != 64) return std::nullopt;
  SecretKey k;
  auto nibble = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (size_t i = 0; i < 32; ++i) {
    const int hi = nibble(hex[2 * i]), lo = nibble(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) return std::nullopt;
    k[i] = static_cast<uint8_t>(hi << 4 | lo);
  }
  return k;
}

uint64_t SigningTimestamp(double unix_s) {
  constexpr double k2015 = 1420070400.0;  // 2015-01-01T00:00:00Z
  return unix_s > k2015 ? static_cast<uint64_t>((unix_s - k2015) * 1e5) & 0xFFFFFFFFFFFFull : 0;
}

std::vector<uint8_t> Encoder::Encode(const Message& m, double unix_s, int version) {
  const MessageInfo& info = *FindMessage(MessageId(m));
  std::vector<uint8_t> payload = EncodePayload(m);
  std::vector<uint8_t> f;
  if (version == 1 && info.id < 256) {
    payload.resize(info.min_length);  // MAVLink 1 carries no extensions and no truncation
    f = {0xFE, static_cast<uint8_t>(payload.size()), seq_++, system_id_, component_id_, static_cast<uint8_t>(info.id)};
    f.insert(f.end(), payload.begin(), payload.end());
    uint16_t crc = Accumulate(CrcMcrf4xx(f.data() + 1, f.size() - 1), info.crc_extra);
    f.push_back(static_cast<uint8_t>(crc & 0xFF));
    f.push_back(static_cast<uint8_t>(crc >> 8));
    return f;
  }
  size_t len = payload.size();
  while (len > 1 && payload[len - 1] == 0) --len;  // truncation keeps the first byte
  const uint8_t incompat = key_ ? 0x01 : 0x00;
  f = {0xFD, static_cast<uint8_t>(len), incompat, 0, seq_++, system_id_, component_id_,
       static_cast<uint8_t>(info.id & 0xFF), static_cast<uint8_t>((info.id >> 8) & 0xFF),
       static_cast<uint8_t>((info.id >> 16) & 0xFF)};
  f.insert(f.end(), payload.begin(), payload.begin() + static_cast<std::ptrdiff_t>(len));
  const uint16_t crc = Accumulate(CrcMcrf4xx(f.data() + 1, f.size() - 1), info.crc_extra);
  f.push_back(static_cast<uint8_t>(crc & 0xFF));
  f.push_back(static_cast<uint8_t>(crc >> 8));
  if (key_) {
    const uint64_t ts = std::max(SigningTimestamp(unix_s), last_timestamp_ + 1);
    last_timestamp_ = ts;
    f.push_back(link_id_);
    for (int i = 0; i < 6; ++i) f.push_back(static_cast<uint8_t>((ts >> (8 * i)) & 0xFF));
    const auto s = Signature(*key_, f.data(), f.size());
    f.insert(f.end(), s.begin(), s.end());
  }
  return f;
}

void Decoder::Feed(const uint8_t* data, size_t n) {
  if (pos_ > 4096 && pos_ * 2 > buf_.size()) {  // compact
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(pos_));
    pos_ = 0;
  }
  buf_.insert(buf_.end(), data, data + n);
  counters_.bytes += n;
}

void Decoder::CountSequence(uint8_t system, uint8_t component, uint8_t seq) {
  const uint16_t key = static_cast<uint16_t>(system << 8 | component);
  auto it = last_seq_.find(key);
  if (it != last_seq_.end()) {
    const uint8_t lost = static_cast<uint8_t>(seq - it->second - 1);
    if (lost != 0) {
      ++counters_.sequence_gaps;
      counters_.frames_lost += lost;
    }
    it->second = seq;
  } else {
    last_seq_.emplace(key, seq);
  }
}

std::optional<Packet> Decoder::Next() {
  for (;;) {
    while (pos_ < buf_.size() && buf_[pos_] != 0xFD && buf_[pos_] != 0xFE) {
      ++pos_;
      ++counters_.garbage_bytes;
    }
    if (pos_ >= buf_.size()) return std::nullopt;
    const bool v2 = buf_[pos_] == 0xFD;
    const size_t header = v2 ? 10 : 6;
    if (buf_.size() - pos_ < header) return std::nullopt;
    const uint8_t* f = buf_.data() + pos_;
    const size_t len = f[1];
    auto skip_start = [&](uint64_t& counter) {  // not a frame after all: resynchronise past its start byte
      ++counter;
      ++pos_;
      ++counters_.garbage_bytes;
    };
    const uint8_t incompat = v2 ? f[2] : 0;
    if (incompat & ~0x01) {
      skip_start(counters_.bad_incompat);
      continue;
    }
    const uint32_t id = v2 ? (f[7] | f[8] << 8 | f[9] << 16) : f[5];
    const MessageInfo* info = FindMessage(id);
    if (!info) {
      skip_start(counters_.unknown_id);
      continue;
    }
    if (len > info->max_length || (!v2 && len != info->min_length)) {  // MAVLink 1: the base fields, exactly
      skip_start(counters_.bad_length);
      continue;
    }
    const size_t sig = (incompat & 0x01) ? 13 : 0;
    const size_t total = header + len + 2 + sig;
    if (buf_.size() - pos_ < total) return std::nullopt;  // wait for the rest
    const uint16_t crc = Accumulate(CrcMcrf4xx(f + 1, header - 1 + len), info->crc_extra);
    if (crc != static_cast<uint16_t>(f[header + len] | f[header + len + 1] << 8)) {
      skip_start(counters_.bad_crc);
      continue;
    }
    // A whole, well-formed frame: consumed from here on, whatever is decided about it.
    Packet p;
    p.version = v2 ? 2 : 1;
    p.seq = f[v2 ? 4 : 2];
    p.system_id = f[v2 ? 5 : 3];
    p.component_id = f[v2 ? 6 : 4];
    p.message_id = id;
    const uint8_t* payload = f + header;
    const size_t at_sig = header + len + 2;
    pos_ += total;
    if (sig) {
      p.link_id = f[at_sig];
      for (int i = 0; i < 6; ++i) p.timestamp |= static_cast<uint64_t>(f[at_sig + 1 + i]) << (8 * i);
      if (!options_.key) {
        ++counters_.signed_no_key;
        continue;
      }
      const auto s = Signature(*options_.key, f, at_sig + 7);
      if (!std::equal(s.begin(), s.end(), f + at_sig + 7)) {
        ++counters_.bad_signature;
        continue;
      }
      const uint32_t stream = static_cast<uint32_t>(p.link_id) << 16 | p.system_id << 8 | p.component_id;
      uint64_t& last = last_signed_timestamp_[stream];
      if (p.timestamp <= last) {
        ++counters_.replayed;
        continue;
      }
      last = p.timestamp;
      p.is_signed = true;
    } else if (options_.key && !options_.accept_unsigned) {
      ++counters_.unsigned_refused;
      continue;
    }
    CountSequence(p.system_id, p.component_id, p.seq);
    if (!info->decoded) {
      ++counters_.ignored;
      continue;
    }
    std::optional<Message> m = DecodePayload(id, payload, len);
    if (!m || !Valid(*m)) {
      ++counters_.bad_value;
      continue;
    }
    p.message = std::move(*m);
    ++counters_.frames_ok;
    if (!v2) ++counters_.v1_frames;
    if (p.is_signed) ++counters_.signed_ok;
    return p;
  }
}

}  // namespace touchdown::link::mavlink
