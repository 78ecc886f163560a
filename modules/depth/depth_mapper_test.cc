#include "modules/depth/depth_mapper.h"

#include <cmath>
#include <map>

#include <gtest/gtest.h>

#include "sim/renderer.h"
#include "sim/trajectory.h"
#include "sim/world.h"

namespace touchdown::depth {
namespace {

// Reference hand-over along a long line flight: consecutive references
// overlap, so the emitted points cover the ground track without gaps.
TEST(DepthMapper, StaggeredReferencesLeaveNoCoverageGap) {
  sim::WorldOptions wo;
  wo.size_east_m = wo.size_north_m = 500;
  wo.obstacles = {0, 0, 0, 0, 15};
  auto world = sim::World::Build(wo);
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
    const Rigid3d pose = Rigid3d(EnuFromNed(), c) * sim::CamFromBodyTilted(0).Inverse();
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
}

}  // namespace
}  // namespace touchdown::depth
