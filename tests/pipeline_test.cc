// The threaded pipeline and `touchdown replay` on a short rendered sequence:
// replay with truth poses reproduces eval landing; window stamps agree with
// eval motion; a live source that outruns the pipeline drops (and counts)
// frames; bad frames, a failing source and Stop() end or degrade the run
// cleanly, never hang or crash.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <yaml-cpp/yaml.h>

#include "daemon/eval/eval_landing.h"
#include "daemon/eval/eval_motion.h"
#include "daemon/pipeline/pipeline.h"
#include "daemon/mission/mission_support.h"
#include "daemon/mission/replay.h"
#include "sim/render_sequence.h"

namespace touchdown {
namespace {
namespace fs = std::filesystem;

// One rendered 320x240 sequence for every test here.
class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(fs::temp_directory_path() / ("td_pipe_" + std::to_string(::getpid())));
    sim::RenderJob job;
    job.world.size_east_m = job.world.size_north_m = 500;
    job.camera = PinholeCamera::FromHorizontalFov(320, 240, 60);
    job.flight.start_north_m = -60;
    job.flight.altitude_agl_m = 100;
    job.frames = 48;
    job.frame_rate_hz = 5;
    job.write_depth = false;
    job.world_yaml = "origin: {lat_deg: 37.0, lon_deg: -122.0, height_m: 0.0}\n";
    ASSERT_TRUE(sim::RenderSequence(job, (*root_ / "seq").string(), true).ok());
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
  }
  static std::string Seq() { return (*root_ / "seq").string(); }
  static std::string Out(const std::string& name) { return (*root_ / name).string(); }
  static fs::path* root_;
};
fs::path* PipelineTest::root_ = nullptr;

TEST_F(PipelineTest, ReplayWithTruthPosesReproducesEvalLanding) {
  ReplayOptions r;
  r.sequence_dir = Seq();
  r.out_dir = Out("replay_truth");
  r.pipeline.poses = "truth";
  r.pipeline.depth.max_frames_per_reference = 20;
  r.pipeline.depth.reference_stride = 10;
  // 320 pixels from 100 m are 0.36 m on the ground: no block would vouch
  // for a site (landing.min_fine_known_fraction); this test compares the
  // two paths, so the resolution rule is off in both.
  r.pipeline.landing.min_fine_known_fraction = 0;
  ASSERT_TRUE(RunReplay(r, {}).ok());
  EvalLandingOptions e;
  e.sequence_dir = Seq();
  e.out_dir = Out("eval_landing");
  e.frames_per_reference = 20;
  e.reference_stride = 10;
  e.landing.min_fine_known_fraction = 0;
  ASSERT_TRUE(RunEvalLanding(e, {}).ok());
  const YAML::Node a = YAML::LoadFile(Out("replay_truth") + "/report.json");
  const YAML::Node b = YAML::LoadFile(Out("eval_landing") + "/report.json");
  EXPECT_EQ(a["frames"].as<int>(), 48);
  EXPECT_EQ(a["frames_stamped"].as<int>(), 48);
  EXPECT_GT(b["candidates"].as<int>(), 0);
  for (const char* k : {"candidates", "false_safe", "truth_safe_sites"}) EXPECT_EQ(a[k].as<int>(), b[k].as<int>()) << k;
  for (const char* k : {"recall", "elev_rmse_m"}) EXPECT_DOUBLE_EQ(a[k].as<double>(), b[k].as<double>()) << k;
  EXPECT_EQ(a["pos_rmse_m"].as<double>(), 0.0);
  EXPECT_LT(a["depth_median_rel_err"].as<double>(), 0.01);
  for (const char* s : {"capture", "tracking", "stamping", "mapping", "detection"}) {
    EXPECT_EQ(a["stages"][s]["errors"].as<int>(), 0) << s;
    EXPECT_EQ(a["stages"][s]["drops"].as<int>(), 0) << s;  // a replay never drops
  }
  for (const char* f : {"map.tif", "map.png", "map.tdmap", "candidates.json", "poses.tum", "report.json"}) {
    EXPECT_TRUE(fs::exists(Out("replay_truth") + "/" + f)) << f;
  }
  const YAML::Node c = YAML::LoadFile(Out("replay_truth") + "/candidates.json");
  ASSERT_GT(c.size(), 0u);
  for (const char* k : {"east_m", "north_m", "lat_deg", "lon_deg", "elevation_m", "score", "slope_deg", "plane_rms_m",
                        "unknown_fraction", "obstacle_m", "target_quality", "resolved", "obstacle_resolved_m",
                        "obstacle_kernel_m", "obstacle_unresolved_fraction"}) {
    EXPECT_TRUE(c[0][k].IsDefined()) << k;
  }
}

// The truth figures judge the map's shape on the registered map too (issue
// 27: own stamps carry the GPS/INS's absolute bias, metres that wander). The
// truth poses moved by (1.5, -1.0, 0.4) m move the whole map and nothing
// else; the registration finds the move (within 0.1 m: a quarter of a
// 0.36 m pixel), and the registered figures are the unmoved map's.
TEST_F(PipelineTest, TheTruthFiguresRegisterAShiftedMap) {
  std::ifstream in(Seq() + "/truth/poses.tum");
  std::ofstream out(Out("shifted.tum"));
  out.precision(12);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream f(line);
    double v[8];
    for (double& x : v) f >> x;
    out << v[0] << " " << v[1] + 1.5 << " " << v[2] - 1.0 << " " << v[3] + 0.4 << " " << v[4] << " " << v[5] << " " << v[6] << " "
        << v[7] << "\n";
  }
  out.close();
  EvalLandingOptions e;
  e.sequence_dir = Seq();
  e.frames_per_reference = 20;
  e.reference_stride = 10;
  e.landing.min_fine_known_fraction = 0;
  e.out_dir = Out("eval_landing_unshifted");
  ASSERT_TRUE(RunEvalLanding(e, {}).ok());
  e.out_dir = Out("eval_landing_shifted");
  e.poses = Out("shifted.tum");
  ASSERT_TRUE(RunEvalLanding(e, {}).ok());
  const YAML::Node a = YAML::LoadFile(Out("eval_landing_unshifted") + "/report.json");
  const YAML::Node b = YAML::LoadFile(Out("eval_landing_shifted") + "/report.json");
  const YAML::Node ra = a["registered"], rb = b["registered"];
  ASSERT_TRUE(ra && rb);
  EXPECT_NEAR(ra["shift_east_m"].as<double>(), 0, 0.1);
  EXPECT_NEAR(ra["shift_north_m"].as<double>(), 0, 0.1);
  EXPECT_NEAR(rb["shift_east_m"].as<double>(), -1.5, 0.1);
  EXPECT_NEAR(rb["shift_north_m"].as<double>(), 1.0, 0.1);
  EXPECT_NEAR(rb["offset_m"].as<double>() - ra["offset_m"].as<double>(), 0.4, 0.03);
  EXPECT_NEAR(rb["elev_rmse_m"].as<double>(), ra["elev_rmse_m"].as<double>(), 0.1 * ra["elev_rmse_m"].as<double>());
  EXPECT_GT(rb["elev_rmse_unshifted_m"].as<double>(), 1.5 * rb["elev_rmse_m"].as<double>());
  // The moved map's sites are other squares of ground (the block grid
  // stays), so the recall agrees as two samplings of one map do.
  EXPECT_NEAR(rb["truth_safe_sites"].as<int>(), ra["truth_safe_sites"].as<int>(), 5);
  EXPECT_NEAR(rb["recall"].as<double>(), ra["recall"].as<double>(), 0.06);
  EXPECT_EQ(rb["false_safe"].as<int>(), ra["false_safe"].as<int>());
  std::printf("unmoved map registered at (%.2f, %.2f) +- %.2f m\n", ra["shift_east_m"].as<double>(), ra["shift_north_m"].as<double>(),
              ra["shift_sigma_m"].as<double>());
  std::printf("registered: shift (%.2f, %.2f) m, offset %+.2f m; elevation RMSE %.3f m registered, %.3f m after the offset alone "
              "(unmoved map %.3f); recall %.3f (unmoved map %.3f)\n",
              rb["shift_east_m"].as<double>(), rb["shift_north_m"].as<double>(), rb["offset_m"].as<double>(), rb["elev_rmse_m"].as<double>(),
              rb["elev_rmse_unshifted_m"].as<double>(), ra["elev_rmse_m"].as<double>(), rb["recall"].as<double>(), ra["recall"].as<double>());
}

// Issue 25: a corrupt snapshot in the state dir kept the daemon from
// starting. Quarantined now (renamed, logged, reported) and the run maps
// afresh; `state.on_corrupt: refuse` keeps the old behaviour.
TEST_F(PipelineTest, ACorruptSnapshotAtStartIsQuarantinedAndTheRunGoesOn) {
  const fs::path state = Out("corrupt_state");
  fs::remove_all(state);
  fs::create_directories(state);
  const std::string snap = (state / "map.tdmap").string();
  ReplayOptions r;
  r.sequence_dir = Seq();
  r.pipeline.poses = "truth";
  r.state_dir = state.string();
  r.on_corrupt = "refuse";
  r.out_dir = Out("corrupt_refused");
  std::ofstream(snap) << "TDMAPSNP but then nothing a snapshot should hold";
  const Status refused = RunReplay(r, {});
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("cannot be loaded"), std::string::npos) << refused.message();
  EXPECT_TRUE(fs::exists(snap));  // refused: left where it was
  r.on_corrupt = "quarantine";
  r.out_dir = Out("corrupt_quarantined");
  ASSERT_TRUE(RunReplay(r, {}).ok());
  const YAML::Node rep = YAML::LoadFile(r.out_dir + "/report.json");
  ASSERT_TRUE(rep["quarantined_snapshot"].IsDefined());
  const std::string moved = rep["quarantined_snapshot"].as<std::string>();
  EXPECT_NE(moved.find("map.tdmap.corrupt-"), std::string::npos) << moved;
  EXPECT_TRUE(fs::exists(moved));
  EXPECT_FALSE(rep["resumed_from_snapshot"].as<bool>());
  EXPECT_EQ(rep["frames_stamped"].as<int>(), 48);
  EXPECT_GT(fs::file_size(snap), 1000u);
  EXPECT_EQ(ValidateOnCorrupt("ignore").message(), "state.on_corrupt must be quarantine|refuse, got 'ignore'");
}

TEST_F(PipelineTest, ReplayWithWindowStampsBeatsTheGpsIns) {
  ReplayOptions r;
  r.sequence_dir = Seq();
  r.out_dir = Out("replay_window");
  r.pipeline.poses = "window";
  ASSERT_TRUE(RunReplay(r, {}).ok());
  ReplayOptions g = r;
  g.out_dir = Out("replay_gpsins");
  g.pipeline.poses = "gpsins";
  ASSERT_TRUE(RunReplay(g, {}).ok());
  const YAML::Node a = YAML::LoadFile(Out("replay_window") + "/report.json");
  const YAML::Node b = YAML::LoadFile(Out("replay_gpsins") + "/report.json");
  EXPECT_EQ(a["frames_stamped"].as<int>(), 48);
  EXPECT_LT(a["pos_rmse_m"].as<double>(), 0.5 * b["pos_rmse_m"].as<double>());
  std::printf("replay (320x240, 48 frames): window pos %.3f m at %.1f frames/s; gpsins %.3f m\n", a["pos_rmse_m"].as<double>(),
              a["fps"].as<double>(), b["pos_rmse_m"].as<double>());
}

// One stamping path: the pipeline's motion stage and `eval motion` drive the
// same Stamper through the same StampingDriver (predictions into the tracker
// included), so every online method stamps every frame identically.
TEST_F(PipelineTest, PipelineAndEvalMotionGiveTheSameStamps) {
  EvalMotionOptions e;
  e.sequence_dir = Seq();
  e.out_dir = Out("same_stamps_eval");
  e.methods = {"gpsins", "iekf", "analytic", "window"};
  ASSERT_TRUE(RunEvalMotion(e, {}).ok());
  for (const std::string& method : e.methods) {
    ReplayOptions r;
    r.sequence_dir = Seq();
    r.out_dir = Out("same_stamps_" + method);
    r.pipeline.poses = method;
    ASSERT_TRUE(RunReplay(r, {}).ok()) << method;
    auto a = ReadTum(r.out_dir + "/poses.tum");
    auto b = ReadTum(e.out_dir + "/poses_" + method + ".tum");
    ASSERT_TRUE(a.ok() && b.ok()) << method;
    ASSERT_EQ(a->size(), b->size()) << method;
    ASSERT_GT(a->size(), 40u) << method;
    for (size_t k = 0; k < a->size(); ++k) {
      EXPECT_NEAR((*a)[k].timestamp.seconds(), (*b)[k].timestamp.seconds(), 1e-9) << method << " pose " << k;
      // TUM files carry 9 significant digits or so: identical stamps agree to well under a millimetre.
      EXPECT_LT(((*a)[k].world_from_cam.t - (*b)[k].world_from_cam.t).norm(), 1e-4) << method << " pose " << k;
      EXPECT_LT(RotationAngleDeg((*a)[k].world_from_cam.R, (*b)[k].world_from_cam.R), 1e-5) << method << " pose " << k;
    }
  }
}

// A camera that delivers frames as fast as it is asked (no pacing): far
// faster than the pipeline, so the camera-fed queue must drop.
class FastCamera final : public FrameSource {
 public:
  FastCamera(const SequenceReader& seq, int n, int bad_every = 0) : seq_(seq), n_(n), bad_every_(bad_every) {
    for (size_t k = 0; k < 4; ++k) images_.push_back(seq.ReadFrame(k)->image);
  }
  StatusOr<std::optional<SourceItem>> Next() override {
    if (fail_at_ >= 0 && k_ == fail_at_) return Status::Error("camera gone: cable unplugged");
    if (k_ >= n_) return std::optional<SourceItem>();
    SourceItem it;
    it.frame.sequence = static_cast<uint64_t>(k_);
    it.frame.timestamp = Timestamp::FromSeconds(0.2 * k_);
    it.frame.image = bad_every_ && k_ % bad_every_ == 1 ? cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)) : images_[static_cast<size_t>(k_ % 4)];
    it.truth_world_from_cam = seq_.truth_poses()[static_cast<size_t>(k_ % 4)].world_from_cam;
    ++k_;
    return std::optional<SourceItem>(std::move(it));
  }
  bool live() const override { return true; }
  int fail_at_ = -1;

 private:
  const SequenceReader& seq_;
  int n_, bad_every_, k_ = 0;
  std::vector<cv::Mat> images_;
};

PipelineOptions TruthOptions() {
  PipelineOptions o;
  o.poses = "truth";
  o.frame_queue = 2;
  o.depth.max_frames_per_reference = 8;
  o.depth.reference_stride = 4;
  return o;
}

TEST_F(PipelineTest, ALiveCameraThatOutrunsThePipelineDropsAndCountsFrames) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  FastCamera cam(*seq, 400);
  Pipeline p(TruthOptions(), seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  ASSERT_TRUE(p.Run(cam).ok());
  const auto st = p.stats();
  EXPECT_GT(st[0].drops, 0u);
  EXPECT_EQ(st[1].items + st[0].drops, 400u);  // every frame either tracked or dropped, none lost silently
  EXPECT_LE(st[1].max_queue, 2u + 1);          // the queue bound held
}

TEST_F(PipelineTest, BadFramesAreRefusedAndCountedAndTheRunGoesOn) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  FastCamera cam(*seq, 40, 5);  // every 5th frame is 10x10
  PipelineOptions o = TruthOptions();
  o.frame_queue = 64;
  Pipeline p(o, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  ASSERT_TRUE(p.Run(cam).ok());
  const auto st = p.stats();
  EXPECT_EQ(st[0].errors, 0u);  // skipped and counted by cause, not a stage failure
  EXPECT_EQ(p.frames_skipped(), (std::map<std::string, int>{{"wrong size", 8}}));
  EXPECT_EQ(p.poses().size(), 32u);
}

// The sequence with frame `k` made black, garbage (uniform noise: contrast
// enough for the frame gate), unreadable, or left out altogether (its GPS/INS
// going with the next frame).
class Tampered final : public FrameSource {
 public:
  enum class Mode { kDrop, kBlack, kGarbage, kUnreadable };
  Tampered(const SequenceReader& s, uint64_t k, Mode m) : inner_(s), k_(k), mode_(m) {}
  StatusOr<std::optional<SourceItem>> Next() override {
    auto it = inner_.Next();
    if (!it.ok() || !it->has_value() || (*it)->frame.sequence != k_) return it;
    SourceItem& item = **it;
    cv::Mat& img = item.frame.image;
    switch (mode_) {
      case Mode::kDrop: {
        auto next = inner_.Next();
        if (next.ok() && next->has_value()) (*next)->gps.insert((*next)->gps.begin(), item.gps.begin(), item.gps.end());
        return next;
      }
      case Mode::kBlack:
        cv::randu(img, 0, 3);  // black with read noise
        break;
      case Mode::kGarbage:
        cv::randu(img, 0, 256);
        break;
      case Mode::kUnreadable:
        img.release();
        item.unreadable = "frames/000021.png: cannot read image";
        break;
    }
    return it;
  }
  size_t size_hint() const override { return inner_.size_hint(); }

 private:
  SequenceSource inner_;
  uint64_t k_;
  Mode mode_;
};

// Issue 25: with the STATE stream stopped, tracking ran ahead of stamping
// without limit (RSS +1.4 MB/s). Frames waiting for GPS/INS are bounded now:
// the oldest are dropped and counted; stamping resumes where GPS/INS does.
TEST_F(PipelineTest, FramesWaitingForGpsInsAreBoundedAndCounted) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  class GpsStops final : public FrameSource {
   public:
    explicit GpsStops(const SequenceReader& s) : inner_(s), t_stop_(s.frames().front().timestamp.seconds() + 2.0) {}
    StatusOr<std::optional<SourceItem>> Next() override {
      auto it = inner_.Next();
      if (it.ok() && it->has_value()) {
        auto& g = (*it)->gps;
        g.erase(std::remove_if(g.begin(), g.end(), [&](const GpsInsSample& x) { return x.timestamp.seconds() > t_stop_; }), g.end());
      }
      return it;
    }
   private:
    SequenceSource inner_;
    double t_stop_;
  } src(*seq);
  PipelineOptions o;
  o.poses = "window";
  o.frame_queue = 4;
  o.max_waiting_frames = 8;
  Pipeline p(o, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  ASSERT_TRUE(p.Run(src).ok());
  const auto skipped = p.frames_skipped();
  ASSERT_EQ(skipped.count("no GPS/INS"), 1u);
  // 48 frames at 5 Hz, GPS/INS for the first 2 s: the frames after it beyond the 8 that may wait are dropped.
  EXPECT_GE(skipped.at("no GPS/INS"), 48 - 11 - 8 - 2);
  EXPECT_LE(p.stats()[1].max_queue, static_cast<size_t>(o.max_waiting_frames + o.frame_queue + 1));
  EXPECT_GE(p.poses().size(), 8u);  // what the GPS/INS covered was stamped
}

// A truncated frame file is an unreadable frame, not the end of the replay:
// the source delivers it marked, with its time and GPS/INS.
TEST_F(PipelineTest, ATruncatedFrameFileIsMarkedUnreadable) {
  const fs::path dir = Out("truncated");
  fs::remove_all(dir);
  fs::copy(Seq(), dir, fs::copy_options::recursive);
  auto seq0 = SequenceReader::Open(dir.string());
  ASSERT_TRUE(seq0.ok());
  const fs::path file = dir / seq0->frames()[21].file;
  fs::resize_file(file, fs::file_size(file) / 3);
  auto seq = SequenceReader::Open(dir.string());
  ASSERT_TRUE(seq.ok());
  SequenceSource src(*seq);
  size_t gps = 0, n = 0;
  while (true) {
    auto it = src.Next();
    ASSERT_TRUE(it.ok());
    if (!it->has_value()) break;
    gps += (*it)->gps.size();
    EXPECT_EQ((*it)->unreadable.empty(), n != 21) << n;
    if (n == 21) {
      EXPECT_NE((*it)->unreadable.find("000021"), std::string::npos) << (*it)->unreadable;
      EXPECT_TRUE((*it)->frame.image.empty());
      EXPECT_DOUBLE_EQ((*it)->frame.timestamp.seconds(), seq->frames()[21].timestamp.seconds());
    }
    ++n;
  }
  EXPECT_EQ(n, 48u);
  EXPECT_EQ(gps, seq->gpsins().size());  // every sample delivered
}

// Issue 25: one black frame in a 40-frame replay left 0 of 692 blocks. Now
// a bad frame costs that frame and nothing more: the map is the one the
// sequence gives without it, block for block and cell for cell. The frame
// gate skips the black and the unreadable frame before tracking; a garbage
// frame it lets through (gate off) every RMFPP reference refuses.
TEST_F(PipelineTest, ABadFrameCostsThatFrameAndNothingMore) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  PipelineOptions o = TruthOptions();
  o.frame_queue = 64;
  o.detect_every = 0;
  o.depth.max_frames_per_reference = 20;  // as ReplayWithTruthPosesReproducesEvalLanding: 8 frames certify nothing
  o.depth.reference_stride = 10;
  o.landing.min_fine_known_fraction = 0;  // 0.36 m pixels: see ReplayWithTruthPosesReproducesEvalLanding
  auto run = [&](Tampered::Mode mode, bool gate, std::map<std::string, int>* skipped, int* refused) {
    PipelineOptions po = o;
    po.frame_gate.enabled = gate;
    auto p = std::make_unique<Pipeline>(po, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
    Tampered src(*seq, 21, mode);
    EXPECT_TRUE(p->Run(src).ok());
    *skipped = p->frames_skipped();
    *refused = p->depth_frames_refused();
    return p;
  };
  std::map<std::string, int> skipped;
  int refused = 0;
  const auto clean = run(Tampered::Mode::kDrop, true, &skipped, &refused);
  EXPECT_TRUE(skipped.empty());
  EXPECT_EQ(refused, 0);
  ASSERT_GT(clean->elevation_map().block_count(), 50u);
  ASSERT_GT(clean->scorer().candidate_count(), 0u);
  const struct {
    Tampered::Mode mode;
    bool gate;
    std::map<std::string, int> skipped;
    int refused;
    const char* name;
  } cases[] = {{Tampered::Mode::kBlack, true, {{"dark", 1}}, 0, "black"},
               {Tampered::Mode::kUnreadable, true, {{"unreadable", 1}}, 0, "unreadable"},
               {Tampered::Mode::kGarbage, false, {}, 1, "garbage, gate off"},
               {Tampered::Mode::kBlack, false, {}, 1, "black, gate off"}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const auto p = run(c.mode, c.gate, &skipped, &refused);
    EXPECT_EQ(skipped, c.skipped);
    EXPECT_EQ(refused, c.refused);
    EXPECT_EQ(p->poses().size(), c.gate ? 47u : 48u);
    const map::ElevationMap& a = clean->elevation_map();
    const map::ElevationMap& b = p->elevation_map();
    EXPECT_EQ(b.block_count(), a.block_count());
    int differing = 0;
    for (const map::Block* ba : a.Blocks()) {
      const map::Block* bb = b.Find(ba->key);
      if (!bb) {
        ++differing;
        continue;
      }
      for (int l = 0; l < map::kLevels; ++l)
        for (size_t i = 0; i < ba->levels[l].cells.size(); ++i) {
          const map::MapCell &ca = ba->levels[l].cells[i], &cb = bb->levels[l].cells[i];
          differing += ca.z != cb.z || ca.w != cb.w;
        }
    }
    EXPECT_EQ(differing, 0);
    EXPECT_NEAR(static_cast<double>(p->scorer().candidate_count()), static_cast<double>(clean->scorer().candidate_count()), 1);
  }
}

TEST_F(PipelineTest, AFailingSourceEndsTheRunWithItsErrorAndNoHang) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  FastCamera cam(*seq, 100);
  cam.fail_at_ = 20;
  PipelineOptions o = TruthOptions();
  o.frame_queue = 64;
  Pipeline p(o, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  const Status s = p.Run(cam);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("cable unplugged"), std::string::npos);
  EXPECT_EQ(p.poses().size(), 20u);  // what came before the failure went all the way through
}

TEST_F(PipelineTest, StopEndsARunPromptlyAndKeepsWhatWasMapped) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  FastCamera cam(*seq, 1000000);
  // References of 16 frames: 8 frames at 320 x 240 from 100 m leave too few
  // pixels within the variance gate for the map to hold anything.
  PipelineOptions o = TruthOptions();
  o.depth.max_frames_per_reference = 16;
  o.depth.reference_stride = 8;
  Pipeline p(o, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  // Stop once the map holds something: from the mapping thread, with its first batch.
  p.SetBatchObserver([&p](const PointBatch&) {
    if (p.points_inserted() > 0) p.Stop();
  });
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(p.Run(cam).ok());
  // A hang guard, not a timing figure (sanitizer builds are ten times slower).
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 120.0);
  EXPECT_GT(p.poses().size(), 0u);
  EXPECT_GT(p.elevation_map().block_count(), 0u);
}

TEST_F(PipelineTest, MissingTruthIsAStageErrorNotACrash) {
  auto seq = SequenceReader::Open(Seq());
  ASSERT_TRUE(seq.ok());
  class NoTruth final : public FrameSource {
   public:
    explicit NoTruth(const SequenceReader& s) : inner_(s) {}
    StatusOr<std::optional<SourceItem>> Next() override {
      auto it = inner_.Next();
      if (it.ok() && it->has_value()) (*it)->truth_world_from_cam.reset();
      return it;
    }
   private:
    SequenceSource inner_;
  } src(*seq);
  Pipeline p(TruthOptions(), seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  ASSERT_TRUE(p.Run(src).ok());
  EXPECT_EQ(p.stats()[2].errors, 48u);
  EXPECT_NE(p.stats()[2].last_error.find("no truth pose"), std::string::npos);
  EXPECT_TRUE(p.poses().empty());
}

// The sequence with a camera stall (no frames for `stall_s`) and a GPS/INS
// dropout (no samples for `dropout_s`), at given times after the start.
class Faulty final : public FrameSource {
 public:
  Faulty(const SequenceReader& s, double stall_at, double stall_s, double dropout_at, double dropout_s)
      : inner_(s), t0_(s.frames().front().timestamp.seconds()), stall_at_(stall_at), stall_s_(stall_s), dropout_at_(dropout_at),
        dropout_s_(dropout_s) {}
  StatusOr<std::optional<SourceItem>> Next() override {
    while (true) {
      auto it = inner_.Next();
      if (!it.ok() || !it->has_value()) return it;
      std::vector<GpsInsSample> kept;
      for (const auto& g : (*it)->gps) {
        const double t = g.timestamp.seconds() - t0_;
        if (t < dropout_at_ || t >= dropout_at_ + dropout_s_) kept.push_back(g);
      }
      (*it)->gps = std::move(kept);
      const double t = (*it)->frame.timestamp.seconds() - t0_;
      if (t >= stall_at_ && t < stall_at_ + stall_s_) {
        pending_gps_.insert(pending_gps_.end(), (*it)->gps.begin(), (*it)->gps.end());  // the GPS/INS still arrives
        continue;
      }
      (*it)->gps.insert((*it)->gps.begin(), pending_gps_.begin(), pending_gps_.end());
      pending_gps_.clear();
      return it;
    }
  }
  size_t size_hint() const override { return inner_.size_hint(); }

 private:
  SequenceSource inner_;
  double t0_, stall_at_, stall_s_, dropout_at_, dropout_s_;
  std::vector<GpsInsSample> pending_gps_;
};

TEST(PipelineFaults, CameraStallAndGpsInsDropoutAreFlaggedAndTheStagesRecover) {
  const fs::path root = fs::temp_directory_path() / ("td_pipef_" + std::to_string(::getpid()));
  sim::RenderJob job;
  job.world.size_east_m = job.world.size_north_m = 700;
  job.camera = PinholeCamera::FromHorizontalFov(320, 240, 60);
  job.flight.start_north_m = -150;
  job.flight.altitude_agl_m = 100;
  job.frames = 56;
  job.frame_rate_hz = 2;  // 27.5 s at 8 m/s
  job.write_depth = false;
  job.world_yaml = "origin: {lat_deg: 37.0, lon_deg: -122.0, height_m: 0.0}\n";
  ASSERT_TRUE(sim::RenderSequence(job, (root / "seq").string(), true).ok());
  auto seq = SequenceReader::Open((root / "seq").string());
  ASSERT_TRUE(seq.ok());
  Faulty src(*seq, 4.0, 5.0, 13.0, 10.0);  // camera stall 4-9 s, GPS/INS dropout 13-23 s
  PipelineOptions o;
  o.poses = "window";
  Pipeline p(o, seq->camera().camera, seq->camera().cam_from_body, seq->origin());
  ASSERT_TRUE(p.Run(src).ok());
  const auto poses = p.poses();
  const auto truth = p.truth_poses();
  const auto flags = p.stamp_flags();
  int no_gps = 0;
  for (const auto& [remark, n] : flags) no_gps += remark.find("no GPS/INS") != std::string::npos ? n : 0;
  EXPECT_GT(no_gps, 0) << "the dropout was not flagged";
  EXPECT_EQ(poses.size(), 46u);  // every frame the camera delivered (56 less the 10 of the stall)
  // After the stall and after the dropout, the stamps are GPS/INS-good again.
  double worst_after = 0;
  for (const auto& [k, pose] : poses) {
    const double t = k / 2.0;
    if ((t > 10 && t < 13) || t > 25) worst_after = std::max(worst_after, (pose.t - truth.at(k).t).norm());
  }
  std::printf("faults: %d frames flagged without GPS/INS; worst error after recovery %.2f m\n", no_gps, worst_after);
  EXPECT_LT(worst_after, 3.0);
  for (const auto& s : p.stats()) EXPECT_EQ(s.errors, 0u) << s.name << ": " << s.last_error;
  fs::remove_all(root);
}

TEST(PipelineOptions, BadOptionsAreNamed) {
  PipelineOptions o;
  o.poses = "kalman";
  EXPECT_NE(o.Validate().message().find("got 'kalman'"), std::string::npos);
  o = PipelineOptions();
  o.frame_queue = 0;
  EXPECT_NE(o.Validate().message().find("frame_queue"), std::string::npos);
}

}  // namespace
}  // namespace touchdown
