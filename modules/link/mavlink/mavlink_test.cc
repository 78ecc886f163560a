#include "modules/link/mavlink/mavlink.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

namespace touchdown::link::mavlink {
namespace {

using Bytes = std::vector<uint8_t>;

Bytes FromHex(const std::string& h) {
  Bytes b;
  for (size_t i = 0; i + 1 < h.size(); i += 2) b.push_back(static_cast<uint8_t>(std::stoi(h.substr(i, 2), nullptr, 16)));
  return b;
}
std::string ToHex(const Bytes& b) {
  std::string s;
  char t[3];
  for (uint8_t c : b) {
    std::snprintf(t, sizeof t, "%02x", c);
    s += t;
  }
  return s;
}

std::vector<Packet> DecodeAll(Decoder& d, const Bytes& b) {
  d.Feed(b.data(), b.size());
  std::vector<Packet> out;
  while (auto p = d.Next()) out.push_back(*p);
  return out;
}

// Frames captured from node-mavlink 2.3.0 (peer/peer.js encode touchdown).
const char* kHeartbeat = "fd090000000101000000d9b6010012192027031583";
const char* kAttitude = "fd1c00000201011e0000d9b601000000803e000000bf000030400000e03f000000c0000010408aba";
const char* kGlobalPosition = "fd1c0000050101210000d9b60100d87a3900c068fb03fc6cedffcb98ecff32ff31ff30ff35054999";
const char* kTruncatedAck = "fd0100000f01014d0000b03174";  // COMMAND_ACK 176, result 0: one payload byte
const char* kAttitudeV1 = "fe1c1501011ed9b601000000803e000000bf000030400000e03f000000c000001040f252";
const char* kSignedHeartbeat = "fd090100180101000000d9b601001219202703be8a07c4b118fb5d22c0fbe404b396";  // key "touchdown"

TEST(MavlinkCrc, CheckValue) {
  // CRC-16/MCRF4XX's catalogue check value.
  EXPECT_EQ(CrcMcrf4xx(reinterpret_cast<const uint8_t*>("123456789"), 9), 0x6F91);
}

TEST(MavlinkDecoder, FramesCapturedFromThePeer) {
  Decoder d;
  auto ps = DecodeAll(d, FromHex(std::string(kHeartbeat) + kAttitude + kGlobalPosition + kTruncatedAck + kAttitudeV1));
  ASSERT_EQ(ps.size(), 5u);
  const auto& hb = std::get<Heartbeat>(ps[0].message);
  EXPECT_EQ(hb.custom_mode, 112345u);
  EXPECT_EQ(hb.type, 18);
  EXPECT_EQ(hb.autopilot, 25);
  EXPECT_EQ(hb.base_mode, 32);
  EXPECT_EQ(hb.system_status, 39);
  EXPECT_EQ(hb.mavlink_version, 3);
  EXPECT_EQ(ps[0].system_id, 1);
  EXPECT_EQ(ps[0].component_id, 1);
  const auto& att = std::get<Attitude>(ps[1].message);
  EXPECT_EQ(att.roll, 0.25f);
  EXPECT_EQ(att.pitch, -0.5f);
  EXPECT_EQ(att.yaw, 2.75f);
  EXPECT_EQ(att.yawspeed, 2.25f);
  const auto& gp = std::get<GlobalPositionInt>(ps[2].message);
  EXPECT_EQ(gp.lat, 3767000);
  EXPECT_EQ(gp.lon, 66808000);
  EXPECT_EQ(gp.alt, -1217284);
  EXPECT_EQ(gp.vz, -208);
  EXPECT_EQ(gp.hdg, 1333);
  const auto& ack = std::get<CommandAck>(ps[3].message);
  EXPECT_EQ(ack.command, 176);
  EXPECT_EQ(ack.result, 0);
  EXPECT_EQ(ps[4].version, 1);
  EXPECT_EQ(std::get<Attitude>(ps[4].message).pitch, -0.5f);
  EXPECT_EQ(d.counters().frames_ok, 5u);
  EXPECT_EQ(d.counters().v1_frames, 1u);
  EXPECT_EQ(d.counters().garbage_bytes, 0u);
}

TEST(MavlinkEncoder, ReproducesThePeersBytes) {
  Encoder e(1, 1);
  Heartbeat hb{112345, 18, 25, 32, 39, 3};
  EXPECT_EQ(ToHex(e.Encode(hb)), kHeartbeat);
  e.set_next_sequence(15);
  CommandAck ack;
  ack.command = 176;
  EXPECT_EQ(ToHex(e.Encode(ack)), kTruncatedAck);
  e.set_next_sequence(21);
  Attitude att{112345, 0.25f, -0.5f, 2.75f, 1.75f, -2.0f, 2.25f};
  EXPECT_EQ(ToHex(e.Encode(att, 0, 1)), kAttitudeV1);
}

TEST(MavlinkEncoder, TruncationKeepsOneByteAndDecodesToZeros) {
  Encoder e(3, 191);
  const Bytes f = e.Encode(Heartbeat{0, 0, 0, 0, 0, 0});
  EXPECT_EQ(f[1], 1);  // all zero: the first byte stays
  SysStatus s;
  s.load = 500;
  s.battery_remaining = 0;  // the extensions and the tail are zero
  const Bytes g = e.Encode(s);
  EXPECT_EQ(g[1], 14);  // up to voltage_battery's low byte... load ends at 14
  Decoder d;
  auto ps = DecodeAll(d, f);
  auto qs = DecodeAll(d, g);
  ASSERT_EQ(ps.size(), 1u);
  ASSERT_EQ(qs.size(), 1u);
  EXPECT_EQ(std::get<SysStatus>(qs[0].message).load, 500);
  EXPECT_EQ(std::get<SysStatus>(qs[0].message).onboard_control_sensors_health_extended, 0u);
}

TEST(MavlinkSigning, PeerSignatureVerifiesWithTheKeyOnly) {
  const Bytes f = FromHex(kSignedHeartbeat);
  {
    Decoder d({KeyFromPassphrase("touchdown"), false});
    auto ps = DecodeAll(d, f);
    ASSERT_EQ(ps.size(), 1u);
    EXPECT_TRUE(ps[0].is_signed);
    EXPECT_EQ(ps[0].link_id, 7);
    EXPECT_EQ(d.counters().signed_ok, 1u);
    DecodeAll(d, f);  // the same frame again: a replay
    EXPECT_EQ(d.counters().replayed, 1u);
  }
  {
    Decoder d({KeyFromPassphrase("not the key"), false});
    EXPECT_TRUE(DecodeAll(d, f).empty());
    EXPECT_EQ(d.counters().bad_signature, 1u);
  }
  {
    Decoder d;  // no key: a signed frame cannot be checked
    EXPECT_TRUE(DecodeAll(d, f).empty());
    EXPECT_EQ(d.counters().signed_no_key, 1u);
  }
  {
    Decoder d({KeyFromPassphrase("touchdown"), false});  // with a key, unsigned frames are refused
    EXPECT_TRUE(DecodeAll(d, FromHex(kHeartbeat)).empty());
    EXPECT_EQ(d.counters().unsigned_refused, 1u);
    Decoder lenient({KeyFromPassphrase("touchdown"), true});
    EXPECT_EQ(DecodeAll(lenient, FromHex(kHeartbeat)).size(), 1u);
  }
}

TEST(MavlinkSigning, OwnSignedFramesAndTimestamps) {
  const SecretKey key = KeyFromPassphrase("secret");
  Encoder e(1, 191);
  e.EnableSigning(key, 2);
  const double t = 1798000000.0;
  const Bytes a = e.Encode(Heartbeat{}, t), b = e.Encode(Heartbeat{}, t);  // same clock: the timestamp still rises
  EXPECT_EQ(a.size(), 10u + 9u + 2u + 13u);
  EXPECT_EQ(a[2], 0x01);
  Decoder d({key, false});
  auto ps = DecodeAll(d, a);
  auto qs = DecodeAll(d, b);
  ASSERT_EQ(ps.size(), 1u);
  ASSERT_EQ(qs.size(), 1u);
  EXPECT_EQ(ps[0].timestamp, SigningTimestamp(t));
  EXPECT_EQ(qs[0].timestamp, SigningTimestamp(t) + 1);
  Bytes tampered = a;
  tampered[14] ^= 0x01;  // payload bit, CRC recomputed: only the signature can tell
  const MessageInfo* info = FindMessage(0);
  uint16_t crc = CrcMcrf4xx(tampered.data() + 1, 9 + 9);
  crc = CrcMcrf4xx(&info->crc_extra, 1, crc);
  tampered[19] = crc & 0xFF;
  tampered[20] = crc >> 8;
  Decoder d2({key, false});
  EXPECT_TRUE(DecodeAll(d2, tampered).empty());
  EXPECT_EQ(d2.counters().bad_signature, 1u);
  EXPECT_FALSE(KeyFromHex("12"));
  EXPECT_FALSE(KeyFromHex(std::string(63, 'a') + "g"));
  ASSERT_TRUE(KeyFromHex(std::string(64, 'A')));
  EXPECT_EQ((*KeyFromHex(std::string(64, 'A')))[31], 0xAA);
}

TEST(MavlinkDecoder, ResynchronisesAndCounts) {
  Encoder e(1, 1);
  Bytes stream = {0x00, 0xFD, 0x05};  // garbage with a false start
  const Bytes hb = e.Encode(Heartbeat{});
  stream.insert(stream.end(), hb.begin(), hb.end());
  Bytes bad = e.Encode(Attitude{});
  bad[12] ^= 0xFF;  // CRC no longer matches
  stream.insert(stream.end(), bad.begin(), bad.end());
  Bytes flags = e.Encode(Heartbeat{});
  flags[2] = 0x02;  // an incompat flag this link does not know
  stream.insert(stream.end(), flags.begin(), flags.end());
  Attitude nan_att;
  nan_att.roll = NAN;
  const Bytes nan_frame = e.Encode(nan_att);
  stream.insert(stream.end(), nan_frame.begin(), nan_frame.end());
  e.set_next_sequence(static_cast<uint8_t>(e.next_sequence() + 3));  // three frames lost
  const Bytes hb2 = e.Encode(Heartbeat{});
  stream.insert(stream.end(), hb2.begin(), hb2.end());
  Decoder d;
  // Byte by byte: partial frames wait for the rest.
  std::vector<Packet> ps;
  for (uint8_t c : stream) {
    d.Feed(&c, 1);
    while (auto p = d.Next()) ps.push_back(*p);
  }
  ASSERT_EQ(ps.size(), 2u);
  const auto& c = d.counters();
  EXPECT_EQ(c.bad_crc, 1u);
  EXPECT_GE(c.bad_incompat, 1u);  // the flagged frame, and the false start reads the real one's 0xFD as its flags
  EXPECT_EQ(c.bad_value, 1u);
  EXPECT_GE(c.garbage_bytes, 2u);
  EXPECT_EQ(c.frames_lost, 3u + 2u);  // the corrupt and the flagged frame's numbers too
  EXPECT_EQ(c.bytes, stream.size());
}

TEST(MavlinkDecoder, SkipsKnownButUnusedMessagesWhole) {
  // VFR_HUD (74, CRC_EXTRA 20, 20 bytes), hand-built: verified and skipped.
  Bytes f = {0xFD, 20, 0, 0, 9, 1, 1, 74, 0, 0};
  for (int i = 0; i < 20; ++i) f.push_back(0xFD);  // a payload full of start bytes
  uint16_t crc = CrcMcrf4xx(f.data() + 1, f.size() - 1);
  const uint8_t extra = 20;
  crc = CrcMcrf4xx(&extra, 1, crc);
  f.push_back(crc & 0xFF);
  f.push_back(crc >> 8);
  Decoder d;
  EXPECT_TRUE(DecodeAll(d, f).empty());
  EXPECT_EQ(d.counters().ignored, 1u);
  EXPECT_EQ(d.counters().garbage_bytes, 0u);
}

TEST(MavlinkDecoder, RandomBytesAndCorruptedFrames) {
  // The fuzzer's property in a unit test: 1 MB of noise with good frames
  // spliced in, and 3000 corrupted ones; every good frame comes out.
  std::mt19937 rng(24);
  Encoder e(1, 1);
  Bytes stream;
  size_t good = 0;
  for (int k = 0; k < 3000; ++k) {
    Bytes noise(300 + rng() % 40);
    for (auto& b : noise) b = static_cast<uint8_t>(rng());
    stream.insert(stream.end(), noise.begin(), noise.end());
    GlobalPositionInt g;
    g.lat = static_cast<int32_t>(rng() % 1000000);
    g.time_boot_ms = static_cast<uint32_t>(k);
    Bytes f = e.Encode(g);
    Bytes c = f;
    c[rng() % c.size()] ^= static_cast<uint8_t>(1 + rng() % 255);  // one corrupted byte
    stream.insert(stream.end(), c.begin(), c.end());
    stream.insert(stream.end(), f.begin(), f.end());
    ++good;
  }
  Decoder d;
  size_t got = 0;
  for (size_t at = 0; at < stream.size(); at += 4096) {
    d.Feed(stream.data() + at, std::min<size_t>(4096, stream.size() - at));
    while (auto p = d.Next())
      if (std::holds_alternative<GlobalPositionInt>(p->message)) ++got;
  }
  EXPECT_GE(stream.size(), 1000000u);
  // A corruption can leave a frame valid only by changing a value the CRC
  // covers... it cannot: the CRC catches every single-byte error.
  EXPECT_EQ(got, good);
}

TEST(MavlinkMessages, JsonNamesEveryField) {
  StatusText s;
  s.severity = kMavSeverityWarning;
  s.text = "a \"quoted\" text";
  EXPECT_EQ(ToJson(s), R"({"severity":4,"text":"a \"quoted\" text","id":0,"chunk_seq":0})");
  StatusText longer;
  longer.text = std::string(80, 'x');
  Decoder d;
  Encoder e(1, 1);
  auto ps = DecodeAll(d, e.Encode(longer));
  ASSERT_EQ(ps.size(), 1u);
  EXPECT_EQ(std::get<StatusText>(ps[0].message).text.size(), 50u);  // cut to the wire's 50
}

// ---- Interop with node-mavlink (peer/peer.js), installed by scripts/mavlink-peer.

std::string PeerModules() {
  if (const char* e = std::getenv("TOUCHDOWN_MAVLINK_PEER")) return e;
  return std::string(TOUCHDOWN_BINARY_DIR) + "/mavlink-peer/node_modules";
}

bool PeerAvailable(std::string* why) {
  if (!std::filesystem::is_directory(PeerModules() + "/node-mavlink")) {
    *why = "node-mavlink is not installed in " + PeerModules() + " (scripts/mavlink-peer BUILD_DIR installs it)";
    return false;
  }
  if (std::system("node --version > /dev/null 2>&1") != 0) {
    *why = "node is not on the PATH";
    return false;
  }
  return true;
}

#define REQUIRE_PEER()                                                                      \
  do {                                                                                      \
    std::string why;                                                                        \
    if (!PeerAvailable(&why)) {                                                             \
      if (std::getenv("TOUCHDOWN_REQUIRE_MAVLINK_PEER")) FAIL() << why;                     \
      GTEST_SKIP() << why;                                                                  \
    }                                                                                       \
  } while (0)

nlohmann::json RunPeer(const std::string& args, const std::string& input = "") {
  const auto dir = std::filesystem::temp_directory_path() / ("td_mavlink_peer_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto in = dir / "in.txt";
  std::ofstream(in) << input;
  const std::string cmd = "NODE_PATH='" + PeerModules() + "' node '" + TOUCHDOWN_SOURCE_DIR +
                          "/modules/link/mavlink/peer/peer.js' " + args + " < '" + in.string() + "'";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[65536];
  size_t n;
  while (p && (n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int rc = p ? pclose(p) : -1;
  std::filesystem::remove_all(dir);
  EXPECT_EQ(rc, 0) << cmd;
  return nlohmann::json::parse(out, nullptr, false);
}

// Every field the peer names equals ours (floats exactly: both sides carry float32).
void ExpectSameFields(const nlohmann::json& peer, const Message& ours, const std::string& what) {
  const nlohmann::json mine = nlohmann::json::parse(ToJson(ours));
  ASSERT_EQ(peer.size(), mine.size()) << what << ": peer " << peer.dump() << " ours " << mine.dump();
  for (auto it = peer.begin(); it != peer.end(); ++it) {
    ASSERT_TRUE(mine.contains(it.key())) << what << ": no field " << it.key();
    const auto& a = it.value();
    const auto& b = mine[it.key()];
    // Integers exactly; floats as float32 (ours print 9 digits, the peer's the exact double).
    auto same = [](const nlohmann::json& x, const nlohmann::json& y) {
      if (x.is_number_integer() && y.is_number_integer()) return x == y;
      return static_cast<float>(x.get<double>()) == static_cast<float>(y.get<double>());
    };
    if (a.is_number()) {
      EXPECT_TRUE(same(a, b)) << what << "." << it.key() << ": peer " << a << ", ours " << b;
    } else if (a.is_array()) {
      ASSERT_EQ(a.size(), b.size()) << what << "." << it.key();
      for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(same(a[i], b[i])) << what << "." << it.key() << "[" << i << "]";
    } else {
      EXPECT_EQ(a, b) << what << "." << it.key();
    }
  }
}

TEST(MavlinkInterop, MessageTableMatchesThePeers) {
  REQUIRE_PEER();
  std::string ids;
  for (const MessageInfo& m : KnownMessages()) {
    ids += ' ';
    ids += std::to_string(m.id);
  }
  const auto t = RunPeer("table" + ids);
  ASSERT_EQ(t.size(), KnownMessages().size());
  for (size_t i = 0; i < t.size(); ++i) {
    const MessageInfo& m = KnownMessages()[i];
    ASSERT_TRUE(t[i]["known"].get<bool>()) << m.name;
    EXPECT_EQ(t[i]["name"], m.name);
    EXPECT_EQ(t[i]["crc_extra"], m.crc_extra) << m.name;
    EXPECT_EQ(t[i]["min_length"], m.min_length) << m.name;
    EXPECT_EQ(t[i]["max_length"], m.max_length) << m.name;
  }
}

TEST(MavlinkInterop, PeerEncodesWeDecode) {
  REQUIRE_PEER();
  const auto cases = RunPeer("encode touchdown");
  ASSERT_TRUE(cases.is_array());
  ASSERT_GE(cases.size(), 25u);
  std::set<std::string> names;
  for (const auto& c : cases) {
    const std::string what = c["case"].get<std::string>() + " " + c["name"].get<std::string>();
    Decoder d({KeyFromPassphrase("touchdown"), true});
    auto ps = DecodeAll(d, FromHex(c["hex"]));
    ASSERT_EQ(ps.size(), 1u) << what << " " << c["hex"];
    EXPECT_EQ(ps[0].message_id, c["id"].get<uint32_t>()) << what;
    EXPECT_EQ(ps[0].seq, c["seq"].get<int>() & 0xFF) << what;
    EXPECT_EQ(ps[0].version, c["case"] == "v1" ? 1 : 2) << what;
    EXPECT_EQ(ps[0].is_signed, c["case"] == "signed") << what;
    ExpectSameFields(c["fields"], ps[0].message, what);
    // And our encoder writes the same bytes from the same message.
    // (node-mavlink truncates an all-zero payload to no bytes; the C
    // reference, and this encoder, keep the first byte: that frame differs.)
    const bool empty_payload = FromHex(c["hex"])[1] == 0;
    if (c["case"] != "signed" && !empty_payload) {
      Encoder e(1, 1);
      e.set_next_sequence(static_cast<uint8_t>(c["seq"].get<int>()));
      EXPECT_EQ(ToHex(e.Encode(ps[0].message, 0, ps[0].version)), c["hex"].get<std::string>()) << what;
    }
    names.insert(c["name"]);
    // The wrong key refuses the peer's signed frames.
    if (c["case"] == "signed") {
      Decoder wrong({KeyFromPassphrase("wrong"), true});
      EXPECT_TRUE(DecodeAll(wrong, FromHex(c["hex"])).empty());
      EXPECT_EQ(wrong.counters().bad_signature, 1u) << what;
    }
  }
  EXPECT_EQ(names.size(), std::variant_size_v<Message>);  // every message the link uses
}

// Distinct values in every field (ids by field index), within the ranges Valid checks.
class Filler : public FieldVisitor {
 public:
  void Field(const char*, uint8_t& v) override { v = static_cast<uint8_t>(3 + 5 * k_++ % 4); }
  void Field(const char*, int8_t& v) override { v = static_cast<int8_t>(-(++k_)); }
  void Field(const char*, uint16_t& v) override { v = static_cast<uint16_t>(2000 + 41 * ++k_); }
  void Field(const char*, int16_t& v) override { v = static_cast<int16_t>(-300 - ++k_); }
  void Field(const char*, uint32_t& v) override { v = 200000u + 777u * ++k_; }
  void Field(const char*, int32_t& v) override { v = -2000000 - 4321 * ++k_; }
  void Field(const char*, uint64_t& v) override { v = 4000000000000ull + ++k_; }
  void Field(const char*, float& v) override {
    ++k_;
    v = (k_ % 2 ? 0.125f : -0.125f) * static_cast<float>(k_);
  }
  void Field(const char*, std::array<float, 4>& v) override { v = {0.5f, -0.5f, 0.5f, -0.5f}; }
  void Field(const char*, std::string& v, size_t) override { v = "touchdown " + std::to_string(++k_); }

 private:
  int k_ = 0;
};

std::vector<Message> OwnMessages() {
  std::vector<Message> out;
  auto add = [&](Message m) {
    Filler f;
    VisitFields(m, f);
    std::visit(
        [](auto& x) {
          using T = std::decay_t<decltype(x)>;
          if constexpr (std::is_same_v<T, AttitudeQuaternion>) x.q1 = 0.5f, x.q2 = 0.5f, x.q3 = -0.5f, x.q4 = 0.5f;
          if constexpr (std::is_same_v<T, StatusText>) x.severity = kMavSeverityNotice;
          if constexpr (std::is_same_v<T, ExtendedSysState>) x.landed_state = kMavLandedStateLanding;
        },
        m);
    EXPECT_TRUE(Valid(m)) << MessageName(m);
    out.push_back(m);
  };
  add(Heartbeat{}); add(SysStatus{}); add(Attitude{}); add(AttitudeQuaternion{}); add(LocalPositionNed{});
  add(GlobalPositionInt{}); add(CommandAck{}); add(HighresImu{}); add(HomePosition{}); add(ExtendedSysState{});
  add(SetPositionTargetLocalNed{}); add(SetPositionTargetGlobalInt{}); add(CommandLong{}); add(LandingTarget{});
  add(StatusText{});
  // Truncated: trailing zeros.
  CommandAck ack;
  ack.command = kMavCmdNavLand;
  ack.result = kMavResultAccepted;
  out.push_back(ack);
  LandingTarget lt;
  lt.time_usec = 5;
  lt.angle_x = 0.01f;
  lt.q = {0, 0, 0, 0};
  lt.type = 0;
  lt.frame = 0;
  out.push_back(lt);
  out.push_back(Heartbeat{0, 0, 0, 0, 0, 0});
  return out;
}

TEST(MavlinkInterop, WeEncodePeerDecodes) {
  REQUIRE_PEER();
  const auto messages = OwnMessages();
  Encoder plain(42, kMavCompIdOnboardComputer), v1(42, kMavCompIdOnboardComputer), signer(42, kMavCompIdOnboardComputer);
  signer.EnableSigning(KeyFromPassphrase("touchdown"), 3);
  struct Sent {
    Message m;
    int version;
    bool is_signed;
    size_t payload_length;
  };
  std::vector<Sent> sent;
  std::string hex;
  double t = 1798000000.0;
  for (const Message& m : messages) {
    for (int mode = 0; mode < 3; ++mode) {
      if (mode == 1 && MessageId(m) > 255) continue;
      Encoder& e = mode == 0 ? plain : mode == 1 ? v1 : signer;
      const Bytes f = e.Encode(m, t += 0.01, mode == 1 ? 1 : 2);
      sent.push_back({m, mode == 1 ? 1 : 2, mode == 2, f[1]});
      hex += ToHex(f) + "\n";
    }
  }
  const auto r = RunPeer("decode touchdown", hex);
  EXPECT_EQ(r["crc_errors"], 0);
  const auto& ps = r["packets"];
  ASSERT_EQ(ps.size(), sent.size());
  for (size_t i = 0; i < sent.size(); ++i) {
    const std::string what = std::string(MessageName(sent[i].m)) + " v" + std::to_string(sent[i].version) +
                             (sent[i].is_signed ? " signed" : "");
    EXPECT_EQ(ps[i]["msgid"], MessageId(sent[i].m)) << what;
    EXPECT_EQ(ps[i]["version"], sent[i].version) << what;
    EXPECT_EQ(ps[i]["sysid"], 42);
    EXPECT_EQ(ps[i]["compid"], kMavCompIdOnboardComputer);
    EXPECT_EQ(ps[i]["payload_length"], sent[i].payload_length) << what;
    EXPECT_EQ(ps[i]["signed"], sent[i].is_signed) << what;
    if (sent[i].is_signed) {
      EXPECT_TRUE(ps[i]["signature_ok"].get<bool>()) << what;
      EXPECT_EQ(ps[i]["link_id"], 3);
    }
    Message expect = sent[i].m;
    if (sent[i].version == 1) {  // MAVLink 1 carries no extensions: the peer reads them as zeros
      const Bytes p = EncodePayload(expect);
      expect = *DecodePayload(MessageId(expect), p.data(), FindMessage(MessageId(expect))->min_length);
    }
    ExpectSameFields(ps[i]["fields"], expect, what);
  }
}

}  // namespace
}  // namespace touchdown::link::mavlink
