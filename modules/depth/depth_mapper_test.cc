#include "modules/depth/depth_mapper.h"

#include <cmath>
#include <map>

#include <gtest/gtest.h>

#include "sim/renderer.h"
#include "sim/trajectory.h"
#include "sim/world.h"

namespace touchdown::depth {
namespace {

// A 500 m world without obstacles, for line flights over it.
StatusOr<std::unique_ptr<sim::World>> LineFlightWorld() {
  sim::WorldOptions wo;
  wo.size_east_m = wo.size_north_m = 500;
  wo.obstacles = {0, 0, 0, 0, 15};
  return sim::World::Build(wo);
}

// A nadir camera at `c`, heading north.
Rigid3d NadirPose(const Eigen::Vector3d& c) { return Rigid3d(EnuFromNed(), c) * sim::CamFromBodyTilted(0).Inverse(); }

// Reference hand-over along a long line flight: consecutive references
// overlap, so the emitted points cover the ground track without gaps.
TEST(DepthMapper, StaggeredReferencesLeaveNoCoverageGap) {
  const auto world = LineFlightWorld();
  ASSERT_TRUE(world.ok()) << world.status().message();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  sim::ImageOptions io;
  const sim::Renderer renderer(**world, cam, io);
  DepthMapper::Options o;
  o.max_frames_per_reference = 20;
  o.reference_stride = 10;
  DepthMapper mapper(cam.K(), 320, 240, o);
  const double z0 = (*world)->HeightAt(0, -120) + 100;
  std::vector<PointBatch> batches;
  int max_active = 0;
  const int frames = 90;
  for (int k = 0; k < frames; ++k) {
    const Eigen::Vector3d c(0, -120 + 1.6 * k, z0);
    const Rigid3d pose = NadirPose(c);
    Frame f;
    f.sequence = k;
    f.timestamp = Timestamp::FromSeconds(0.2 * k);
    f.image = renderer.Render(pose, 0, k).image;
    // No features yet: the first plane comes from a rough ground height.
    auto r = mapper.AddFrame(f, pose, {}, k == 0 ? std::optional<double>(z0 - 100) : std::nullopt);
    ASSERT_TRUE(r.ok()) << r.status().message();
    max_active = std::max(max_active, r->active_references);
    for (auto& b : r->batches) batches.push_back(std::move(b));
  }
  for (auto& b : mapper.Flush()) batches.push_back(std::move(b));
  EXPECT_GE(max_active, 2);
  ASSERT_GE(batches.size(), 7u);
  // Points per 5 m of the track (x within +-20 m of it), north of the first
  // reference's footprint centre to the last full reference's.
  std::map<int, int> per_bin;
  double worst_err = 0;
  size_t total = 0;
  for (const auto& b : batches)
    for (const auto& p : b.points) {
      ASSERT_TRUE(p.xyz.allFinite());
      if (std::abs(p.xyz.x()) < 20) ++per_bin[static_cast<int>(std::floor(p.xyz.y() / 5))];
      worst_err = std::max(worst_err, static_cast<double>(std::abs(p.xyz.z() - (*world)->HeightAt(p.xyz.x(), p.xyz.y()))));
      ++total;
    }
  int empty = 0;
  for (int bin = static_cast<int>(std::floor(-120.0 / 5)); bin < static_cast<int>(std::floor((-120 + 1.6 * (frames - 20)) / 5)); ++bin) {
    empty += per_bin[bin] < 50;
  }
  std::printf("%zu batches, %zu points, %d empty 5 m track bins\n", batches.size(), total, empty);
  EXPECT_EQ(empty, 0);
}

// The exposure drifts down 6 % a frame (a cloud over the sun): the oldest
// reference's gain against the frame passes max_gain_ratio first. It retires
// with what it holds while its younger siblings take the frame; before, the
// frame was refused for all of them, and so was every later one until the old
// reference filled up. A black frame is refused by every reference: as if it
// never came, nothing retired for it.
TEST(DepthMapper, AReferenceThatRefusesAFrameItsSiblingsTakeRetires) {
  const auto world = LineFlightWorld();
  ASSERT_TRUE(world.ok()) << world.status().message();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  const sim::Renderer renderer(**world, cam, sim::ImageOptions{});
  DepthMapper::Options o;
  o.max_frames_per_reference = 40;
  o.reference_stride = 8;
  DepthMapper mapper(cam.K(), 320, 240, o);
  const double z0 = (*world)->HeightAt(0, -60) + 100;
  int retired = 0, refused_frames = 0, batches = 0;
  std::string why;
  for (int k = 0; k < 40; ++k) {
    const Eigen::Vector3d c(0, -60 + 1.6 * k, z0);
    const Rigid3d pose = NadirPose(c);
    Frame f;
    f.sequence = k;
    f.timestamp = Timestamp::FromSeconds(0.2 * k);
    renderer.Render(pose, 0, k).image.convertTo(f.image, -1, k == 30 ? 0.0 : std::pow(0.94, k));
    auto r = mapper.AddFrame(f, pose, {}, k == 0 ? std::optional<double>(z0 - 100) : std::nullopt);
    ASSERT_TRUE(r.ok()) << r.status().message();
    batches += static_cast<int>(r->batches.size());
    if (k == 30) {
      EXPECT_TRUE(r->frame_refused) << "the black frame";
      EXPECT_EQ(r->retired_on_refusal, 0);
      EXPECT_EQ(r->refused, r->active_references);
      EXPECT_FALSE(r->started_reference);
      continue;
    }
    refused_frames += r->frame_refused;
    retired += r->retired_on_refusal;
    if (r->retired_on_refusal > 0 && why.empty()) why = r->refused_why;
    // Some reference always took the frame.
    EXPECT_GE(r->active_references, 1) << k;
  }
  std::printf("%d references retired on refusal (%s), %d frames refused, %d batches\n", retired, why.c_str(), refused_frames,
              batches);
  EXPECT_GE(retired, 2);
  EXPECT_NE(why.find("photometric gain"), std::string::npos) << why;
  EXPECT_EQ(refused_frames, 0);
  EXPECT_GE(batches, retired);
}

// The stamps step by 12 m (a GPS jump the stamper followed) and stay there:
// every reference refuses every frame from then on. After
// max_refused_streak of them they all retire and the next reference,
// started on the stepped stamps, takes the rest. Without the streak rule
// the references never fill or leave, and nothing after the step is mapped.
TEST(DepthMapper, AStreakOfFramesEveryReferenceRefusesStartsAfresh) {
  const auto world = LineFlightWorld();
  ASSERT_TRUE(world.ok()) << world.status().message();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  const sim::Renderer renderer(**world, cam, sim::ImageOptions{});
  const double z0 = (*world)->HeightAt(0, -60) + 100;
  for (const int streak : {3, 0}) {
    DepthMapper::Options o;
    o.max_frames_per_reference = 40;
    o.reference_stride = 8;
    o.max_refused_streak = streak;
    DepthMapper mapper(cam.K(), 320, 240, o);
    int refused = 0, restarts = 0, taken_after = 0, points_after = 0;
    for (int k = 0; k < 36; ++k) {
      const Eigen::Vector3d c(0, -60 + 1.6 * k, z0);
      Frame f;
      f.sequence = k;
      f.timestamp = Timestamp::FromSeconds(0.2 * k);
      f.image = renderer.Render(NadirPose(c), 0, k).image;
      const Eigen::Vector3d stamp = k < 16 ? c : c + Eigen::Vector3d(12, 0, 0);
      auto r = mapper.AddFrame(f, NadirPose(stamp), {}, k == 0 ? std::optional<double>(z0 - 100) : std::nullopt);
      ASSERT_TRUE(r.ok()) << r.status().message();
      refused += r->frame_refused;
      restarts += r->restarted_on_refusal;
      if (k < 16) {
        EXPECT_FALSE(r->frame_refused) << k;
      } else if (streak > 0 && k < 16 + streak) {
        EXPECT_TRUE(r->frame_refused) << k;
        EXPECT_EQ(r->restarted_on_refusal, k == 16 + streak - 1) << k;
        if (r->restarted_on_refusal) {
          EXPECT_TRUE(r->started_reference);
          EXPECT_EQ(r->active_references, 1);
          EXPECT_EQ(r->retired_on_refusal, 2) << "both references of the old stamps";
          EXPECT_EQ(r->batches.size(), 2u);
          EXPECT_FALSE(r->refused_why.empty());
        }
      } else if (k >= 16 + std::max(streak, 1)) {
        taken_after += !r->frame_refused;
      }
      for (const auto& b : r->batches)
        if (b.reference_sequence >= 16) points_after += static_cast<int>(b.points.size());
    }
    for (const auto& b : mapper.Flush())
      if (b.reference_sequence >= 16) points_after += static_cast<int>(b.points.size());
    std::printf("streak %d: %d frames refused, %d restarts, %d frames taken after, %d points from references after the step\n",
                streak, refused, restarts, taken_after, points_after);
    if (streak > 0) {
      EXPECT_EQ(refused, streak);
      EXPECT_EQ(restarts, 1);
      EXPECT_EQ(taken_after, 36 - 16 - streak);
      EXPECT_GT(points_after, 20000);
    } else {
      EXPECT_EQ(refused, 36 - 16) << "without the rule the old references refuse everything after the step";
      EXPECT_EQ(restarts, 0);
      EXPECT_EQ(points_after, 0);
    }
  }
}

TEST(DepthMapper, NeedsAPlaneSourceAndValidInput) {
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(64, 48, 60);
  DepthMapper mapper(cam.K(), 64, 48, {});
  Frame f;
  f.image = cv::Mat(48, 64, CV_8UC1, cv::Scalar(100));
  const Rigid3d pose(EnuFromNed() * sim::CamFromBodyTilted(0).R.transpose(), {0, 0, 100});
  auto r = mapper.AddFrame(f, pose, {}, std::nullopt);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no ground height"), std::string::npos);
  f.image = cv::Mat(10, 10, CV_8UC1);
  EXPECT_FALSE(mapper.AddFrame(f, pose, {}, 0.0).ok());
  DepthMapper::Options bad;
  bad.reference_stride = 0;
  EXPECT_NE(bad.Validate().message().find("depth.reference_stride"), std::string::npos);
  DepthMapper::Options negative;
  negative.max_refused_streak = -1;
  EXPECT_NE(negative.Validate().message().find("depth.max_refused_streak"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::depth
