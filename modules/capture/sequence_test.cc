#include "modules/capture/sequence.h"
#include "modules/capture/recorder.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

namespace touchdown {
namespace {
namespace fs = std::filesystem;

class SequenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("td_seq_test_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }

  // Writes a 3-frame sequence; returns its directory.
  std::string WriteSample(bool truth = true) {
    const std::string dir = (root_ / "seq").string();
    auto w = SequenceWriter::Begin(dir, false);
    EXPECT_TRUE(w.ok()) << w.status().message();
    EXPECT_TRUE(w->WriteText("world.yaml", "origin: {lat_deg: 0.5, lon_deg: 6.5, height_m: 12.5}\n").ok());
    Eigen::Matrix3d K;
    K << 500, 0, 319.5, 0, 501, 239.5, 0, 0, 1;
    camera_ = SequenceCamera{PinholeCamera(64, 48, K, Distortion{0.01, -0.002, 0.0001, 0.0002, 0}),
                             Rigid3d(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix(), {0.1, 0, 0.2})};
    // principal point must lie inside the small image
    Eigen::Matrix3d K2 = K;
    K2(0, 2) = 31.5;
    K2(1, 2) = 23.5;
    camera_.camera = PinholeCamera(64, 48, K2, camera_.camera.distortion());
    EXPECT_TRUE(w->WriteCamera(camera_).ok());
    for (int i = 0; i < 3; ++i) {
      cv::Mat img(48, 64, CV_8UC1, cv::Scalar(10 * i)), depth(48, 64, CV_32FC1, cv::Scalar(100.0f + i));
      const Rigid3d pose(Eigen::Matrix3d::Identity(), {1.0 * i, 2, 3});
      EXPECT_TRUE(w->AddFrame(i, Timestamp::FromSeconds(0.2 * i + 1), img, truth ? &depth : nullptr,
                              truth ? &pose : nullptr).ok());
    }
    std::vector<GpsInsSample> g(2);
    g[0].timestamp = Timestamp::FromSeconds(1.0);
    g[0].position = {0.5, 6.5, 130.25};
    g[0].roll_rad = 0.01;
    g[0].yaw_rad = -1.5;
    g[0].vel_ned_mps = {8, 0.5, -0.1};
    g[1] = g[0];
    g[1].timestamp = Timestamp::FromSeconds(1.03);
    EXPECT_TRUE(w->WriteGpsIns(g).ok());
    EXPECT_TRUE(w->Commit().ok());
    return dir;
  }

  fs::path root_;
  SequenceCamera camera_;
};

TEST_F(SequenceTest, WriteReadRoundTrip) {
  const std::string dir = WriteSample();
  auto r = SequenceReader::Open(dir);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->frames().size(), 3u);
  EXPECT_NEAR(r->origin().height_m, 12.5, 1e-12);
  EXPECT_TRUE(r->camera().camera.K().isApprox(camera_.camera.K(), 1e-12));
  EXPECT_NEAR(r->camera().camera.distortion().k2, -0.002, 1e-15);
  EXPECT_TRUE(r->camera().cam_from_body.R.isApprox(camera_.cam_from_body.R, 1e-12));
  ASSERT_EQ(r->gpsins().size(), 2u);
  EXPECT_NEAR(r->gpsins()[1].timestamp.seconds(), 1.03, 1e-9);
  EXPECT_NEAR(r->gpsins()[0].position.height_m, 130.25, 1e-4);
  EXPECT_NEAR(r->gpsins()[0].vel_ned_mps.y(), 0.5, 1e-5);
  ASSERT_TRUE(r->has_truth());
  EXPECT_NEAR(r->truth_poses()[2].world_from_cam.t.x(), 2.0, 1e-6);
  auto f = r->ReadFrame(2);
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->image.at<uint8_t>(5, 5), 20);
  EXPECT_NEAR(f->timestamp.seconds(), 1.4, 1e-9);
  auto d = r->ReadTruthDepth(1);
  ASSERT_TRUE(d.ok()) << d.status().message();
  EXPECT_FLOAT_EQ(d->at<float>(3, 3), 101.0f);
  // No temporary directory is left behind.
  for (const auto& e : fs::directory_iterator(root_)) EXPECT_EQ(e.path().filename(), "seq");
}

TEST_F(SequenceTest, RecordingWithoutTruthHasNoTruthDirectory) {
  const std::string dir = WriteSample(false);
  EXPECT_FALSE(fs::exists(dir + "/truth"));
  auto r = SequenceReader::Open(dir);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_FALSE(r->has_truth());
}

TEST_F(SequenceTest, ExistingDirectoryIsRefusedUnlessOverwrite) {
  const std::string dir = WriteSample();
  EXPECT_NE(SequenceWriter::Begin(dir, false).status().message().find("already exists"), std::string::npos);
  EXPECT_TRUE(SequenceWriter::Begin(dir, true).ok());
}

TEST_F(SequenceTest, AbandonedWriterLeavesNothing) {
  {
    auto w = SequenceWriter::Begin((root_ / "never").string(), false);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->WriteText("world.yaml", "x: 1\n").ok());
  }
  EXPECT_TRUE(fs::is_empty(root_));
}

TEST_F(SequenceTest, UnwritableOutputIsReported) {
  if (::geteuid() == 0) {
    // root can write anywhere; use a path under a regular file instead.
    std::ofstream(root_ / "file") << "x";
    EXPECT_FALSE(SequenceWriter::Begin((root_ / "file" / "seq").string(), false).ok());
    return;
  }
  fs::permissions(root_, fs::perms::owner_read | fs::perms::owner_exec);
  EXPECT_FALSE(SequenceWriter::Begin((root_ / "seq").string(), false).ok());
  fs::permissions(root_, fs::perms::owner_all);
}

TEST_F(SequenceTest, BadFilesAreNamedWithLineNumbers) {
  const std::string dir = WriteSample();
  {
    std::ofstream out(dir + "/gpsins.csv", std::ios::app);
    out << "1.06,0.5,nan,1,0,0,0,0,0,0\n";
  }
  auto r = SequenceReader::Open(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("gpsins.csv: line 4"), std::string::npos) << r.status().message();

  std::ofstream(dir + "/gpsins.csv") << "timestamp_s,lat_deg,lon_deg,height_m,roll_rad,pitch_rad,yaw_rad,vn_mps,ve_mps,vd_mps\n";
  std::ofstream(dir + "/camera.yaml") << "width: 64\nheight: 48\nK: [1, 2]\n";
  r = SequenceReader::Open(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("camera.yaml: K"), std::string::npos) << r.status().message();

  std::ofstream(dir + "/camera.yaml") << "width: 64\nheight: 48\nK: [-5, 0, 1, 0, 5, 1, 0, 0, 1]\n"
                                         "distortion: [0, 0, 0, 0, 0]\ncam_from_body: {R: [1,0,0,0,1,0,0,0,1], t: [0,0,0]}\n";
  r = SequenceReader::Open(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("focal"), std::string::npos) << r.status().message();
}

// A directory where a YAML file should be opens as a stream and throws on
// its first read (not a YAML::Exception): an error naming the file, not an escape.
TEST_F(SequenceTest, AFolderWhereAYamlFileShouldBeIsAnErrorNotAnException) {
  for (const char* name : {"camera.yaml", "world.yaml"}) {
    const std::string dir = WriteSample();
    fs::remove(dir + "/" + name);
    fs::create_directory(dir + "/" + name);
    StatusOr<SequenceReader> r = Status::Error("not opened");
    EXPECT_NO_THROW(r = SequenceReader::Open(dir)) << name;
    ASSERT_FALSE(r.ok()) << name;
    EXPECT_NE(r.status().message().find(name), std::string::npos) << r.status().message();
    fs::remove_all(dir);
  }
}

TEST_F(SequenceTest, WrongFrameSizeAndMissingFramesAreReported) {
  const std::string dir = WriteSample();
  cv::imwrite(dir + "/frames/000001.png", cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)));
  auto r = SequenceReader::Open(dir);
  ASSERT_TRUE(r.ok());
  auto f = r->ReadFrame(1);
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("expected 64x48"), std::string::npos) << f.status().message();
  fs::remove(dir + "/frames/000002.png");
  r = SequenceReader::Open(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("missing frame file frames/000002.png"), std::string::npos);
}

// Issue 25: frames.csv naming ../../etc/passwd was opened; a 30000 x 30000
// PNG allocated 960 MB before the size check; index 99999999999 was
// silently truncated.
TEST_F(SequenceTest, FramePathsStayInTheSequenceAndSizesAreReadBeforeDecoding) {
  const std::string dir = WriteSample(/*truth=*/false);
  const std::string head = "index,timestamp_s,file\n";
  auto open_with = [&](const std::string& rows) {
    std::ofstream(dir + "/frames.csv") << head << rows;
    return SequenceReader::Open(dir);
  };
  struct {
    std::string rows, expect;
  } bad[] = {{"0,1.0,../../../../etc/passwd\n", "leaves the sequence directory"},
             {"0,1.0,/etc/passwd\n", "must be a path relative"},
             {"99999999999,1.0,frames/000000.png\n", "bad index"},
             {"-1,1.0,frames/000000.png\n", "bad index"},
             // Found by the sequence fuzzer: 4.4e75 s overflowed the nanosecond timestamp (UB).
             {"0,4.4e75,frames/000000.png\n", "bad index or timestamp"}};
  for (const auto& b : bad) {
    auto r = open_with(b.rows);
    ASSERT_FALSE(r.ok()) << b.rows;
    EXPECT_NE(r.status().message().find(b.expect), std::string::npos) << r.status().message();
  }
  fs::create_symlink("/etc/hostname", dir + "/frames/outside.png");
  auto r = open_with("0,1.0,frames/outside.png\n");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("resolves outside"), std::string::npos) << r.status().message();
  // A PNG header claiming 30000 x 30000 (and nothing after it): refused unread.
  {
    std::ofstream png(dir + "/frames/huge.png", std::ios::binary);
    const unsigned char hdr[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R',
                                 0, 0, 0x75, 0x30, 0, 0, 0x75, 0x30, 8, 0, 0, 0, 0};
    png.write(reinterpret_cast<const char*>(hdr), sizeof hdr);
  }
  r = open_with("0,1.0,frames/huge.png\n1,1.2,frames/000001.png\n");
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto f = r->ReadFrame(0);
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("30000x30000"), std::string::npos) << f.status().message();
  EXPECT_NE(f.status().message().find("not decoded"), std::string::npos) << f.status().message();
  // Every format the header reader knows still reads.
  const cv::Mat img(48, 64, CV_8UC1, cv::Scalar(77));
  for (const char* ext : {"pgm", "tiff", "jpg"}) {
    const std::string name = std::string("frames/other.") + ext;
    ASSERT_TRUE(cv::imwrite(dir + "/" + name, img)) << ext;
    r = open_with("0,1.0," + name + "\n");
    ASSERT_TRUE(r.ok()) << r.status().message();
    auto g = r->ReadFrame(0);
    ASSERT_TRUE(g.ok()) << ext << ": " << g.status().message();
    EXPECT_EQ(g->image.cols, 64);
  }
  std::ofstream(dir + "/frames/text.png") << "just some text";
  r = open_with("0,1.0,frames/text.png\n");
  ASSERT_TRUE(r.ok());
  EXPECT_NE(r->ReadFrame(0).status().message().find("not a PNG"), std::string::npos);
}

TEST(Tum, RejectsMalformedLines) {
  {
    const std::string p = (fs::temp_directory_path() / "td_far.tum").string();
    std::ofstream(p) << "1e300 0 0 0 0 0 0 1\n";
    auto t = ReadTum(p);
    ASSERT_FALSE(t.ok());
    EXPECT_NE(t.status().message().find("timestamp out of range"), std::string::npos) << t.status().message();
    EXPECT_EQ(Timestamp::FromSeconds(1e300).ns, Timestamp::FromSeconds(Timestamp::kMaxSeconds).ns);  // saturates, no UB
    EXPECT_EQ(Timestamp::FromSeconds(std::nan("")).ns, 0);
    fs::remove(p);
  }
  const std::string path = (fs::temp_directory_path() / "td_bad.tum").string();
  std::ofstream(path) << "0 1 2 3 0 0 0 1\n1 2 3\n";
  auto p = ReadTum(path);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("line 2"), std::string::npos);
  std::ofstream(path) << "0 1 2 3 0 0 0 2\n";
  EXPECT_FALSE(ReadTum(path).ok());
  fs::remove(path);
}

// The flight recorder writes a sequence that reads back as recorded, at any
// moment (each frame's row only after its PNG), and never overwrites.
class RecorderTest : public SequenceTest {};

TEST_F(RecorderTest, RecordingReadsBackAsASequence) {
  WriteSample();  // for camera_
  const std::string dir = (root_ / "rec").string();
  const Geodetic origin{0.33, 6.73, 55.5};
  {
    auto r = SequenceRecorder::Start(dir, camera_, origin);
    ASSERT_TRUE(r.ok()) << r.status().message();
    for (int i = 0; i < 5; ++i) {
      GpsInsSample g;
      g.timestamp = Timestamp::FromSeconds(100 + 0.1 * i);
      g.position = {0.33 + 1e-5 * i, 6.73, 180};
      g.yaw_rad = 0.25;
      (*r)->AddGpsIns(g);
      for (int k = 0; k < 20; ++k) {  // an IMU at 200 Hz (HIGHRES_IMU in flight)
        ImuSample m;
        m.timestamp = Timestamp::FromSeconds(100 + 0.1 * i + 0.005 * k);
        m.gyro_radps = Eigen::Vector3d(0.01 * i, 0, 0);
        m.accel_mps2 = Eigen::Vector3d(0, 0, -9.81);
        (*r)->AddImu(m);
      }
      Frame f;
      f.sequence = static_cast<uint64_t>(i);
      f.timestamp = Timestamp::FromSeconds(100.05 + 0.1 * i);
      f.image = cv::Mat(48, 64, CV_8UC1, cv::Scalar(20 * i));
      (*r)->AddFrame(f);
    }
    // Readable while it is still recording (after the writer caught up).
    (*r)->Flush();
    auto live = SequenceReader::Open(dir);
    ASSERT_TRUE(live.ok()) << live.status().message();
    EXPECT_EQ(live->frames().size(), 5u);
    EXPECT_TRUE((*r)->status().ok());
  }
  auto seq = SequenceReader::Open(dir);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  EXPECT_FALSE(seq->has_truth());
  EXPECT_NEAR(seq->origin().lat_deg, 0.33, 1e-9);
  EXPECT_NEAR(seq->origin().height_m, 55.5, 1e-3);
  ASSERT_EQ(seq->frames().size(), 5u);
  ASSERT_EQ(seq->gpsins().size(), 5u);
  EXPECT_NEAR(seq->gpsins()[3].position.lat_deg, 0.33003, 1e-9);
  EXPECT_NEAR(seq->gpsins()[3].yaw_rad, 0.25, 1e-9);
  EXPECT_NEAR(seq->frames()[2].timestamp.seconds(), 100.25, 1e-9);
  ASSERT_EQ(seq->imu().size(), 100u);
  EXPECT_NEAR(seq->imu()[60].timestamp.seconds(), 100.3, 1e-9);
  EXPECT_NEAR(seq->imu()[60].gyro_radps.x(), 0.03, 1e-9);
  auto f = seq->ReadFrame(4);
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->image.at<uint8_t>(10, 10), 80);
  EXPECT_EQ(seq->camera().camera.width(), 64);
}

TEST_F(RecorderTest, NeverOverwritesAndReportsWriteErrors) {
  WriteSample();
  const std::string seq = (root_ / "seq").string();
  auto r = SequenceRecorder::Start(seq, camera_, {0.3, 6.7, 0});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not empty"), std::string::npos) << r.status().message();
  std::ofstream(root_ / "file") << "x";
  r = SequenceRecorder::Start((root_ / "file" / "rec").string(), camera_, {0.3, 6.7, 0});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("cannot create"), std::string::npos) << r.status().message();
}

TEST_F(RecorderTest, AFullQueueDropsFramesAndCountsThem) {
  WriteSample();
  const std::string dir = (root_ / "rec").string();
  uint64_t added = 0;
  SequenceRecorder::Counters c;
  {
    auto r = SequenceRecorder::Start(dir, camera_, {0.3, 6.7, 0}, /*queue_frames=*/1);
    ASSERT_TRUE(r.ok());
    cv::Mat big(1024, 1024, CV_8UC1);
    cv::randu(big, 0, 255);  // slow to compress
    for (int i = 0; i < 50; ++i, ++added) (*r)->AddFrame({static_cast<uint64_t>(i), Timestamp::FromSeconds(i), big});
    c = (*r)->counters();
  }
  EXPECT_GT(c.dropped, 0u);
  auto seq = SequenceReader::Open(dir);
  ASSERT_TRUE(seq.ok()) << seq.status().message();
  EXPECT_EQ(seq->frames().size() + c.dropped, added);
}

}  // namespace
}  // namespace touchdown
