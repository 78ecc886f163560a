// The live-camera backends against Aravis's fake GigE Vision camera
// (`arv-fake-gv-camera-0.8`, Debian aravis-tools) on 127.0.0.1: frames flow,
// damaged frames are dropped and counted, a camera that goes away is
// reconnected, a frame size other than the intrinsics' is refused.
#include "modules/capture/camera.h"
#include "modules/capture/fake_camera_test_support.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

namespace touchdown::capture {
namespace {

double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

CameraOptions FakeOptions() {
  CameraOptions o;
  o.backend = "aravis";
  o.device = "127.0.0.1";
  o.width = 512;
  o.height = 512;
  o.frame_rate_hz = 20;
  o.grab_timeout_s = 0.5;
  o.reconnect_after_s = 1.0;
  o.reconnect_interval_s = 0.25;
  return o;
}

// Opens the fake camera, retrying while it starts up.
std::unique_ptr<Camera> OpenWhenUp(const CameraOptions& o, double timeout_s = 5) {
  const double until = Now() + timeout_s;
  while (true) {
    auto c = OpenCamera(o);
    if (c.ok()) return std::move(*c);
    if (Now() > until) {
      ADD_FAILURE() << c.status().message();
      return nullptr;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

class FakeCameraTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(kFakeCamera)) GTEST_SKIP() << kFakeCamera << " missing (apt-get install aravis-tools)";
    if (!CameraBackendBuilt("aravis")) GTEST_SKIP() << "built without Aravis";
  }
};

TEST(CameraOptions, ValidationNamesTheKey) {
  CameraOptions o = FakeOptions();
  EXPECT_TRUE(o.Validate().ok());
  auto bad = [&](auto edit, const std::string& key) {
    CameraOptions b = FakeOptions();
    edit(b);
    const Status s = b.Validate();
    EXPECT_FALSE(s.ok()) << key;
    EXPECT_NE(s.message().find(key), std::string::npos) << s.message();
  };
  bad([](CameraOptions& b) { b.backend = "v4l2"; }, "camera.backend");
  bad([](CameraOptions& b) { b.pixel_format = "RGB8"; }, "camera.pixel_format");
  bad([](CameraOptions& b) { b.width = 0; }, "image size");
  bad([](CameraOptions& b) { b.exposure_us = -1; }, "camera.exposure_us");
  bad([](CameraOptions& b) { b.frame_rate_hz = NAN; }, "camera.frame_rate_hz");
  bad([](CameraOptions& b) { b.packet_size = 100; }, "camera.packet_size");
  bad([](CameraOptions& b) { b.buffers = 1; }, "camera.buffers");
  bad([](CameraOptions& b) { b.grab_timeout_s = 0; }, "camera.grab_timeout_s");
  bad([](CameraOptions& b) { b.reconnect_after_s = 0.1; }, "camera.reconnect_after_s");
  bad([](CameraOptions& b) { b.reconnect_interval_s = 0; }, "camera.reconnect_interval_s");
}

TEST(CameraOptions, ParsesTheCommandLineForms) {
  CameraOptions o;
  ASSERT_TRUE(ParseCameraSpec("aravis:192.168.1.20", &o).ok());
  EXPECT_EQ(o.backend, "aravis");
  EXPECT_EQ(o.device, "192.168.1.20");
  ASSERT_TRUE(ParseCameraSpec("dc1394:0814436102632378", &o).ok());
  EXPECT_EQ(o.backend, "dc1394");
  EXPECT_EQ(o.device, "0814436102632378");
  ASSERT_TRUE(ParseCameraSpec("aravis", &o).ok());
  EXPECT_EQ(o.device, "");
  EXPECT_FALSE(ParseCameraSpec("v4l2:/dev/video0", &o).ok());
  EXPECT_FALSE(ParseCameraSpec("sim", &o).ok());
}

TEST(Dc1394, MissingBusOrCameraIsAClearError) {
  CameraOptions o = FakeOptions();
  o.backend = "dc1394";
  o.device = "";
  auto c = OpenCamera(o);
  if (c.ok()) GTEST_SKIP() << "a FireWire camera is attached: " << (*c)->description();
  EXPECT_NE(c.status().message().find("camera dc1394"), std::string::npos) << c.status().message();
  o.device = "not-hex";
  c = OpenCamera(o);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("dc1394"), std::string::npos) << c.status().message();
}

TEST_F(FakeCameraTest, AbsentCameraIsAClearError) {
  CameraOptions o = FakeOptions();
  o.device = "Touchdown-No-Such-Camera";
  auto c = OpenCamera(o);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("Touchdown-No-Such-Camera"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("not found"), std::string::npos) << c.status().message();
}

TEST_F(FakeCameraTest, FramesFlow) {
  FakeCamera fake;
  auto cam = OpenWhenUp(FakeOptions());
  ASSERT_TRUE(cam);
  EXPECT_TRUE(cam->connected());
  EXPECT_NE(cam->description().find("512x512 Mono8"), std::string::npos) << cam->description();
  std::vector<Frame> frames;
  for (int i = 0; i < 100 && frames.size() < 10; ++i)
    if (auto f = cam->Grab()) frames.push_back(std::move(*f));
  ASSERT_EQ(frames.size(), 10u);
  const double wall = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].sequence, i);
    EXPECT_EQ(frames[i].image.type(), CV_8UC1);
    EXPECT_EQ(frames[i].image.cols, 512);
    EXPECT_EQ(frames[i].image.rows, 512);
    EXPECT_NEAR(frames[i].timestamp.seconds(), wall, 10.0);  // host real time
    if (i > 0) {
      EXPECT_GT(frames[i].timestamp.seconds(), frames[i - 1].timestamp.seconds());
    }
    double lo, hi;
    cv::minMaxLoc(frames[i].image, &lo, &hi);
    EXPECT_GT(hi - lo, 50) << "the fake camera's test pattern";
  }
  // 10 frames at 20 Hz: about half a second apart end to end.
  EXPECT_NEAR(frames.back().timestamp.seconds() - frames.front().timestamp.seconds(), 9 / 20.0, 0.2);
  EXPECT_EQ(cam->counters().frames, 10u);
}

TEST_F(FakeCameraTest, RefusesAFrameSizeOtherThanTheIntrinsics) {
  FakeCamera fake;
  CameraOptions o = FakeOptions();
  ASSERT_TRUE(OpenWhenUp(o));  // it is up
  o.width = 640;
  o.height = 480;
  auto c = OpenCamera(o);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("512x512"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("640x480"), std::string::npos) << c.status().message();
}

TEST_F(FakeCameraTest, DropsAndCountsDamagedFramesUnderPacketLoss) {
  FakeCamera fake(50);  // 5 % of the GVSP packets lost
  CameraOptions o = FakeOptions();
  o.packet_size = 8192;  // jumbo frames, as on the vehicle's GigE link: 33 packets a frame
  auto cam = OpenWhenUp(o);
  ASSERT_TRUE(cam);
  int got = 0;
  for (int i = 0; i < 100 && got < 20; ++i) {
    if (auto f = cam->Grab()) {
      ++got;
      ASSERT_EQ(f->image.cols, 512);
    }
  }
  const CameraCounters c = cam->counters();
  std::printf("packet loss 5 %%: %d complete, %llu incomplete, %llu timeouts, %llu reconnects\n", got,
              static_cast<unsigned long long>(c.incomplete), static_cast<unsigned long long>(c.timeouts),
              static_cast<unsigned long long>(c.reconnects));
  EXPECT_GE(got, 10) << "complete frames still arrive";
  EXPECT_GT(c.incomplete, 0u) << "damaged frames are counted";
  EXPECT_EQ(c.frames, static_cast<uint64_t>(got));
}

// A capture thread grabs throughout while the camera is killed and, after
// an outage, started again; frames must flow again within 5 s of its return.
void CheckReconnect(double outage_s) {
  auto fake = std::make_unique<FakeCamera>();
  auto cam = OpenWhenUp(FakeOptions());
  ASSERT_TRUE(cam);
  std::mutex m;
  std::vector<double> arrivals;
  std::atomic<bool> stop{false};
  std::thread capture([&] {
    while (!stop.load())
      if (cam->Grab()) {
        std::lock_guard lock(m);
        arrivals.push_back(Now());
      }
  });
  auto count = [&] {
    std::lock_guard lock(m);
    return arrivals.size();
  };
  for (int i = 0; i < 100 && count() < 3; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_GE(count(), 3u);
  fake.reset();  // the camera goes away
  std::this_thread::sleep_for(std::chrono::duration<double>(outage_s));
  const size_t before = count();
  fake = std::make_unique<FakeCamera>();  // and comes back
  const double back = Now();
  while (count() == before && Now() - back < 15) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  stop.store(true);
  capture.join();
  ASSERT_GT(count(), before) << "no frame after the camera came back";
  double first = 0;
  {
    std::lock_guard lock(m);
    first = arrivals[before] - back;
  }
  std::printf("outage %.1f s: first frame %.2f s after the camera's return\n", outage_s, first);
  EXPECT_LT(first, 5.0) << "frames flow again within 5 s of the camera's return";
  const CameraCounters c = cam->counters();
  EXPECT_EQ(c.disconnects, 1u);
  EXPECT_EQ(c.reconnects, 1u);
  EXPECT_TRUE(cam->connected());
}

TEST_F(FakeCameraTest, ReconnectsWithinFiveSecondsAfterAShortOutage) { CheckReconnect(2.0); }
TEST_F(FakeCameraTest, ReconnectsWithinFiveSecondsAfterALongOutage) { CheckReconnect(8.0); }

}  // namespace
}  // namespace touchdown::capture
