#include "modules/detection/target_detector.h"

#include <cmath>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "sim/renderer.h"
#include "sim/target_paste.h"
#include "sim/world.h"

namespace touchdown::detection {
namespace {

const PinholeCamera& Camera() {
  static const PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  return cam;
}

// A small procedural world, rendered from above: realistic target-free terrain.
const sim::World& TestWorld() {
  static const std::unique_ptr<sim::World> w = [] {
    sim::WorldOptions o;
    o.size_east_m = o.size_north_m = 300;
    o.seed = 3;
    auto b = sim::World::Build(o);
    EXPECT_TRUE(b.ok()) << b.status().message();
    return std::move(*b);
  }();
  return *w;
}

Rigid3d Nadir(double x, double y, double z, double yaw) {
  Eigen::Matrix3d nadir;
  nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  return Rigid3d(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * nadir, Eigen::Vector3d(x, y, z));
}

cv::Mat Terrain(int k) {
  const sim::World& w = TestWorld();
  sim::ImageOptions io;
  io.noise_sigma = 2;
  const sim::Renderer r(w, Camera(), io);
  const double x = -60 + 40 * (k % 4), y = -50 + 35 * (k / 4 % 4);
  return r.Render(Nadir(x, y, w.HeightAt(x, y) + 50 + 15 * (k % 3), 0.7 * k), 0, static_cast<uint64_t>(k)).image;
}

// A view of the board with the given centre scale, yaw and tilt (deterministic, via the random
// generator with the ranges pinned), pasted into terrain k.
struct Scene {
  cv::Mat image;
  sim::TargetView view;
};
Scene WithTarget(int k, double square_px, double tilt_deg, uint64_t seed, double occlude = 0) {
  sim::TargetViewOptions vo;
  vo.min_square_px = vo.max_square_px = square_px;
  vo.max_tilt_deg = tilt_deg;
  std::mt19937_64 rng(seed);
  Scene s;
  auto v = sim::RandomTargetView(Camera(), vo, rng);
  EXPECT_TRUE(v.has_value());
  s.view = *v;
  s.image = Terrain(k);
  sim::PasteTarget(s.view, vo, 35, 215, &s.image, occlude);
  cv::GaussianBlur(s.image, s.image, cv::Size(0, 0), 0.7);
  return s;
}

TEST(TargetDetector, FindsTheBoardAtTheRightPlaceAcrossScalesRotationsAndTilts) {
  const TargetDetector det{DetectorOptions{}};
  int k = 0;
  for (double sq : {6.5, 10.0, 17.0, 28.0, 40.0})
    for (double tilt : {0.0, 20.0})
      for (uint64_t seed : {11u, 12u}) {  // seeds vary the yaw and image position
        const Scene s = WithTarget(k++, sq, tilt, seed + static_cast<uint64_t>(sq));
        auto d = det.Detect(s.image);
        ASSERT_TRUE(d.ok()) << d.status().message();
        EXPECT_TRUE(d->found) << "square " << sq << " px, tilt " << tilt << ", score " << d->score;
        EXPECT_LT((d->px - s.view.centre_px).norm(), std::max(0.5, 0.06 * sq))
            << "square " << sq << " tilt " << tilt << " at " << d->px.transpose() << " truth " << s.view.centre_px.transpose();
        EXPECT_EQ(d->inliers, 25);
        EXPECT_NEAR(d->score, 25, 0.6);
      }
}

TEST(TargetDetector, NothingOnTargetFreeTerrain) {
  const TargetDetector det{DetectorOptions{}};
  for (int k = 0; k < 6; ++k) {
    auto d = det.Detect(Terrain(k));
    ASSERT_TRUE(d.ok());
    EXPECT_FALSE(d->found) << "terrain " << k << " score " << d->score;
    EXPECT_LT(d->score, det.options().tau);
  }
}

TEST(TargetDetector, QuarterOfTheBoardCoveredIsStillFoundWithWorseQuality) {
  const TargetDetector det{DetectorOptions{}};
  const Scene clean = WithTarget(1, 14, 10, 21), covered = WithTarget(1, 14, 10, 21, 0.25);
  auto a = det.Detect(clean.image), b = det.Detect(covered.image);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE(a->found);
  ASSERT_TRUE(b->found) << "score " << b->score;
  EXPECT_LT(b->inliers, 25);
  EXPECT_GE(b->inliers, 15);
  EXPECT_LT((b->px - covered.view.centre_px).norm(), 14 * 1.2);  // the median of what is visible
  // Quality orders confidence: the complete board is the more confident (lower) detection.
  EXPECT_LT(a->quality, b->quality);
  EXPECT_LT(a->quality, 0.05);
}

TEST(TargetDetector, QualityRisesAsTheScoreFallsShortOfAFullBoard) {
  const TargetDetector det{DetectorOptions{}};
  double last = -1;
  for (double occ : {0.0, 0.15, 0.3}) {
    auto d = det.Detect(WithTarget(2, 18, 0, 5, occ).image);
    ASSERT_TRUE(d.ok());
    EXPECT_GT(d->quality, last) << "occlusion " << occ;
    last = d->quality;
  }
}

TEST(TargetDetector, PruningReturnsTheSameBestHomographyAsExhaustiveSearch) {
  DetectorOptions pruned_o;
  pruned_o.tau = 0;  // always report the best hypothesis
  DetectorOptions exhaustive_o = pruned_o;
  exhaustive_o.prune = false;
  const TargetDetector pruned(pruned_o), exhaustive(exhaustive_o);
  const std::vector<cv::Mat> images = {WithTarget(0, 9, 15, 31).image, WithTarget(3, 25, 5, 32).image, Terrain(4), Terrain(5)};
  for (size_t i = 0; i < images.size(); ++i) {
    auto a = pruned.Detect(images[i]), b = exhaustive.Detect(images[i]);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->best_level, b->best_level) << i;
    EXPECT_EQ(a->best_seed, b->best_seed) << i;
    EXPECT_DOUBLE_EQ(a->score, b->score) << i;
    EXPECT_LT((a->lattice_to_image - b->lattice_to_image).norm(), 1e-9) << i;
    EXPECT_EQ(a->hypotheses, b->hypotheses);
    if (i < 2) {
      EXPECT_GT(a->pruned, a->hypotheses / 2) << i;  // with a board, most hypotheses stop early
    }
    EXPECT_EQ(b->pruned, 0);
  }
  // And with the acceptance threshold pruning too: the same answer whenever one is accepted.
  DetectorOptions tau_o;
  const TargetDetector with_tau(tau_o);
  auto a = with_tau.Detect(images[0]), b = exhaustive.Detect(images[0]);
  ASSERT_TRUE(a->found);
  EXPECT_DOUBLE_EQ(a->score, b->score);
}

TEST(TargetDetector, MotionStampRectifiesToTheGroundAndFindsTheBoard) {
  const TargetDetector det{DetectorOptions{}};
  const Scene s = WithTarget(6, 12, 20, 41);
  GroundStamp stamp{Camera(), s.view.world_from_cam, 0.0};
  auto d = det.Detect(s.image, &stamp);
  ASSERT_TRUE(d.ok());
  ASSERT_TRUE(d->found) << d->score;
  EXPECT_LT((d->px - s.view.centre_px).norm(), 1.0);
  EXPECT_EQ(d->inliers, 25);
  // A stamp that puts the ground twice as far away expects half-size squares: the board does not fit.
  GroundStamp wrong = stamp;
  wrong.ground_z_m = -stamp.world_from_cam.t.z();
  auto w = det.Detect(s.image, &wrong);
  ASSERT_TRUE(w.ok());
  EXPECT_FALSE(w->found);
}

TEST(TargetDetector, LocatesTheDetectionInTheWorldFromDepth) {
  const TargetDetector det{DetectorOptions{}};
  const Scene s = WithTarget(7, 15, 0, 51);
  auto d = det.Detect(s.image);
  ASSERT_TRUE(d.ok() && d->found);
  // Depth of the board plane z = 0 seen by the view's camera.
  cv::Mat depth(Camera().height(), Camera().width(), CV_32F);
  const Rigid3d& wc = s.view.world_from_cam;
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const Eigen::Vector3d ray = wc.R * Camera().Unproject(Eigen::Vector2d(u, v));
      depth.at<float>(v, u) = static_cast<float>(-wc.t.z() / ray.z());
    }
  const auto w = LocateInWorld(*d, depth, Camera(), wc);
  ASSERT_TRUE(w.has_value());
  EXPECT_LT(w->head<2>().norm(), 0.25);  // board centre at the origin; within a quarter square
  EXPECT_NEAR(w->z(), 0.0, 0.05);
  cv::Mat unknown(depth.size(), CV_32F, cv::Scalar(std::nan("")));
  EXPECT_FALSE(LocateInWorld(*d, unknown, Camera(), wc).has_value());
}

TEST(TargetDetector, BadImagesAreErrorsOrNotFoundNeverACrash) {
  const TargetDetector det{DetectorOptions{}};
  EXPECT_NE(det.Detect(cv::Mat()).status().message().find("empty"), std::string::npos);
  EXPECT_NE(det.Detect(cv::Mat(100, 100, CV_8UC3, cv::Scalar(9, 9, 9))).status().message().find("single-channel"), std::string::npos);
  EXPECT_FALSE(det.Detect(cv::Mat(100, 100, CV_32F, cv::Scalar(1))).ok());
  for (const cv::Mat& m : {cv::Mat(5, 7, CV_8U, cv::Scalar(0)), cv::Mat(480, 640, CV_8U, cv::Scalar(255)),
                           cv::Mat(480, 640, CV_16U, cv::Scalar(65535))}) {
    auto d = det.Detect(m);
    ASSERT_TRUE(d.ok()) << d.status().message();
    EXPECT_FALSE(d->found);
  }
  DetectorOptions small;
  small.max_pixels = 1000;
  EXPECT_NE(TargetDetector(small).Detect(cv::Mat(40, 40, CV_8U, cv::Scalar(3))).status().message().find("limit"), std::string::npos);
}

TEST(TargetDetector, GravelWithThousandsOfCornersIsBoundedAndFalseFree) {
  const TargetDetector det{DetectorOptions{}};
  cv::RNG rng(7);
  for (int k = 0; k < 3; ++k) {
    cv::Mat gravel(480, 640, CV_8U);
    rng.fill(gravel, cv::RNG::UNIFORM, 0, 256);
    if (k > 0) cv::GaussianBlur(gravel, gravel, cv::Size(0, 0), 0.6 * k);
    auto d = det.Detect(gravel);
    ASSERT_TRUE(d.ok());
    EXPECT_FALSE(d->found) << "gravel " << k << " score " << d->score;
    EXPECT_LE(d->corners, 3 * det.options().max_corners);  // per-level cap
    EXPECT_LT(d->hypotheses, 3 * det.options().max_corners * 28 + 10);
  }
}

TEST(DetectorOptions, ValidationNamesTheProblem) {
  DetectorOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.tau = 30;
  EXPECT_NE(o.Validate().message().find("tau"), std::string::npos);
  o = DetectorOptions{};
  o.target.squares_x = 2;
  EXPECT_NE(o.Validate().message().find("squares"), std::string::npos);
  o = DetectorOptions{};
  o.min_square_px = 50;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace touchdown::detection
