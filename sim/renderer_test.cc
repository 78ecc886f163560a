#include "sim/renderer.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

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

// n x n supersampling casts exactly the rays of an n-times finer camera of
// the same field of view (a pinhole's sub-pixel rays are affine in the
// pixel) and filters each over its own footprint, so it is that camera's
// image box-averaged.
TEST(Renderer, SupersamplingIsTheFinerCameraBoxAveraged) {
  const auto world = SmallWorld();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(80, 60, 60);
  const PinholeCamera fine = PinholeCamera::FromHorizontalFov(160, 120, 60);
  const Rigid3d pose = Rigid3d(EnuFromNed() * NedFromBody(0.02, -0.03, 0.4), {3, 4, world->HeightAt(3, 4) + 90}) *
                       CamFromBodyTilted(15).Inverse();
  ImageOptions io;
  io.noise_sigma = 0;
  io.bit_depth = 16;  // rounding far below a grey level
  const Renderer::Output fine_out = Renderer(*world, fine, io).Render(pose, 0, 1);
  io.supersample = 2;
  const Renderer::Output out = Renderer(*world, cam, io).Render(pose, 0, 1);
  ASSERT_EQ(out.missed_pixels, 0);
  cv::Mat averaged;
  cv::resize(fine_out.image, averaged, cv::Size(80, 60), 0, 0, cv::INTER_AREA);
  cv::Mat diff;
  cv::absdiff(out.image, averaged, diff);
  EXPECT_LT(cv::norm(diff, cv::NORM_INF), 257.0 * 1.0);  // within a grey level everywhere (both round)
  // The depth is still the pixel centre's: the plain camera's.
  io.supersample = 1;
  const Renderer::Output plain = Renderer(*world, cam, io).Render(pose, 0, 1);
  EXPECT_EQ(cv::norm(out.depth, plain.depth, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(out.image, plain.image, cv::NORM_L1) / out.image.total(), 257.0 * 0.3);  // a different image
}

TEST(Renderer, GammaAndTheUnfilteredTexture) {
  const auto world = SmallWorld();
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(160, 120, 60);
  const Rigid3d pose = Rigid3d(EnuFromNed(), {0, 0, world->HeightAt(0, 0) + 250}) * CamFromBodyTilted(0).Inverse();
  ImageOptions io;
  io.noise_sigma = 0;
  const cv::Mat linear = Renderer(*world, cam, io).Render(pose, 0, 1).image;
  io.gamma = 2.2;
  const cv::Mat g = Renderer(*world, cam, io).Render(pose, 0, 1).image;
  int checked = 0;
  for (int v = 0; v < 120; v += 7)
    for (int u = 0; u < 160; u += 9) {
      const double lin = linear.at<uint8_t>(v, u);
      if (lin < 20) continue;  // x^(1/2.2) amplifies the linear image's rounding near black
      EXPECT_NEAR(g.at<uint8_t>(v, u), 255 * std::pow(lin / 255, 1 / 2.2), 1.5) << u << "," << v;
      ++checked;
    }
  EXPECT_GT(checked, 200);
  // From 250 m a 160-pixel camera's pixel covers 1.8 m of 0.25 m texture: read
  // unfiltered it aliases, so neighbouring pixels differ far more.
  io.gamma = 1;
  io.texture_filter = "bilinear";
  const cv::Mat aliased = Renderer(*world, cam, io).Render(pose, 0, 1).image;
  auto roughness = [](const cv::Mat& im) {
    cv::Mat dx;
    cv::Sobel(im, dx, CV_32F, 1, 0);
    cv::Scalar m, sd;
    cv::meanStdDev(dx, m, sd);
    return sd[0];
  };
  EXPECT_GT(roughness(aliased), 1.3 * roughness(linear));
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
  o = {};
  o.supersample = 5;
  EXPECT_NE(o.Validate().message().find("image.supersample must be in [1, 4], got 5"), std::string::npos);
  o = {};
  o.texture_filter = "nearest";
  EXPECT_NE(o.Validate().message().find("image.texture_filter must be trilinear or bilinear, got 'nearest'"), std::string::npos);
  o = {};
  o.gamma = 0;
  EXPECT_NE(o.Validate().message().find("image.gamma"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::sim
