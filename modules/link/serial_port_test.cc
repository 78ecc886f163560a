// The serial port and link over a real pseudo-terminal pair: round trips,
// line noise, a vanishing and returning device, bad options.
#include "modules/link/serial_port.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "modules/link/pty_bridge.h"

namespace touchdown::link {
namespace {

struct PtyFixture : ::testing::Test {
  void SetUp() override {
    char tmpl[] = "/tmp/td-link-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir = tmpl;
    bridge = std::make_unique<PtyBridge>(dir + "/a", dir + "/b");
    ASSERT_TRUE(bridge->Start().ok());
  }
  void TearDown() override {
    bridge.reset();
    std::filesystem::remove_all(dir);
  }
  SerialOptions Options(const std::string& side) {
    SerialOptions o;
    o.device = dir + "/" + side;
    o.reopen_interval_s = 0.05;
    return o;
  }
  // Polls until `want` messages arrived or `timeout_s` passed.
  static std::vector<Message> Receive(SerialLink& link, size_t want, double timeout_s = 2.0) {
    std::vector<Message> got;
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (got.size() < want && std::chrono::steady_clock::now() < end) {
      for (auto& m : link.Poll(0.02)) got.push_back(std::move(m));
    }
    return got;
  }
  std::string dir;
  std::unique_ptr<PtyBridge> bridge;
};

StateMsg State(double t) {
  StateMsg s;
  s.gps_time = t;
  s.lat_rad = 0.0058;
  s.lon_rad = 0.1152;
  s.height_m = 150;
  s.yaw = 0.5f;
  s.status = 3;
  return s;
}

TEST_F(PtyFixture, EveryMessageCrossesThePtyPairBothWays) {
  SerialLink a(Options("a")), b(Options("b"));
  ASSERT_TRUE(a.port().Open().ok());
  ASSERT_TRUE(b.port().Open().ok());
  WaypointMsg w;
  w.gps_time = 10;
  w.past = {0.0058, 0.1152, 150};
  w.current = {0.00581, 0.11521, 150};
  w.next = {0.00582, 0.11522, 150};
  w.v_cruise1 = w.v_cruise2 = 8;
  w.v_vert = 1;
  w.yaw_rate = 0.3f;
  w.mode = FlightMode::kBoxSearch;
  ASSERT_TRUE(a.Send(w).ok());
  ASSERT_TRUE(a.Send(HeartbeatMsg{10.0, 0, 0}).ok());
  ASSERT_TRUE(b.Send(State(10.05)).ok());
  ASSERT_TRUE(b.Send(OperatorMsg{OperatorCommand::kApproveLanding, 7}).ok());
  const auto at_b = Receive(b, 2);
  ASSERT_EQ(at_b.size(), 2u);
  EXPECT_EQ(Encode(at_b[0]), Encode(w));
  EXPECT_TRUE(std::holds_alternative<HeartbeatMsg>(at_b[1]));
  const auto at_a = Receive(a, 2);
  ASSERT_EQ(at_a.size(), 2u);
  EXPECT_DOUBLE_EQ(std::get<StateMsg>(at_a[0]).gps_time, 10.05);
  EXPECT_EQ(std::get<OperatorMsg>(at_a[1]).sequence, 7u);
  EXPECT_EQ(a.decoder_counters().frames_ok, 2u);
}

TEST_F(PtyFixture, LineNoiseIsSkippedAndCountedAndGoodFramesStillArrive) {
  SerialLink b(Options("b"));
  ASSERT_TRUE(b.port().Open().ok());
  std::vector<uint8_t> noise = {0x00, 0xFF, 0x55, 0x13, 0xAA, 0x55};
  auto bad_crc = Encode(State(1));
  bad_crc[20] ^= 0x01;
  auto truncated = Encode(State(2));
  truncated.resize(30);
  const auto good = Encode(State(3));
  for (const auto& chunk : {noise, bad_crc, truncated, good}) bridge->InjectToB(chunk);
  const auto got = Receive(b, 1);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_DOUBLE_EQ(std::get<StateMsg>(got[0]).gps_time, 3.0);
  // The flipped byte, and the truncated frame whose CRC is read from the next frame's first bytes.
  EXPECT_EQ(b.decoder_counters().bad_crc, 2u);
  EXPECT_GT(b.decoder_counters().garbage_bytes, 0u);
}

TEST_F(PtyFixture, DeviceVanishesAndReturnsThePortReopensAndTrafficResumes) {
  SerialLink a(Options("a")), b(Options("b"));
  ASSERT_TRUE(a.port().Open().ok());
  ASSERT_TRUE(b.port().Open().ok());
  ASSERT_TRUE(a.Send(State(1)).ok());
  ASSERT_EQ(Receive(b, 1).size(), 1u);

  bridge->Stop();  // unplugged: both devices gone
  EXPECT_TRUE(Receive(b, 1, 0.3).empty());
  EXPECT_FALSE(b.port().is_open());
  EXPECT_GE(b.port().counters().read_errors, 1u);
  EXPECT_FALSE(a.Send(State(2)).ok());  // writing into a vanished device fails cleanly
  EXPECT_GE(b.port().counters().open_failures, 1u);
  EXPECT_NE(b.port().last_error().find(dir + "/b"), std::string::npos) << b.port().last_error();

  ASSERT_TRUE(bridge->Start().ok());  // plugged back in at the same paths
  std::vector<Message> got;
  for (int i = 0; i < 100 && got.empty(); ++i) {
    (void)a.Send(State(3 + i));
    got = Receive(b, 1, 0.05);
  }
  ASSERT_FALSE(got.empty());
  EXPECT_GE(std::get<StateMsg>(got[0]).gps_time, 3.0);
  EXPECT_GE(a.port().counters().opens, 2u);
  EXPECT_GE(b.port().counters().opens, 2u);
}

TEST(SerialPort, MissingDeviceIsAnErrorNamingIt) {
  SerialOptions o;
  o.device = "/nonexistent/ttyUSB9";
  SerialPort p(o);
  const Status s = p.Open();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/ttyUSB9"), std::string::npos) << s.message();
  std::vector<uint8_t> out;
  EXPECT_EQ(p.Read(&out, 0.01), 0u);  // no crash, nothing read
}

// Issue 25: `pty-bridge PATH` with PATH a regular file deleted the file.
// The bridge replaces only its own kind of link, and removes only its own.
TEST(PtyBridge, RefusesToReplaceAnythingButAPseudoTerminalLink) {
  char tmpl[] = "/tmp/td-pty-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl, file = dir + "/notes.txt", sub = dir + "/sub", b = dir + "/b";
  { std::ofstream(file) << "keep me"; }
  std::filesystem::create_directory(sub);
  for (const std::string& taken : {file, sub}) {
    PtyBridge bridge(taken, b);
    const Status s = bridge.Start();
    ASSERT_FALSE(s.ok()) << taken;
    EXPECT_NE(s.message().find("refusing to replace"), std::string::npos) << s.message();
  }
  EXPECT_TRUE(std::filesystem::is_regular_file(file));
  EXPECT_TRUE(std::filesystem::is_directory(sub));
  EXPECT_FALSE(std::filesystem::exists(b));  // nothing left behind for the side that was free
  // A stale link from a killed bridge is replaced; on stop the bridge removes its own link only.
  std::filesystem::create_symlink("/dev/pts/999", dir + "/a");
  {
    PtyBridge bridge(dir + "/a", b);
    ASSERT_TRUE(bridge.Start().ok());
    EXPECT_NE(std::filesystem::read_symlink(dir + "/a").string(), "/dev/pts/999");
    std::filesystem::remove(b);
    std::filesystem::create_symlink(file, b);  // someone else's link now
  }
  EXPECT_FALSE(std::filesystem::is_symlink(dir + "/a"));
  EXPECT_TRUE(std::filesystem::is_symlink(b));
  std::filesystem::remove_all(dir);
}

TEST(SerialOptions, ValidationNamesTheKey) {
  SerialOptions o;
  EXPECT_NE(o.Validate().message().find("link.device"), std::string::npos);
  o.device = "/dev/ttyS0";
  EXPECT_TRUE(o.Validate().ok());
  o.baud = 12345;
  EXPECT_NE(o.Validate().message().find("link.baud"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::link
