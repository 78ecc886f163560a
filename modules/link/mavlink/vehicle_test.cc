#include "modules/link/mavlink/vehicle.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace touchdown::link::mavlink {
namespace {

TEST(MavlinkUrl, ParsesAndRefuses) {
  auto a = ParseConnectionUrl("udpin://0.0.0.0:14540");
  ASSERT_TRUE(a.ok()) << a.status().message();
  EXPECT_EQ(a->kind, ConnectionUrl::Kind::kUdpIn);
  EXPECT_EQ(a->port, 14540);
  auto b = ParseConnectionUrl("serial:///dev/ttyS1:921600");
  ASSERT_TRUE(b.ok()) << b.status().message();
  EXPECT_EQ(b->device, "/dev/ttyS1");
  EXPECT_EQ(b->baud, 921600u);
  auto c = ParseConnectionUrl("serial:///dev/ttyUSB0");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->baud, 57600u);
  auto v6 = ParseConnectionUrl("udpout://[::1]:14550");
  ASSERT_TRUE(v6.ok()) << v6.status().message();
  EXPECT_EQ(v6->host, "::1");
  for (const char* bad : {"14540", "tcp://1.2.3.4:5", "udpin://0.0.0.0", "udpin://0.0.0.0:0", "udpin://0.0.0.0:70000",
                          "udpin://example.com:14540", "udpout://0.0.0.0:14540", "serial://ttyS1", "serial:///dev/ttyS1:123"}) {
    auto r = ParseConnectionUrl(bad);
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) {
      EXPECT_NE(r.status().message().find("link.mavlink.url"), std::string::npos) << r.status().message();
    }
  }
  MavlinkOptions o;
  o.url = "udpin://127.0.0.1:14540";
  EXPECT_TRUE(o.Validate().ok());
  o.setpoint_hz = 2;  // below PX4's offboard minimum with margin
  EXPECT_NE(o.Validate().message().find("setpoint_hz"), std::string::npos);
  o.setpoint_hz = 10;
  o.signing_key = "abc";
  EXPECT_NE(o.Validate().message().find("signing_key"), std::string::npos);
}

TEST(TrackCarrot, LeadsAlongTheLegAndRoundsTheVertex) {
  const Eigen::Vector3d a(-50, 0, 0), b(50, 0, 0), c(50, 80, 0);
  // On the leg (vehicle 2 m off it): the carrot 12 m (1.5 s at 8 m/s) past the projection, at cruise along the leg.
  Carrot k = TrackCarrot(a - Eigen::Vector3d(0, 2, 0), b - Eigen::Vector3d(0, 2, 0), c, 8, 4);
  EXPECT_NEAR(k.position.x(), 12, 1e-9);
  EXPECT_NEAR(k.position.y(), -2, 1e-9);
  EXPECT_NEAR(k.velocity.x(), 8, 1e-9);
  EXPECT_NEAR(k.velocity.y(), 0, 1e-9);
  // 6 m before the vertex: the setpoint on it, slowing (half the lookahead left: half the speed).
  k = TrackCarrot(a - Eigen::Vector3d(44, 0, 0), b - Eigen::Vector3d(44, 0, 0), c - Eigen::Vector3d(44, 0, 0), 8, 4);
  EXPECT_NEAR(k.position.x(), 6, 1e-9);
  EXPECT_NEAR(k.position.y(), 0, 1e-9);
  EXPECT_NEAR(k.velocity.x(), 4, 1e-9);
  // 1 m before it: onto the next leg by the rest of the lookahead, at its speed.
  k = TrackCarrot(a - Eigen::Vector3d(49, 0, 0), b - Eigen::Vector3d(49, 0, 0), c - Eigen::Vector3d(49, 0, 0), 8, 4);
  EXPECT_NEAR(k.position.x(), 1, 1e-9);
  EXPECT_NEAR(k.position.y(), 11, 1e-9);
  EXPECT_NEAR(k.velocity.y(), 4, 1e-9);
  // No next leg: arrive at CurrentWP, slowing to a stop there (3 m of the 12 m lookahead left: a quarter of the speed).
  k = TrackCarrot(Eigen::Vector3d(-3, 0, 0), Eigen::Vector3d(3, 0, -1), Eigen::Vector3d(3, 0, -1), 8, 8);
  EXPECT_NEAR(k.position.x(), 3, 1e-9);
  EXPECT_NEAR(k.velocity.x(), 2, 1e-9);
  k = TrackCarrot(Eigen::Vector3d(-3, 0, 0), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 0), 8, 8);
  EXPECT_EQ(k.velocity.norm(), 0);  // on it
  // The leg's climb is kept: halfway along a 100 m leg rising 10 m, the carrot is 1.2 m higher than the projection.
  k = TrackCarrot(Eigen::Vector3d(-50, 0, -5), Eigen::Vector3d(50, 0, 5), Eigen::Vector3d(50, 0, 5), 8, 8);
  EXPECT_NEAR(k.position.z(), 1.2, 0.01);
}

// A companion (udpin) and a simulated PX4 (udpout) on loopback, pumped by hand.
class AdapterPair : public ::testing::Test {
 protected:
  void SetUp() override { Make(""); }
  void Make(const std::string& key, const std::string& sim_key = "__same__") {
    static int port = 24540 + (::getpid() % 2000);
    ++port;
    MavlinkOptions c;
    c.url = "udpin://127.0.0.1:" + std::to_string(port);
    c.heartbeat_timeout_s = 0.5;
    c.signing_key = key;
    MavlinkOptions a = c;
    a.url = "udpout://127.0.0.1:" + std::to_string(port);
    if (sim_key != "__same__") a.signing_key = sim_key;
    companion_ = std::make_unique<VehicleAdapter>(c, &clock_);
    AutopilotSimOptions so;
    so.offboard_loss_s = 0.5;
    autopilot_ = std::make_unique<AutopilotSim>(a, so, &clock_);
    ASSERT_TRUE(companion_->Open().ok());
    ASSERT_TRUE(autopilot_->Open().ok());
  }
  StateMsg State() const {
    StateMsg s;
    s.gps_time = clock_.Now().seconds();
    s.lat_rad = 0.33 * M_PI / 180;
    s.lon_rad = 6.73 * M_PI / 180;
    s.height_m = 150.25;
    s.vel_n = 1.5f;
    s.vel_e = -2.25f;
    s.vel_d = 0.5f;
    s.roll = 0.05f;
    s.pitch = -0.1f;
    s.yaw = 1.2f;
    s.r = 0.02f;
    s.status = 0x3;
    return s;
  }
  // Runs both ends for `seconds`: the autopilot reports at 10 Hz (heartbeats at
  // 1 Hz unless muted); what each end decoded is collected.
  void Pump(double seconds, bool heartbeats = true, bool states = true) {
    const double until = clock_.Now().seconds() + seconds;
    while (clock_.Now().seconds() < until) {
      const double now = clock_.Now().seconds();
      if (now >= next_state_ && states) {
        (void)autopilot_->Send(State());
        next_state_ = now + 0.1;
      }
      if (now >= next_hb_ && heartbeats) {
        (void)autopilot_->Send(HeartbeatMsg{now, 1, 0});
        next_hb_ = now + 1.0;
      }
      if (now >= next_own_hb_) {
        (void)companion_->Send(HeartbeatMsg{now, 0, 0});
        next_own_hb_ = now + 1.0;
      }
      for (auto& m : companion_->Poll(0.005)) from_vehicle_.push_back(m);
      for (auto& m : autopilot_->Poll(0.005)) to_vehicle_.push_back(m);
    }
  }
  template <typename T>
  std::vector<T> Received(const std::vector<link::Message>& v) const {
    std::vector<T> out;
    for (const auto& m : v)
      if (const auto* x = std::get_if<T>(&m)) out.push_back(*x);
    return out;
  }
  WaypointMsg Waypoint(FlightMode mode, double north_m) const {
    WaypointMsg w;
    const double lat = (0.33 + north_m / 111320.0) * M_PI / 180;
    w.past = w.current = w.next = {lat, 6.73 * M_PI / 180, 140};
    w.v_cruise1 = w.v_cruise2 = 6;
    w.v_vert = 1;
    w.mode = mode;
    return w;
  }

  WallClock clock_;
  std::unique_ptr<VehicleAdapter> companion_;
  std::unique_ptr<AutopilotSim> autopilot_;
  std::vector<link::Message> from_vehicle_, to_vehicle_;
  double next_state_ = 0, next_hb_ = 0, next_own_hb_ = 0;
};

TEST_F(AdapterPair, TelemetryBecomesStateAndHeartbeat) {
  Pump(1.2);
  const auto states = Received<StateMsg>(from_vehicle_);
  ASSERT_GE(states.size(), 8u);
  const StateMsg& s = states.back();
  const StateMsg t = State();
  EXPECT_NEAR(s.lat_rad, t.lat_rad, 1e-9);  // degE7: 1 cm
  EXPECT_NEAR(s.lon_rad, t.lon_rad, 1e-9);
  EXPECT_NEAR(s.height_m, t.height_m, 1e-3);
  EXPECT_NEAR(s.vel_n, 1.5, 0.01);
  EXPECT_NEAR(s.vel_e, -2.25, 0.01);
  EXPECT_NEAR(s.vel_d, 0.5, 0.01);
  EXPECT_FLOAT_EQ(s.roll, 0.05f);
  EXPECT_FLOAT_EQ(s.pitch, -0.1f);
  EXPECT_FLOAT_EQ(s.yaw, 1.2f);
  EXPECT_EQ(s.status & 0x2, 0x2);  // trusted: heartbeat and attitude fresh
  EXPECT_EQ(s.status & 0x1, 0);    // not (yet) in OFFBOARD
  EXPECT_GE(Received<HeartbeatMsg>(from_vehicle_).size(), 1u);
  EXPECT_EQ(companion_->status().autopilot, kMavAutopilotPx4);
  EXPECT_GE(autopilot_->counters().companion_heartbeats, 1u);
  EXPECT_EQ(companion_->mavlink_counters().bad_crc, 0u);
}

TEST(VehicleAdapterImu, HighresImuBecomesImuSamplesOnTheBootClockAndBadOnesAreRefused) {
  // HIGHRES_IMU from a raw sender: 100 samples at 200 Hz (time_usec on the
  // autopilot's boot clock, like GLOBAL_POSITION_INT's time_boot_ms), then
  // one without its gyro fields updated and one out of time order.
  static int port = 26540 + (::getpid() % 2000);
  ++port;
  WallClock clock;
  MavlinkOptions c;
  c.url = "udpin://127.0.0.1:" + std::to_string(port);
  VehicleAdapter companion(c, &clock);
  ASSERT_TRUE(companion.Open().ok());
  auto url = ParseConnectionUrl("udpout://127.0.0.1:" + std::to_string(port));
  ASSERT_TRUE(url.ok());
  auto sender = MakeTransport(*url);
  ASSERT_TRUE(sender->Open().ok());
  Encoder enc(1, kMavCompIdAutopilot1);
  auto imu = [](uint64_t usec, uint16_t fields) {
    HighresImu m;
    m.time_usec = usec;
    m.xgyro = 0.01f, m.ygyro = -0.02f, m.zgyro = 0.03f;
    m.xacc = 0.1f, m.yacc = -0.2f, m.zacc = -9.81f;
    m.fields_updated = fields;
    return m;
  };
  std::vector<ImuSample> got;
  for (int k = 0; k < 100; ++k) {
    ASSERT_TRUE(sender->Write(enc.Encode(imu(5000000 + 5000 * k, 0x3F))).ok());
    (void)companion.Poll(0.001);
    for (const auto& s : companion.TakeImu()) got.push_back(s);
  }
  ASSERT_TRUE(sender->Write(enc.Encode(imu(6000000, 0x07))).ok());  // the accelerometer only
  ASSERT_TRUE(sender->Write(enc.Encode(imu(5100000, 0x3F))).ok());  // before the last one taken
  for (int k = 0; k < 50; ++k) {
    (void)companion.Poll(0.002);
    for (const auto& s : companion.TakeImu()) got.push_back(s);
  }
  ASSERT_EQ(got.size(), 100u);
  EXPECT_NEAR(got.front().timestamp.seconds(), 5.0, 1e-9);
  EXPECT_NEAR(got.back().timestamp.seconds(), 5.495, 1e-9);
  EXPECT_NEAR(got.back().gyro_radps.z(), 0.03, 1e-7);
  EXPECT_NEAR(got.back().accel_mps2.z(), -9.81, 1e-6);
  EXPECT_EQ(companion.counters().imu_in, 100u);
  EXPECT_EQ(companion.counters().imu_refused, 2u);
}

TEST_F(AdapterPair, StreamsSetpointsThenEngagesOffboardAndFliesThem) {
  Pump(0.3);
  ASSERT_TRUE(companion_->Send(Waypoint(FlightMode::kBoxSearch, 100)).ok());
  Pump(0.8);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Position);  // streaming first: no request before 1 s
  EXPECT_GE(autopilot_->counters().setpoints_ignored, 5u);
  Pump(1.5);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Offboard);
  EXPECT_GE(companion_->counters().commands_acked, 1u);
  Pump(1.1);  // a heartbeat with the new mode
  EXPECT_TRUE(companion_->status().in_companion_mode);
  const auto flown = Received<WaypointMsg>(to_vehicle_);
  ASSERT_FALSE(flown.empty());
  EXPECT_EQ(flown.back().mode, FlightMode::kHold);  // fly to the setpoint and hold there
  // The carrot: 1.5 s of cruise (9 m) north of the vehicle, on the way to the waypoint 100 m north.
  const double north_m = (flown.back().current.lat_rad - State().lat_rad) * 180 / M_PI * 111320.0;
  EXPECT_NEAR(north_m, 9.0, 0.2);
  EXPECT_NEAR(flown.back().current.lon_rad, State().lon_rad, 1e-8);
  EXPECT_NEAR(flown.back().v_cruise1, 6.0, 0.05);  // the feed-forward speed
  EXPECT_EQ(Received<StateMsg>(from_vehicle_).back().status & 0x1, 0x1);  // engaged
  // Setpoints at >= 5 Hz.
  EXPECT_GE(companion_->counters().setpoints_sent, 25u);
}

TEST_F(AdapterPair, LandAndAbortBecomeAutopilotModes) {
  Pump(0.3);
  (void)companion_->Send(Waypoint(FlightMode::kBoxSearch, 50));
  Pump(1.6);
  ASSERT_EQ(autopilot_->custom_mode(), kPx4Offboard);
  to_vehicle_.clear();
  (void)companion_->Send(Waypoint(FlightMode::kLanding, 20));
  Pump(0.5);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Land);
  const auto land = Received<WaypointMsg>(to_vehicle_);
  ASSERT_FALSE(land.empty());
  EXPECT_EQ(land.back().mode, FlightMode::kLanding);
  EXPECT_NEAR(land.back().current.lat_rad, Waypoint(FlightMode::kLanding, 20).current.lat_rad, 2e-8);  // float degrees
  EXPECT_NEAR(land.back().v_vert, 0.7, 1e-6);
  EXPECT_GE(companion_->counters().landing_targets_sent, 1u);
  (void)companion_->Send(Waypoint(FlightMode::kAbort, 20));
  Pump(0.5);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Hold);
  EXPECT_EQ(companion_->counters().commands_refused, 0u);
}

TEST_F(AdapterPair, LostHeartbeatGatesTheStateAndTheStreamLossHolds) {
  Pump(0.3);
  (void)companion_->Send(Waypoint(FlightMode::kBoxSearch, 50));
  Pump(1.6);
  ASSERT_EQ(autopilot_->custom_mode(), kPx4Offboard);
  from_vehicle_.clear();
  Pump(1.5, /*heartbeats=*/false);
  const auto states = Received<StateMsg>(from_vehicle_);
  ASSERT_FALSE(states.empty());
  EXPECT_EQ(states.back().status & 0x2, 0);  // > 0.5 s without a heartbeat: not a fix the planner takes
  EXPECT_GT(companion_->counters().states_gated, 0u);
  // The companion goes quiet: the autopilot's offboard-loss failsafe holds.
  companion_.reset();  // (its destructor asks for HOLD too)
  const double until = clock_.Now().seconds() + 0.8;
  while (clock_.Now().seconds() < until) (void)autopilot_->Poll(0.01);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Hold);
}

TEST_F(AdapterPair, ThePilotsModeSwitchWins) {
  Pump(0.3);
  (void)companion_->Send(Waypoint(FlightMode::kBoxSearch, 50));
  Pump(2.7);
  ASSERT_TRUE(companion_->status().in_companion_mode);
  autopilot_->PilotSetMode(kPx4Position);
  Pump(3.0);
  EXPECT_TRUE(companion_->status().pilot_override);
  EXPECT_EQ(autopilot_->custom_mode(), kPx4Position);  // never asked back into OFFBOARD
}

TEST_F(AdapterPair, SignedLinkRefusesTheUnsigned) {
  const std::string key(64, 'c');
  Make(key, "");  // the companion signs and requires signatures; the autopilot does not sign
  Pump(1.2);
  EXPECT_TRUE(Received<StateMsg>(from_vehicle_).empty());
  EXPECT_GT(companion_->mavlink_counters().unsigned_refused, 0u);
  from_vehicle_.clear();
  Make(key);  // both sign
  Pump(1.2);
  EXPECT_FALSE(Received<StateMsg>(from_vehicle_).empty());
  EXPECT_GT(companion_->mavlink_counters().signed_ok, 0u);
}

}  // namespace
}  // namespace touchdown::link::mavlink
