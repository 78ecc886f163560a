// The planner and the flight-computer simulator over a real pseudo-terminal
// pair, on a clock running faster than real time: a whole mission (box
// search, spiral, hold, approval, descent, landing on the candidate), loss
// of STATE (hold, then abort), and the serial device vanishing mid-flight.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <random>

#include <gtest/gtest.h>

#include "daemon/pipeline/planner_stage.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"

namespace touchdown {
namespace {

using planner::Phase;

constexpr double kRate = 10;  // clock seconds per real second

struct ClosedLoop : ::testing::Test {
  void SetUp() override {
    char tmpl[] = "/tmp/td-loop-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir = tmpl;
    bridge = std::make_unique<link::PtyBridge>(dir + "/fc", dir + "/vision");
    ASSERT_TRUE(bridge->Start().ok());
    fso.start = Geodetic{0.33, 6.73, 160};
    fso.ground_height_m = 100;  // 60 m AGL
    fso.seed = 5;
    pso.serial.device = dir + "/vision";
    pso.serial.reopen_interval_s = 0.02;
    pso.enable_ground_height_m = 100;
    auto& p = pso.planner;
    p.leg_spacing_m = 30;
    p.spiral_radius_m = 20;
    p.spiral_turns = 1;
    p.spiral_points_per_turn = 8;
    p.hover_height_m = 20;
    p.descent_speed_mps = 1.5;
    p.final_descent_speed_mps = 0.5;
    p.state_hold_timeout_s = 3;  // 0.3 s real at kRate
    p.state_abort_timeout_s = 30;
  }
  void TearDown() override {
    bridge.reset();
    std::filesystem::remove_all(dir);
  }
  link::SerialOptions FcSerial() const {
    link::SerialOptions s;
    s.device = dir + "/fc";
    s.reopen_interval_s = 0.02;
    return s;
  }
  // Steps the stage until `done` or `real_s` seconds of real time passed.
  template <typename F>
  bool RunUntil(PlannerStage& stage, F done, double real_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(real_s);
    while (std::chrono::steady_clock::now() < end) {
      stage.RunOnce(0.002);
      if (done()) return true;
    }
    return false;
  }

  std::string dir;
  std::unique_ptr<link::PtyBridge> bridge;
  sim::FlightSimOptions fso;
  PlannerStageOptions pso;
};

TEST_F(ClosedLoop, BoxSearchThenSpiralApprovalAndLandingOnTheCandidateWithinOneMetre) {
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  const Eigen::Vector3d site(45, 25, fso.ground_height_m - fso.start.height_m);  // sim frame
  // The site, given in the simulator's frame, offered after the first box square.
  SiteCandidate source([&](const LocalFrame& world) { return world.ToEnu(fc.frame().ToGeodetic(site)); }, 4, 7);
  PlannerStage stage(pso, &clock, &source);
  source.Watch(&stage);
  std::vector<std::string> log;
  stage.SetLogger([&](const std::string& s) { log.push_back(s); });
  ASSERT_TRUE(stage.Open().ok());

  // Fly, recording the phases in order and the true track during the box search.
  std::vector<Phase> phases;
  std::vector<Eigen::Vector3d> box_track;
  bool approved = false;
  const bool landed = RunUntil(stage, [&] {
    if (phases.empty() || phases.back() != stage.phase()) phases.push_back(stage.phase());
    const auto snap = fc.snapshot();
    if (stage.phase() == Phase::kBoxSearch) box_track.push_back(snap.enu);
    if (stage.phase() == Phase::kHoldForApproval && !approved) {
      fc.RelayOperator(link::OperatorCommand::kApproveLanding);  // the ground station, relayed by the flight computer
      approved = true;
    }
    return snap.landed && stage.phase() == Phase::kLanded;
  }, 60.0);
  const auto snap = fc.snapshot();
  fc.Stop();
  std::string joined;
  for (const auto& l : log) joined += l + "\n";
  ASSERT_TRUE(landed) << "phase " << planner::PhaseName(stage.phase()) << " at t " << snap.t_s << "\n" << joined;

  const std::vector<Phase> want = {Phase::kBoxSearch, Phase::kSpiral, Phase::kHoldForApproval, Phase::kDescent,
                                   Phase::kFinalDescent, Phase::kLanded};
  std::vector<Phase> seen;
  for (Phase p : phases) if (p != Phase::kDisabled) seen.push_back(p);
  EXPECT_EQ(seen, want) << joined;

  // Box search: the first square's vertices were flown through, at the enable altitude.
  const auto& verts = stage.planner().box_vertices();
  ASSERT_GE(verts.size(), 4u);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d v = fc.frame().ToEnu(stage.frame()->ToGeodetic(Eigen::Vector3d(verts[k].x(), verts[k].y(), 0)));
    double closest = 1e9;
    for (const auto& p : box_track) closest = std::min(closest, (p.head<2>() - v.head<2>()).norm());
    EXPECT_LT(closest, 5.0) << "box vertex " << k;
  }
  double max_dz = 0;
  for (const auto& p : box_track) max_dz = std::max(max_dz, std::abs(p.z()));
  EXPECT_LT(max_dz, 2.0) << "box search altitude not constant";

  // Landed on the candidate.
  EXPECT_LT((snap.enu.head<2>() - site.head<2>()).norm(), 1.0) << snap.enu.transpose();
  EXPECT_NEAR(snap.enu.z(), site.z(), 1e-6);
  EXPECT_EQ(stage.counters().envelope_blocked, 0u);
  EXPECT_GT(stage.counters().waypoints_sent, 100u);
  EXPECT_EQ(snap.waypoints_rejected, 0u);
  EXPECT_EQ(stage.counters().operator_commands, 1u);
  EXPECT_EQ(stage.link().decoder_counters().bad_crc, 0u);
  std::cout << "closed loop: landed " << (snap.enu.head<2>() - site.head<2>()).norm() << " m from the candidate after "
            << snap.t_s << " s of flight; " << stage.counters().waypoints_sent << " waypoints, "
            << stage.counters().states << " states\n";
}

// Line noise both ways (random bytes, STATE and WAYPOINT frames with a bad
// CRC) throughout a whole mission, and a STATE gap longer than the hold
// timeout during the box search: the planner holds, resumes when STATE
// returns, and lands on the candidate; nothing unsafe ever reaches the
// flight computer.
TEST_F(ClosedLoop, LineNoiseBadCrcAndAStateGapDuringAMissionNeverYieldAnUnsafeWaypoint) {
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  const Eigen::Vector3d site(45, 25, fso.ground_height_m - fso.start.height_m);
  SiteCandidate source([&](const LocalFrame& world) { return world.ToEnu(fc.frame().ToGeodetic(site)); }, 4, 7);
  PlannerStage stage(pso, &clock, &source);
  source.Watch(&stage);
  std::vector<std::string> log;
  stage.SetLogger([&](const std::string& s) { log.push_back(s); });
  ASSERT_TRUE(stage.Open().ok());

  std::mt19937 rng(3);
  auto noise = [&] {
    std::vector<uint8_t> b(1 + rng() % 40);
    for (auto& x : b) x = static_cast<uint8_t>(rng());
    return b;
  };
  auto bad_crc = [&](const link::Message& m) {
    std::vector<uint8_t> f = link::Encode(m);
    f[f.size() - 1] ^= 0x5a;  // the CRC's last byte
    return f;
  };
  link::StateMsg fake_state;  // somewhere else entirely: accepted, it would be a jump
  fake_state.lat_rad = 0.1;
  fake_state.lon_rad = 0.2;
  fake_state.height_m = 5000;
  fake_state.status = 3;
  link::WaypointMsg fake_wp;  // a descent to the sea: accepted, it would be unsafe
  fake_wp.mode = link::FlightMode::kLanding;
  std::vector<Phase> phases;
  bool approved = false, gap_done = false;
  auto gap_start = std::chrono::steady_clock::time_point::max();
  auto next_noise = std::chrono::steady_clock::now();
  const bool landed = RunUntil(stage, [&] {
    const auto now = std::chrono::steady_clock::now();
    if (now >= next_noise) {
      bridge->InjectToB(noise());
      bridge->InjectToB(bad_crc(fake_state));
      bridge->InjectToA(noise());
      bridge->InjectToA(bad_crc(fake_wp));
      next_noise = now + std::chrono::milliseconds(40);
    }
    if (phases.empty() || phases.back() != stage.phase()) phases.push_back(stage.phase());
    const auto snap = fc.snapshot();
    if (!gap_done && stage.phase() == Phase::kBoxSearch && snap.waypoints > 20 && gap_start == std::chrono::steady_clock::time_point::max()) {
      fc.SetStateOutput(false);  // 0.8 s real = 8 s on the clock: past the 3-s hold timeout, short of the 30-s abort
      gap_start = now;
    }
    if (!gap_done && now - gap_start > std::chrono::milliseconds(800)) {
      fc.SetStateOutput(true);
      gap_done = true;
    }
    if (stage.phase() == Phase::kHoldForApproval && !approved) {
      fc.RelayOperator(link::OperatorCommand::kApproveLanding);
      approved = true;
    }
    return snap.landed && stage.phase() == Phase::kLanded;
  }, 90.0);
  const auto snap = fc.snapshot();
  fc.Stop();
  std::string joined;
  for (const auto& l : log) joined += l + "\n";
  ASSERT_TRUE(landed) << "phase " << planner::PhaseName(stage.phase()) << "\n" << joined;
  EXPECT_NE(std::find(phases.begin(), phases.end(), Phase::kStateLossHold), phases.end()) << "the STATE gap holds";
  EXPECT_EQ(std::find(phases.begin(), phases.end(), Phase::kAbort), phases.end());
  EXPECT_LT((snap.enu.head<2>() - site.head<2>()).norm(), 1.0) << "landed on the candidate";
  const auto& dc = stage.link().decoder_counters();
  EXPECT_GT(dc.bad_crc, 50u);
  EXPECT_GT(dc.garbage_bytes, 500u);
  EXPECT_EQ(stage.counters().state_jumps_rejected, 0u) << "no corrupted STATE got through";
  EXPECT_EQ(stage.counters().envelope_blocked, 0u);
  EXPECT_EQ(snap.waypoints_rejected, 0u) << "every waypoint the flight computer decoded was valid";
  std::cout << "noisy mission: " << dc.bad_crc << " bad-CRC frames and " << dc.garbage_bytes << " garbage bytes at the vision end, "
            << stage.counters().waypoints_sent << " waypoints sent; landed "
            << (snap.enu.head<2>() - site.head<2>()).norm() << " m from the candidate\n";
}

TEST_F(ClosedLoop, StateStoppingHoldsThenAbortsAndTheFlightComputerObeys) {
  pso.planner.state_abort_timeout_s = 8;
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  PlannerStage stage(pso, &clock, nullptr);
  ASSERT_TRUE(stage.Open().ok());
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kBoxSearch && fc.snapshot().waypoints > 10; }, 10.0));
  fc.SetStateOutput(false);
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kStateLossHold; }, 5.0));
  ASSERT_TRUE(RunUntil(stage, [&] { return fc.snapshot().mode == link::FlightMode::kHold; }, 2.0));
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kAbort; }, 5.0));
  ASSERT_TRUE(RunUntil(stage, [&] { return fc.snapshot().mode == link::FlightMode::kAbort; }, 2.0));
  fc.SetStateOutput(true);  // abort is final: state returning does not resume the mission
  RunUntil(stage, [] { return false; }, 0.3);
  EXPECT_EQ(stage.phase(), Phase::kAbort);
  fc.Stop();
}

TEST_F(ClosedLoop, SerialDeviceVanishingMidFlightHoldsThenResumesTheSearch) {
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  PlannerStage stage(pso, &clock, nullptr);
  ASSERT_TRUE(stage.Open().ok());
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kBoxSearch && fc.snapshot().waypoints > 10; }, 10.0));
  bridge->Stop();  // cable unplugged
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kStateLossHold; }, 5.0));
  EXPECT_FALSE(stage.link().is_open());
  // The flight computer, with no waypoints, hovers on its own.
  ASSERT_TRUE(RunUntil(stage, [&] { return fc.snapshot().link_lost; }, 5.0));
  ASSERT_TRUE(bridge->Start().ok());  // plugged back in
  const uint64_t before = fc.snapshot().waypoints;
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kBoxSearch && fc.snapshot().waypoints > before + 5; }, 10.0));
  EXPECT_EQ(fc.snapshot().mode, link::FlightMode::kBoxSearch);
  EXPECT_GE(stage.link().opens(), 2u);
  fc.Stop();
}

TEST_F(ClosedLoop, NanAndJumpingStateAreRejectedAndAConfirmedJumpIsAccepted) {
  WallClock clock;
  PlannerStage stage(pso, &clock, nullptr);
  ASSERT_TRUE(stage.Open().ok());
  link::SerialLink fc(FcSerial());  // a hand-driven flight computer
  ASSERT_TRUE(fc.port().Open().ok());
  const LocalFrame frame(fso.start);
  auto state_at = [&](const Eigen::Vector3d& enu) {
    const link::GeoPoint g = link::ToGeoPoint(frame.ToGeodetic(enu));
    link::StateMsg m;
    m.gps_time = clock.Now().seconds();
    m.lat_rad = g.lat_rad;
    m.lon_rad = g.lon_rad;
    m.height_m = g.height_m;
    m.status = 3;
    return m;
  };
  ASSERT_TRUE(fc.Send(state_at({0, 0, 0})).ok());
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.enabled(); }, 2.0));
  link::StateMsg nan = state_at({0, 0, 0});
  nan.height_m = std::nan("");
  ASSERT_TRUE(fc.Send(nan).ok());
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.link().decoder_counters().bad_value == 1; }, 2.0));
  ASSERT_TRUE(fc.Send(state_at({5000, 0, 0})).ok());  // 5 km in one STATE period
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.counters().state_jumps_rejected == 1; }, 2.0));
  EXPECT_EQ(stage.counters().states, 1u);
  // The solution stays at the new place: after jump_accept_count agreeing fixes it is accepted.
  for (int k = 1; k < pso.jump_accept_count; ++k) {  // the first was sent above
    ASSERT_TRUE(fc.Send(state_at({5000, 0, 0})).ok());
    RunUntil(stage, [] { return false; }, 0.02);
  }
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.counters().state_jumps_accepted == 1; }, 2.0));
  EXPECT_EQ(stage.counters().state_jumps_rejected, static_cast<uint64_t>(pso.jump_accept_count - 1));
  EXPECT_EQ(stage.counters().states, 2u);
  // Out beyond the geofence now: the planner aborts.
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kAbort; }, 2.0));
}

// ---- The same loop over MAVLink 2 (issue 24): the stage's VehicleAdapter and
// a simulated PX4 in offboard on the pty pair.

struct MavlinkLoop : ClosedLoop {
  void SetUp() override {
    ClosedLoop::SetUp();
    fso.protocol = link::Protocol::kMavlink;
    fso.mavlink.url = "serial://" + dir + "/fc:115200";
    fso.mavlink.reopen_interval_s = 0.02;
    pso.protocol = link::Protocol::kMavlink;
    pso.mavlink.url = "serial://" + dir + "/vision:115200";
    pso.mavlink.reopen_interval_s = 0.02;
  }
};

TEST_F(MavlinkLoop, MissionLandsOnTheCandidateThroughOffboardSetpointsAndNavLand) {
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  const Eigen::Vector3d site(45, 25, fso.ground_height_m - fso.start.height_m);
  SiteCandidate source([&](const LocalFrame& world) { return world.ToEnu(fc.frame().ToGeodetic(site)); }, 4, 7);
  PlannerStage stage(pso, &clock, &source);
  source.Watch(&stage);
  std::vector<std::string> log;
  stage.SetLogger([&](const std::string& s) { log.push_back(s); });
  ASSERT_TRUE(stage.Open().ok());
  std::vector<Phase> phases;
  bool approved = false;
  double offboard_at = -1;
  const double t0 = clock.Now().seconds();
  const bool landed = RunUntil(stage, [&] {
    if (phases.empty() || phases.back() != stage.phase()) phases.push_back(stage.phase());
    const auto snap = fc.snapshot();
    if (offboard_at < 0 && snap.autopilot_mode == link::mavlink::kPx4Offboard) offboard_at = clock.Now().seconds() - t0;
    if (stage.phase() == Phase::kHoldForApproval && !approved) {
      (void)stage.InjectOperator(link::OperatorCommand::kApproveLanding);  // the monitor's approval: MAVLink has no OPERATOR
      approved = true;
    }
    return snap.landed && stage.phase() == Phase::kLanded;
  }, 90.0);
  const auto snap = fc.snapshot();
  fc.Stop();
  std::string joined;
  for (const auto& l : log) joined += l + "\n";
  ASSERT_TRUE(landed) << "phase " << planner::PhaseName(stage.phase()) << " at t " << snap.t_s << "\n" << joined;
  std::vector<Phase> seen;
  for (Phase p : phases) if (p != Phase::kDisabled) seen.push_back(p);
  const std::vector<Phase> want = {Phase::kBoxSearch, Phase::kSpiral, Phase::kHoldForApproval, Phase::kDescent,
                                   Phase::kFinalDescent, Phase::kLanded};
  EXPECT_EQ(seen, want) << joined;
  EXPECT_LT((snap.enu.head<2>() - site.head<2>()).norm(), 1.0) << snap.enu.transpose();
  EXPECT_EQ(snap.autopilot_mode, link::mavlink::kPx4Land);
  const auto* m = stage.mavlink();
  ASSERT_NE(m, nullptr);
  EXPECT_GE(offboard_at, 1.0);  // setpoints streamed a second first, as PX4 wants
  EXPECT_LT(offboard_at, 3.0);
  EXPECT_EQ(m->mavlink_counters().bad_crc, 0u);
  EXPECT_EQ(m->counters().commands_refused, 0u);
  EXPECT_GE(m->counters().commands_acked, 2u);  // OFFBOARD, NAV_LAND
  EXPECT_FALSE(m->status().pilot_override);
  std::cout << "MAVLink closed loop: offboard " << offboard_at << " s after start, landed "
            << (snap.enu.head<2>() - site.head<2>()).norm() << " m from the candidate after " << snap.t_s << " s; "
            << m->counters().setpoints_sent << " setpoints, " << m->counters().states_out << " states, "
            << m->counters().landing_targets_sent << " LANDING_TARGETs\n";
}

TEST_F(MavlinkLoop, SilentAutopilotHoldsAtHalfASecondAndAbortsAtFifteen) {
  pso.planner.state_hold_timeout_s = 0.5;  // the defaults
  pso.planner.state_abort_timeout_s = 15;
  WallClock clock({}, kRate);
  sim::FlightComputerSim fc(fso, FcSerial(), &clock);
  ASSERT_TRUE(fc.Start().ok());
  PlannerStage stage(pso, &clock, nullptr);
  ASSERT_TRUE(stage.Open().ok());
  ASSERT_TRUE(RunUntil(stage, [&] { return fc.snapshot().autopilot_mode == link::mavlink::kPx4Offboard; }, 10.0));
  fc.SetStateOutput(false);
  fc.SetHeartbeatOutput(false);
  const double t_silent = clock.Now().seconds();
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kStateLossHold; }, 5.0));
  const double hold_s = clock.Now().seconds() - t_silent;
  ASSERT_TRUE(RunUntil(stage, [&] { return stage.phase() == Phase::kAbort; }, 5.0));
  const double abort_s = clock.Now().seconds() - t_silent;
  // The abort reaches the autopilot as its own hold (AUTO.LOITER).
  ASSERT_TRUE(RunUntil(stage, [&] { return fc.snapshot().autopilot_mode == link::mavlink::kPx4Hold; }, 2.0));
  const double loiter_s = clock.Now().seconds() - t_silent;
  fc.Stop();
  EXPECT_NEAR(hold_s, 0.5, 0.25);
  EXPECT_NEAR(abort_s, 15, 0.5);
  std::cout << "MAVLink autopilot silent: HOLD after " << hold_s << " s, ABORT after " << abort_s
            << " s, autopilot in AUTO.LOITER after " << loiter_s << " s (clock seconds)\n";
}

}  // namespace
}  // namespace touchdown
