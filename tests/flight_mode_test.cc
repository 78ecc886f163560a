// touchdownd's flight mode end to end on this machine: Aravis's fake GigE
// Vision camera on 127.0.0.1 (512x512 Mono8, the shipped config/flight.yaml
// camera) and the flight-computer simulator on the far end of a pty pair.
// Frames flow into the pipeline stamped in GPS time, are recorded as a
// replayable sequence, survive a camera outage, and a restart continues the
// saved map; a camera of another size than the intrinsics is refused.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <future>
#include <fstream>
#include <functional>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include "daemon/mission/flight_mission.h"
#include "daemon/mission/mission_support.h"
#include "modules/capture/fake_camera_test_support.h"
#include "modules/capture/sequence.h"
#include "modules/common/clock.h"
#include "modules/link/pty_bridge.h"
#include "sim/flight_sim.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

class FlightModeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(capture::kFakeCamera)) GTEST_SKIP() << capture::kFakeCamera << " missing (apt-get install aravis-tools)";
    if (!capture::CameraBackendBuilt("aravis")) GTEST_SKIP() << "built without Aravis";
    dir_ = fs::temp_directory_path() / ("td_flight_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty() && !getenv("KEEP")) fs::remove_all(dir_);
  }

  FlightOptions Options() const {
    FlightOptions o;
    o.camera.backend = "aravis";
    o.camera.device = "127.0.0.1";
    o.camera.frame_rate_hz = 5;
    o.camera.reconnect_after_s = 1.0;
    o.camera.reconnect_interval_s = 0.25;
    o.intrinsics_yaml = std::string(TOUCHDOWN_SOURCE_DIR) + "/config/fake-camera.yaml";
    o.state_dir = (dir_ / "state").string();
    o.out_dir = (dir_ / "out").string();
    o.snapshot_interval_s = 2;
    o.pipeline.poses = "gpsins";
    o.planner.serial.device = "(set by Fly)";
    o.monitor.port = 0;
    o.monitor.token = "t";
    return o;
  }

  // Runs the flight for `seconds` against the flight-computer simulator;
  // `during(t)` is called from this thread every 50 ms with the time since start.
  Status Fly(FlightOptions o, double seconds, const std::function<void(double)>& during = {}) {
    link::PtyBridge bridge((dir_ / "fc").string(), (dir_ / "vision").string());
    TD_RETURN_IF_ERROR(bridge.Start());
    WallClock clock(Timestamp::FromSeconds(5000));
    sim::FlightSimOptions fso;
    fso.start = {0.33, 6.73, 180};
    fso.ground_height_m = 60;
    link::SerialOptions serial;
    serial.device = bridge.path_a();
    serial.reopen_interval_s = 0.05;
    sim::FlightComputerSim fc(fso, serial, &clock);
    TD_RETURN_IF_ERROR(fc.Start());
    fc_ = &fc;
    o.planner.serial.device = bridge.path_b();
    o.planner.enable_ground_height_m = 60;
    o.max_run_s = seconds;
    // RunFlight ends itself at max_run_s: wait on its future, calling `during` meanwhile.
    std::future<Status> run = std::async(std::launch::async, [&] { return RunFlight(o); });
    const auto t0 = std::chrono::steady_clock::now();
    while (run.wait_for(std::chrono::milliseconds(50)) != std::future_status::ready) {
      const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (during) during(t);
    }
    const Status result = run.get();
    fc_ = nullptr;
    fc.Stop();
    bridge.Stop();
    return result;
  }

  YAML::Node Report() const { return YAML::LoadFile((dir_ / "out" / "report.json").string()); }

  fs::path dir_;
  sim::FlightComputerSim* fc_ = nullptr;  // while Fly runs (for `during`)
};

TEST_F(FlightModeTest, FramesFlowIntoThePipelineStampedAndRecorded) {
  capture::FakeCamera camera;
  FlightOptions o = Options();
  o.record_dir = (dir_ / "rec").string();
  const Status s = Fly(o, 8);
  ASSERT_TRUE(s.ok()) << s.message();
  const YAML::Node r = Report();
  const int frames = r["frames"].as<int>();
  EXPECT_GE(frames, 15) << "about 5 frames/s for 8 s, less the wait for the first STATE";
  EXPECT_EQ(r["end"].as<std::string>(), "max_run_s");
  EXPECT_GT(r["link"]["states"].as<int>(), 30);
  EXPECT_EQ(r["camera"]["disconnects"].as<int>(), 0);
  EXPECT_EQ(r["stages"]["tracking"]["items"].as<int>(), frames);
  EXPECT_EQ(r["stages"]["stamping"]["errors"].as<int>(), 0);
  EXPECT_GT(r["stages"]["mapping"]["items"].as<int>(), 0);
  EXPECT_TRUE(fs::exists(o.state_dir + "/map.tdmap"));
  EXPECT_TRUE(fs::exists(o.out_dir + "/poses.tum"));
  EXPECT_NEAR(r["origin"]["lat_deg"].as<double>(), 0.33, 1e-4);

  // The recording: a sequence that replays, every frame inside the GPS/INS it came with (GPS time).
  auto seq = SequenceReader::Open(o.record_dir);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  EXPECT_EQ(static_cast<int>(seq->frames().size()), frames);
  ASSERT_GT(seq->gpsins().size(), 20u);
  const double g0 = seq->gpsins().front().timestamp.seconds(), g1 = seq->gpsins().back().timestamp.seconds();
  for (const auto& f : seq->frames()) {
    EXPECT_GT(f.timestamp.seconds(), g0 - 0.5);
    EXPECT_LT(f.timestamp.seconds(), g1 + 0.5);
  }
  auto img = seq->ReadFrame(0);
  ASSERT_TRUE(img.ok()) << img.status().message();
  EXPECT_EQ(img->image.cols, 512);
  // Poses: the GPS/INS stamps, about the vehicle's 180 m height.
  std::ifstream tum(o.out_dir + "/poses.tum");
  double t, x, y, z;
  ASSERT_TRUE(tum >> t >> x >> y >> z);
  EXPECT_NEAR(z, 0, 15) << "the world origin is the enable point";
}

TEST_F(FlightModeTest, ARestartContinuesTheSavedMapInItsFrame) {
  capture::FakeCamera camera;
  FlightOptions o = Options();
  o.record_dir = (dir_ / "rec").string();
  ASSERT_TRUE(Fly(o, 4).ok());
  const YAML::Node first = Report();
  EXPECT_EQ(first["record_dir"].as<std::string>(), o.record_dir);
  ASSERT_TRUE(fs::exists(o.state_dir + "/map.tdmap"));
  // As after a SIGKILL: the snapshot is there; the next run takes its origin.
  ASSERT_TRUE(Fly(o, 4).ok());
  const YAML::Node second = Report();
  EXPECT_EQ(second["record_dir"].as<std::string>(), o.record_dir + "-2") << "the first recording is kept";
  EXPECT_TRUE(SequenceReader::Open(o.record_dir).ok());
  EXPECT_TRUE(SequenceReader::Open(o.record_dir + "-2").ok());
  EXPECT_EQ(second["origin"]["lat_deg"].as<double>(), first["origin"]["lat_deg"].as<double>());
  EXPECT_EQ(second["origin"]["lon_deg"].as<double>(), first["origin"]["lon_deg"].as<double>());
  EXPECT_GE(second["blocks"].as<int>(), first["blocks"].as<int>());
  // A configured origin that disagrees with the saved map is refused, the map kept.
  o.origin = Geodetic{0.5, 6.5, 0};
  const Status s = RunFlight(o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("differs from the origin"), std::string::npos) << s.message();
  EXPECT_TRUE(fs::exists(o.state_dir + "/map.tdmap"));
}

TEST_F(FlightModeTest, TheCaptureReconnectsAfterACameraOutage) {
  auto camera = std::make_unique<capture::FakeCamera>();
  FlightOptions o = Options();
  o.record_dir = (dir_ / "rec").string();
  const Status s = Fly(o, 14, [&](double t) {
    if (t > 3 && t < 6 && camera) camera.reset();                             // the camera goes away at 3 s...
    if (t > 6 && !camera) camera = std::make_unique<capture::FakeCamera>();  // ... and comes back at 6 s
  });
  ASSERT_TRUE(s.ok()) << s.message();
  const YAML::Node r = Report();
  EXPECT_EQ(r["camera"]["disconnects"].as<int>(), 1);
  EXPECT_EQ(r["camera"]["reconnects"].as<int>(), 1);
  EXPECT_TRUE(r["camera"]["connected"].as<bool>());
  EXPECT_EQ(r["stages"]["tracking"]["errors"].as<int>(), 0);
  // Frames after the return (recorded stamps are GPS time: compare gaps instead).
  auto seq = SequenceReader::Open(o.record_dir);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  double gap = 0, after_gap = 0;
  const auto& f = seq->frames();
  for (size_t i = 1; i < f.size(); ++i) {
    const double d = f[i].timestamp.seconds() - f[i - 1].timestamp.seconds();
    if (d > gap) {
      gap = d;
      after_gap = f.back().timestamp.seconds() - f[i].timestamp.seconds();
    }
  }
  std::printf("outage 3 s: %.2f s without frames\n", gap);
  EXPECT_GT(gap, 2.5) << "the outage shows as a gap in the frames";
  EXPECT_LT(gap, 3 + 5 + 1) << "frames within 5 s of the camera's return (outage 3 s)";
  EXPECT_GT(after_gap, 3) << "and they keep flowing";
}

// Issue 25: with STATE withheld in flight, tracking ran ahead of stamping
// without limit (RSS 137 -> 237 MB in 65 s). Ten minutes of the flight's
// 5 frames/s (3000 frames) without STATE, delivered at 50 frames/s: frames
// wait at most pipeline.max_waiting_frames, the rest are dropped and counted
// as "no GPS/INS"; memory stays flat; when STATE returns, frames are stamped again.
TEST_F(FlightModeTest, StateWithheldForTenMinutesOfFramesKeepsMemoryFlatAndStampingResumes) {
  capture::FakeCamera camera;
  FlightOptions o = Options();
  o.camera.frame_rate_hz = 50;
  const double off = 5, on = 65, end = 75;
  std::vector<std::pair<double, double>> rss;  // (s, MiB) while STATE is withheld
  const Status s = Fly(o, end, [&](double t) {
    if (!fc_) return;
    fc_->SetStateOutput(!(t > off && t < on));
    if (t > off && t < on) rss.emplace_back(t, ResidentMegabytes());
  });
  ASSERT_TRUE(s.ok()) << s.message();
  const YAML::Node r = Report();
  const int frames = r["frames"].as<int>(), dropped = r["frames_skipped"]["no GPS/INS"].as<int>(0);
  // The level after 15 s of loss: the median of each third of the rest, within 10 % of the first third's.
  std::vector<std::vector<double>> thirds(3);
  for (const auto& [t, mb] : rss)
    if (t > off + 15) thirds[std::min(2, static_cast<int>(3 * (t - off - 15) / (on - off - 15)))].push_back(mb);
  std::vector<double> level;
  for (auto& v : thirds) {
    ASSERT_FALSE(v.empty());
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    level.push_back(v[v.size() / 2]);
  }
  std::printf("STATE withheld %.0f s: %d frames, %d dropped as no GPS/INS; RSS %.1f %.1f %.1f MB (thirds after 15 s)\n", on - off,
              frames, dropped, level[0], level[1], level[2]);
  EXPECT_GT(frames, 1500) << "the camera ran at tens of frames a second";
  EXPECT_GT(dropped, frames / 2) << "frames without GPS/INS are dropped and counted, not kept";
  EXPECT_LT(std::abs(level[2] / level[0] - 1), 0.10) << "memory flat while STATE is withheld";
  EXPECT_LT(std::abs(level[1] / level[0] - 1), 0.10);
  // Stamping resumed: poses (GPS time, the flight computer's clock started at 5000 s) after STATE came back.
  std::ifstream tum(o.out_dir + "/poses.tum");
  double t = 0, last = 0, x;
  std::string line;
  while (std::getline(tum, line)) {
    std::istringstream ls(line);
    if (ls >> t >> x) last = std::max(last, t);
  }
  EXPECT_GT(last, 5000 + on + 2) << "frames stamped again once STATE returned";
}

TEST_F(FlightModeTest, ACameraOfAnotherSizeThanTheIntrinsicsIsRefused) {
  capture::FakeCamera camera;
  FlightOptions o = Options();
  std::string yaml;
  {
    std::ifstream in(o.intrinsics_yaml);
    std::stringstream ss;
    ss << in.rdbuf();
    yaml = ss.str();
  }
  yaml.replace(yaml.find("width: 512"), 10, "width: 640");
  yaml.replace(yaml.find("height: 512"), 11, "height: 480");
  o.intrinsics_yaml = (dir_ / "vga.yaml").string();
  std::ofstream(o.intrinsics_yaml) << yaml;
  o.planner.serial.device = (dir_ / "no-such-port").string();
  Status s;
  for (int i = 0; i < 20; ++i) {  // the fake camera may still be starting
    s = RunFlight(o);
    if (s.message().find("not found") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("512x512"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("640x480"), std::string::npos) << s.message();
  EXPECT_FALSE(fs::exists(o.out_dir + "/report.json"));
}

TEST_F(FlightModeTest, BadOptionsAreNamedBeforeAnythingStarts) {
  auto expect = [&](FlightOptions o, const std::string& what) {
    const Status s = o.Validate();
    EXPECT_FALSE(s.ok()) << what;
    EXPECT_NE(s.message().find(what), std::string::npos) << s.message();
  };
  FlightOptions o = Options();
  EXPECT_TRUE(o.Validate().ok()) << o.Validate().message();
  o.intrinsics_yaml = (dir_ / "missing.yaml").string();
  expect(o, "capture.intrinsics");
  o = Options();
  o.pipeline.poses = "truth";
  expect(o, "no truth poses");
  o = Options();
  o.camera.pixel_format = "BayerRG8";
  expect(o, "camera.pixel_format");
  o = Options();
  o.camera_latency_s = -1;
  expect(o, "capture.latency_s");
  o = Options();
  o.planner.serial.device = "";
  expect(o, "planner/link");
}

}  // namespace
}  // namespace touchdown
