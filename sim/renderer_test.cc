#include "sim/renderer.h"

#include <opencv2/core.hpp>

#include <gtest/gtest.h>

#include "sim/trajectory.h"

namespace touchdown::sim {
namespace {

std::unique_ptr<World> SmallWorld(double size = 300) {
  WorldOptions o;
  o.size_east_m = o.size_north_m = size;
  o.procedural.plateaus = 2;
  o.obstacles = {2, 20, 40, 3, 15};
  auto w = World::Build(o);
  EXPECT_TRUE(w.ok()) << w.status().message();
  return std::move(*w);
}

TEST(Renderer, DepthMatchesRaycastAndImageHasTexture) {
  const auto world = SmallWorld();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(160, 120, 60);
  ImageOptions io;
  io.noise_sigma = 0;
  const Renderer r(*world, cam, io);
  const Rigid3d pose = Rigid3d(EnuFromNed() * NedFromBody(0, 0, 0.2), {5, -3, world->HeightAt(5, -3) + 80}) *
                       CamFromBodyTilted(10).Inverse();
  const Renderer::Output out = r.Render(pose, 0, 1);
  EXPECT_EQ(out.missed_pixels, 0);
  ASSERT_EQ(out.image.type(), CV_8UC1);
  for (int v = 0; v < 120; v += 11)
    for (int u = 0; u < 160; u += 13) {
      const float d = out.depth.at<float>(v, u);
      const Eigen::Vector3d p = pose * (cam.Unproject({double(u), double(v)}) * d);
      EXPECT_NEAR(p.z(), world->HeightAt(p.x(), p.y()), 1e-3);
    }
  cv::Scalar mean, sd;
  cv::meanStdDev(out.image, mean, sd);
  EXPECT_GT(sd[0], 8);
  EXPECT_GT(mean[0], 40);
  EXPECT_LT(mean[0], 220);
}

// The per-tile height bounds only skip empty space: every pixel's depth
// equals the unbounded ray cast, including at building walls and trees.
TEST(Renderer, TileBoundsNeverChangeTheDepth) {
  const auto world = SmallWorld();
  const Obstacle* building = nullptr;
  for (const Obstacle& o : world->obstacles())
    if (o.kind == Obstacle::Kind::kBuilding) building = &o;
  ASSERT_NE(building, nullptr);
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(200, 150, 70);
  ImageOptions io;
  io.noise_sigma = 0;
  const Renderer r(*world, cam, io);
  for (double tilt : {0.0, 35.0}) {
    const Rigid3d pose = Rigid3d(EnuFromNed() * NedFromBody(0.05, 0, 1.0),
                                 {building->x - 10, building->y - 20, building->base_z + 40}) *
                         CamFromBodyTilted(tilt).Inverse();
    const Renderer::Output out = r.Render(pose, 0, 1);
    int compared = 0;
    for (int v = 0; v < 150; ++v)
      for (int u = 0; u < 200; ++u) {
        const auto t = world->raycaster().Intersect(pose.t, pose.R * cam.Unproject({double(u), double(v)}), 1e-3, 1e7);
        if (!t) {  // past the world's edge: both must miss
          ASSERT_TRUE(std::isnan(out.depth.at<float>(v, u))) << u << "," << v;
          continue;
        }
        ASSERT_NEAR(out.depth.at<float>(v, u), *t, 1e-4 * *t) << u << "," << v << " tilt " << tilt;
        ++compared;
      }
    EXPECT_GT(compared, 200 * 150 / 2);
  }
}

TEST(Renderer, NoiseExposureVignettingAnd16Bit) {
  const auto world = SmallWorld();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(160, 120, 60);
  const Rigid3d pose = Rigid3d(EnuFromNed(), {0, 0, world->HeightAt(0, 0) + 80}) * CamFromBodyTilted(0).Inverse();
  ImageOptions clean;
  clean.noise_sigma = 0;
  const cv::Mat a = Renderer(*world, cam, clean).Render(pose, 0, 1).image;
  ImageOptions noisy = clean;
  noisy.noise_sigma = 2.0;
  const cv::Mat b = Renderer(*world, cam, noisy).Render(pose, 0, 1).image;
  cv::Mat diff;
  cv::subtract(b, a, diff, cv::noArray(), CV_32F);
  cv::Scalar m, sd;
  cv::meanStdDev(diff, m, sd);
  EXPECT_NEAR(sd[0], 2.0, 0.2);
  // Same seed, same noise.
  EXPECT_EQ(cv::norm(b, Renderer(*world, cam, noisy).Render(pose, 0, 1).image, cv::NORM_INF), 0);
  ImageOptions vig = clean;
  vig.vignetting = 0.5;
  const cv::Mat c = Renderer(*world, cam, vig).Render(pose, 0, 1).image;
  EXPECT_LT(c.at<uint8_t>(0, 0), a.at<uint8_t>(0, 0) * 0.6 + 1);
  EXPECT_NEAR(c.at<uint8_t>(60, 80), a.at<uint8_t>(60, 80), 1);
  ImageOptions drift = clean;
  drift.exposure_drift = 0.2;
  drift.exposure_period_s = 4;
  const cv::Mat d = Renderer(*world, cam, drift).Render(pose, 1.0, 1).image;  // gain 1.2
  EXPECT_GT(cv::mean(d)[0], 1.1 * cv::mean(a)[0]);
  ImageOptions wide = clean;
  wide.bit_depth = 16;
  const cv::Mat e = Renderer(*world, cam, wide).Render(pose, 0, 1).image;
  ASSERT_EQ(e.type(), CV_16UC1);
  EXPECT_NEAR(cv::mean(e)[0] / 257.0, cv::mean(a)[0], 1.0);
}

TEST(Renderer, ThreadCountDoesNotChangeTheImage) {
  const auto world = SmallWorld();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(160, 120, 60);
  const Rigid3d pose = Rigid3d(EnuFromNed(), {0, 0, world->HeightAt(0, 0) + 80}) * CamFromBodyTilted(0).Inverse();
  ImageOptions one, two;
  two.threads = 2;
  EXPECT_EQ(cv::norm(Renderer(*world, cam, one).Render(pose, 0, 7).image,
                     Renderer(*world, cam, two).Render(pose, 0, 7).image, cv::NORM_INF), 0);
}

TEST(ImageOptions, Validation) {
  EXPECT_TRUE(ImageOptions().Validate().ok());
  ImageOptions o;
  o.noise_sigma = -1;
  EXPECT_NE(o.Validate().message().find("image.noise_sigma"), std::string::npos);
  o = {};
  o.bit_depth = 12;
  EXPECT_NE(o.Validate().message().find("image.bit_depth"), std::string::npos);
  o = {};
  o.vignetting = 1;
  EXPECT_NE(o.Validate().message().find("image.vignetting"), std::string::npos);
  o = {};
  o.exposure_drift = 0.9;
  EXPECT_NE(o.Validate().message().find("image.exposure_drift"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
