#include "modules/link/protocol.h"

#include <cmath>
#include <cstring>
#include <random>

#include <gtest/gtest.h>

namespace touchdown::link {
namespace {

TEST(Crc16, StandardCheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(Crc16CcittFalse(reinterpret_cast<const uint8_t*>(s), 9), 0x29B1);
}

std::vector<uint8_t> WithCrc(std::vector<uint8_t> f) {
  const uint16_t crc = Crc16CcittFalse(f.data() + 2, f.size() - 2);
  f.push_back(crc & 0xFF);
  f.push_back(crc >> 8);
  return f;
}

TEST(Codec, GoldenBytesHeartbeatAndOperator) {
  HeartbeatMsg h;
  h.time = 1.5;  // 0x3FF8000000000000
  h.source = 1;
  h.health = 0;
  EXPECT_EQ(Encode(h), WithCrc({0x55, 0xAA, 0x03, 0x0A, 0x00, 0, 0, 0, 0, 0, 0, 0xF8, 0x3F, 0x01, 0x00}));
  OperatorMsg o;
  o.command = OperatorCommand::kApproveLanding;
  o.sequence = 0x01020304;
  EXPECT_EQ(Encode(o), WithCrc({0x55, 0xAA, 0x04, 0x05, 0x00, 0x01, 0x04, 0x03, 0x02, 0x01}));
}

WaypointMsg SampleWaypoint() {
  WaypointMsg w;
  w.gps_time = 123456.25;
  w.past = {0.66, -2.13, 120};
  w.current = {0.6601, -2.1301, 118};
  w.next = {0.6602, -2.1299, 110};
  w.v_cruise1 = 8;
  w.v_cruise2 = 4;
  w.v_vert = 1;
  w.yaw_rate = 0.3f;
  w.mode = FlightMode::kSpiralSearch;
  return w;
}

StateMsg SampleState() {
  StateMsg s;
  s.gps_time = 99.5;
  s.lat_rad = 0.0066;
  s.lon_rad = 0.1166;
  s.height_m = 250;
  s.vel_n = 7.9f;
  s.vel_e = -0.3f;
  s.vel_d = 0.1f;
  s.roll = 0.02f;
  s.pitch = -0.01f;
  s.yaw = 1.5f;
  s.p = 0.01f;
  s.q = -0.02f;
  s.r = 0.05f;
  s.status = 3;
  return s;
}

TEST(Codec, WaypointLayoutAndDataChecksum) {
  const auto f = Encode(SampleWaypoint());
  ASSERT_EQ(f.size(), 5u + 100 + 2);
  EXPECT_EQ(f[2], 0x01);
  EXPECT_EQ(f[3], 100);
  EXPECT_EQ(f[4], 0);
  uint32_t sum = 0;
  for (int i = 0; i < 98; ++i) sum += f[5 + i];
  EXPECT_EQ(f[5 + 98] | (f[5 + 99] << 8), static_cast<int>(sum & 0xFFFF));
  double t;
  std::memcpy(&t, &f[5], 8);
  EXPECT_EQ(t, 123456.25);
  EXPECT_EQ(f[5 + 96] | (f[5 + 97] << 8), 2);  // FlightMode after 8 + 72 + 16 bytes
  EXPECT_EQ(Encode(SampleState()).size(), 5u + 70 + 2);
}

TEST(Decoder, RoundTripsEveryMessageAndResyncsAfterGarbage) {
  std::mt19937 rng(1);
  std::vector<uint8_t> stream;
  auto garbage = [&](int n) {
    for (int i = 0; i < n; ++i) stream.push_back(static_cast<uint8_t>(rng()));
  };
  garbage(37);
  const std::vector<Message> msgs = {SampleWaypoint(), SampleState(), HeartbeatMsg{5.0, 0, 0}, OperatorMsg{OperatorCommand::kAbort, 42}};
  for (const auto& m : msgs) {
    const auto f = Encode(m);
    stream.insert(stream.end(), f.begin(), f.end());
    garbage(11);
  }
  Decoder d;
  // Byte by byte: truncated frames wait for the rest.
  std::vector<Message> got;
  for (uint8_t b : stream) {
    d.Feed(&b, 1);
    while (auto m = d.Next()) got.push_back(*m);
  }
  ASSERT_EQ(got.size(), 4u);
  const auto& w = std::get<WaypointMsg>(got[0]);
  EXPECT_EQ(w.gps_time, 123456.25);
  EXPECT_EQ(w.current.height_m, 118);
  EXPECT_EQ(w.mode, FlightMode::kSpiralSearch);
  EXPECT_FLOAT_EQ(std::get<StateMsg>(got[1]).yaw, 1.5f);
  EXPECT_EQ(std::get<StateMsg>(got[1]).status, 3);
  EXPECT_EQ(std::get<OperatorMsg>(got[3]).sequence, 42u);
  EXPECT_EQ(d.counters().frames_ok, 4u);
  EXPECT_GT(d.counters().garbage_bytes, 0u);
}

TEST(Decoder, RejectsAndCountsEveryErrorClass) {
  Decoder d;
  auto feed = [&](const std::vector<uint8_t>& f) { d.Feed(f.data(), f.size()); };
  auto bad_crc = Encode(SampleState());
  bad_crc[20] ^= 0x01;
  feed(bad_crc);
  auto bad_len = WithCrc({0x55, 0xAA, 0x03, 0x0B, 0x00, 0, 0, 0, 0, 0, 0, 0xF8, 0x3F, 0x01, 0x00, 0x00});
  feed(bad_len);
  auto unknown = WithCrc({0x55, 0xAA, 0x09, 0x01, 0x00, 0x00});
  feed(unknown);
  auto bad_sum = Encode(SampleWaypoint());
  bad_sum[5 + 98] ^= 0xFF;  // DataChecksum wrong, CRC recomputed so only the checksum fails
  {
    std::vector<uint8_t> body(bad_sum.begin(), bad_sum.end() - 2);
    bad_sum = WithCrc(body);
  }
  feed(bad_sum);
  StateMsg nan_state = SampleState();
  nan_state.roll = NAN;
  feed(Encode(nan_state));
  StateMsg far = SampleState();
  far.lat_rad = 3.0;  // beyond the pole
  feed(Encode(far));
  feed(Encode(OperatorMsg{static_cast<OperatorCommand>(7), 1}));
  feed(Encode(HeartbeatMsg{1.0, 1, 0}));  // one good frame at the end
  std::vector<Message> got;
  while (auto m = d.Next()) got.push_back(*m);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_TRUE(std::holds_alternative<HeartbeatMsg>(got[0]));
  const auto& c = d.counters();
  EXPECT_GE(c.bad_crc, 1u);
  EXPECT_GE(c.bad_length, 1u);
  EXPECT_GE(c.unknown_id, 1u);
  EXPECT_EQ(c.bad_checksum, 1u);
  EXPECT_EQ(c.bad_value, 3u);
  EXPECT_EQ(c.frames_ok, 1u);
}

TEST(Decoder, RandomBytesNeverDecodeAndNeverCrash) {
  std::mt19937 rng(9);
  Decoder d;
  std::vector<uint8_t> chunk(4096);
  for (int k = 0; k < 256; ++k) {
    for (auto& b : chunk) b = static_cast<uint8_t>(rng());
    // Sprinkle sync words so the decoder exercises its frame paths.
    for (int i = 0; i + 5 < 4096; i += 97) {
      chunk[i] = 0x55;
      chunk[i + 1] = 0xAA;
      chunk[i + 2] = static_cast<uint8_t>(1 + rng() % 4);
    }
    d.Feed(chunk.data(), chunk.size());
    while (d.Next()) {
    }
  }
  EXPECT_EQ(d.counters().frames_ok, 0u);
  EXPECT_LT(d.buffered(), 200u);  // nothing accumulates without bound
}

}  // namespace
}  // namespace touchdown::link
