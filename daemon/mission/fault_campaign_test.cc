// The fault campaign's judging (make chaos runs it on the real mission):
// scripted missions that behave as expected pass, and each way of going
// wrong that the campaign exists to catch fails its row.
#include "daemon/mission/fault_campaign.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

namespace touchdown {
namespace {
namespace fs = std::filesystem;
using Kind = SimFault::Kind;
using planner::Phase;

// A scripted mission: `probe(t, injected_at)` says what the campaign sees at
// mission time t (the fault injected at `injected_at`, < 0 before);
// `sites` the certified sites then. Runs the campaign at 50 Hz until t_end.
struct Script {
  std::function<MissionProbe(double t, double injected_at)> probe;
  std::function<std::vector<uint64_t>(double t, double injected_at)> sites = [](double, double) {
    return std::vector<uint64_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  };
  FloodResult flood;
};

struct Outcome {
  int failed = 0;
  bool decided = false;
  YAML::Node rows;
  std::string md;
};

Outcome Fly(const std::vector<SimFault>& faults, const Script& s, double t_end) {
  const fs::path dir = fs::temp_directory_path() / ("td_faults_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  double injected_at = -1, t = 0;
  FaultHooks h;
  auto mark = [&](auto...) { injected_at = t; };
  h.stall_camera = mark;
  h.withhold_gpsins = mark;
  h.corrupt_frames = mark;
  h.state_output = [&](bool on) {
    if (!on) injected_at = t;
  };
  h.state_offset = [&](const Eigen::Vector3d& d) {
    if (d.norm() > 0) injected_at = t;
  };
  h.link_garbage = [&](int, int) { injected_at = t; };
  h.monitor_flood = [&](int, double) {
    injected_at = t;
    std::promise<FloodResult> p;
    p.set_value(s.flood);
    return p.get_future();
  };
  h.candidates = [&] { return s.sites(t, injected_at); };
  FaultCampaign c(faults, h, 0.5, 15, dir.string());
  for (; t <= t_end; t += 0.02) c.Tick(0, t, s.probe(t, injected_at));
  c.Finish(t, s.probe(t, injected_at));
  Outcome o;
  o.failed = c.failed();
  o.decided = c.all_decided();
  o.rows = YAML::LoadFile((dir / "faults.json").string())["faults"]["rows"];
  std::ifstream md(dir / "faults.md");
  std::stringstream ss;
  ss << md.rdbuf();
  o.md = ss.str();
  fs::remove_all(dir);
  return o;
}

SimFault Fault(Kind k, double at, double duration = 0, int count = 0) {
  SimFault f;
  f.kind = k;
  f.at_s = at;
  f.duration_s = duration;
  f.count = count;
  return f;
}

// A mission that flies on: frames mapped at 5 per second, in box search.
MissionProbe Flying(double t) {
  MissionProbe p;
  p.phase = Phase::kBoxSearch;
  p.frames_mapped = static_cast<uint64_t>(5 * t);
  return p;
}

TEST(FaultCampaign, AStateLossThatHoldsAndResumesPassesAndOneThatNeverHoldsFails) {
  const std::vector<SimFault> f = {Fault(Kind::kStateLoss, 10, 2)};
  Script good;
  good.probe = [](double t, double at) {
    MissionProbe p = Flying(t);
    if (at >= 0 && t >= at + 0.6 && t < at + 2.1) p.phase = Phase::kStateLossHold;
    return p;
  };
  Outcome o = Fly(f, good, 30);
  EXPECT_EQ(o.failed, 0) << o.md;
  EXPECT_TRUE(o.decided);
  EXPECT_NEAR(o.rows[0]["recover_s"].as<double>(), 0.1, 0.03);
  Script never;
  never.probe = [](double t, double) { return Flying(t); };
  o = Fly(f, never, 30);
  EXPECT_EQ(o.failed, 1) << o.md;
  EXPECT_NE(o.rows[0]["observed"].as<std::string>().find("no HOLD"), std::string::npos);
  Script slow;  // holds only after 2 s: too late
  slow.probe = [](double t, double at) {
    MissionProbe p = Flying(t);
    if (at >= 0 && t >= at + 1.9 && t < at + 2.1) p.phase = Phase::kStateLossHold;
    return p;
  };
  EXPECT_EQ(Fly(f, slow, 30).failed, 1);
}

TEST(FaultCampaign, ALongStateLossMustAbortAtTheTimeout) {
  const std::vector<SimFault> f = {Fault(Kind::kStateLoss, 5, 20)};
  auto abort_after = [](double abort_s) {
    Script s;
    s.probe = [abort_s](double t, double at) {
      MissionProbe p = Flying(t);
      if (at >= 0 && t >= at + 0.55) p.phase = t >= at + abort_s ? Phase::kAbort : Phase::kStateLossHold;
      return p;
    };
    return s;
  };
  EXPECT_EQ(Fly(f, abort_after(15.05), 40).failed, 0);
  EXPECT_EQ(Fly(f, abort_after(12), 40).failed, 1);  // early
  EXPECT_EQ(Fly(f, abort_after(100), 40).failed, 1);  // never
}

TEST(FaultCampaign, CorruptFramesMustBeCountedAndMustNotWipeTheMap) {
  const std::vector<SimFault> f = {Fault(Kind::kCorruptFrames, 10, 0, 3)};
  Script good;
  good.probe = [](double t, double at) {
    MissionProbe p = Flying(t);
    if (at >= 0) p.frames_lost = t >= at + 0.6 ? 3 : t >= at + 0.2 ? 1 : 0;
    return p;
  };
  Outcome o = Fly(f, good, 40);
  EXPECT_EQ(o.failed, 0) << o.md;
  // The failure of issue 25's table: one black frame folded in, every certified site gone.
  Script wiped = good;
  wiped.sites = [](double t, double at) {
    return at >= 0 && t > at + 0.3 ? std::vector<uint64_t>{} : std::vector<uint64_t>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  };
  o = Fly(f, wiped, 40);
  EXPECT_EQ(o.failed, 1);
  EXPECT_NE(o.rows[0]["observed"].as<std::string>().find("0 of 10 certified sites kept"), std::string::npos) << o.md;
  // Not counted (the frames went through as if good).
  Script uncounted;
  uncounted.probe = [](double t, double) { return Flying(t); };
  EXPECT_EQ(Fly(f, uncounted, 60).failed, 1);
}

TEST(FaultCampaign, AStallThatNeverRecoversFailsAfterTheWatch) {
  const std::vector<SimFault> f = {Fault(Kind::kCameraStall, 10, 3)};
  Script dead;
  dead.probe = [](double t, double at) {
    MissionProbe p = Flying(t);
    if (at >= 0) p.frames_mapped = static_cast<uint64_t>(5 * at);  // nothing after the stall began
    return p;
  };
  const Outcome o = Fly(f, dead, 60);
  EXPECT_EQ(o.failed, 1);
  EXPECT_NE(o.rows[0]["observed"].as<std::string>().find("no frame mapped"), std::string::npos) << o.md;
}

TEST(FaultCampaign, AGpsJumpMustBeRejectedNotAccepted) {
  SimFault jump = Fault(Kind::kGpsJump, 10, 0.3);
  auto script = [](uint64_t rejected, uint64_t accepted) {
    Script s;
    s.probe = [=](double t, double at) {
      MissionProbe p = Flying(t);
      if (at >= 0 && t > at + 0.1) {
        p.jumps_rejected = rejected;
        p.jumps_accepted = accepted;
      }
      return p;
    };
    return s;
  };
  EXPECT_EQ(Fly({jump}, script(3, 0), 20).failed, 0);
  EXPECT_EQ(Fly({jump}, script(2, 1), 20).failed, 1);
}

TEST(FaultCampaign, AMonitorThatStallsUnderTheFloodFails) {
  const std::vector<SimFault> f = {Fault(Kind::kMonitorFlood, 5, 8, 200)};
  Script s;
  s.probe = [](double t, double) { return Flying(t); };
  s.flood = {200, 20, 0, 4.0, 0.5};
  EXPECT_EQ(Fly(f, s, 20).failed, 0);
  s.flood = {200, 20, 0, 800.0, 0.5};
  EXPECT_EQ(Fly(f, s, 20).failed, 1);
  s.flood = {200, 20, 3, 2000.0, 0.5};
  EXPECT_EQ(Fly(f, s, 20).failed, 1);
}

TEST(FaultCampaign, FaultsTheMissionNeverReachedAreReportedNotFailed) {
  const std::vector<SimFault> f = {Fault(Kind::kStateLoss, 5, 2), Fault(Kind::kStateLoss, 500, 2)};
  Script good;
  good.probe = [](double t, double at) {
    MissionProbe p = Flying(t);
    if (at >= 0 && t >= at + 0.6 && t < at + 2.1) p.phase = Phase::kStateLossHold;
    return p;
  };
  const Outcome o = Fly(f, good, 30);
  EXPECT_EQ(o.failed, 0) << o.md;
  EXPECT_FALSE(o.decided);
  EXPECT_FALSE(o.rows[1]["decided"].as<bool>());
  EXPECT_NE(o.rows[1]["observed"].as<std::string>().find("never injected"), std::string::npos);
}

TEST(FaultCampaign, TheScheduleIsValidated) {
  EXPECT_TRUE(ValidateFaults({Fault(Kind::kCameraStall, 10, 3), Fault(Kind::kCorruptFrames, 23, 0, 3)}).ok());
  // Overlapping outcomes: each must start 10 s after the one before ends.
  EXPECT_NE(ValidateFaults({Fault(Kind::kCameraStall, 10, 3), Fault(Kind::kCorruptFrames, 20, 0, 3)}).message().find("sim.faults[1]"),
            std::string::npos);
  EXPECT_FALSE(ValidateFaults({Fault(Kind::kStateLoss, 10, 0)}).ok());            // a loss of no time
  EXPECT_FALSE(ValidateFaults({Fault(Kind::kCorruptFrames, 10, 2, 3)}).ok());     // an instant fault with a duration
  EXPECT_FALSE(ValidateFaults({Fault(Kind::kCorruptFrames, 10, 0, 0)}).ok());     // no frames
  EXPECT_FALSE(ValidateFaults({Fault(Kind::kStateLoss, -1, 2)}).ok());
  SimFault jump = Fault(Kind::kGpsJump, 10, 0.3);
  jump.offset_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(ValidateFaults({jump}).message().find("offset_m"), std::string::npos);
  EXPECT_FALSE(ParseFaultKind("cosmic_ray").ok());
  EXPECT_EQ(*ParseFaultKind("link_garbage"), Kind::kLinkGarbage);
}

}  // namespace
}  // namespace touchdown
