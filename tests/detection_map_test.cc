// Target detections reach the map: a board seen by a camera, detected,
// located in the world with the depth, and counted in the map block under it.
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "map/elevation_map.h"
#include "map/test_points.h"
#include "modules/detection/target_detector.h"
#include "sim/target_paste.h"

namespace touchdown {
namespace {

TEST(DetectionIntoMap, LocatedDetectionsCountInTheBlockUnderTheTarget) {
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  sim::TargetViewOptions vo;
  vo.min_square_px = vo.max_square_px = 14;
  std::mt19937_64 rng(3);
  const auto view = sim::RandomTargetView(cam, vo, rng);
  ASSERT_TRUE(view.has_value());
  cv::Mat img(480, 640, CV_8U);
  cv::randn(img, 128, 20);
  cv::GaussianBlur(img, img, cv::Size(0, 0), 2.0);
  sim::PasteTarget(*view, vo, 30, 220, &img);
  // Depth of the ground plane z = 0 (the board lies on it).
  cv::Mat depth(480, 640, CV_32F);
  for (int v = 0; v < 480; ++v)
    for (int u = 0; u < 640; ++u) {
      const Eigen::Vector3d ray = view->world_from_cam.R * cam.Unproject(Eigen::Vector2d(u, v));
      depth.at<float>(v, u) = static_cast<float>(-view->world_from_cam.t.z() / ray.z());
    }
  const detection::TargetDetector det{detection::DetectorOptions{}};
  auto d = det.Detect(img);
  ASSERT_TRUE(d.ok() && d->found);
  const auto w = detection::LocateInWorld(*d, depth, cam, view->world_from_cam);
  ASSERT_TRUE(w.has_value());
  EXPECT_LT(w->head<2>().norm(), 0.5);  // the board centre is the world origin

  map::ElevationMap m{map::MapOptions{}};
  ASSERT_TRUE(m.Insert(map::testing::SurfacePoints(-30, -30, 30, 30, 0.25, 0.02, [](double, double) { return 0.0; }), 0).ok());
  m.AddTargetDetection(w->head<2>(), static_cast<float>(d->quality));
  m.AddTargetDetection(w->head<2>(), static_cast<float>(d->quality));
  const map::Block* b = m.Find(m.KeyOf(w->x(), w->y()));
  ASSERT_NE(b, nullptr);
  const map::LevelStats s = b->levels[0].Stats();
  EXPECT_DOUBLE_EQ(s.target_count, 2.0);
  EXPECT_NEAR(s.target_quality, 2 * d->quality, 1e-5);
}

}  // namespace
}  // namespace touchdown
