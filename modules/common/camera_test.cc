#include "modules/common/camera.h"

#include <opencv2/calib3d.hpp>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace touchdown {
namespace {

PinholeCamera DistortedCamera() {
  Eigen::Matrix3d K;
  K << 520, 0, 322, 0, 515, 241, 0, 0, 1;
  return PinholeCamera(640, 480, K, Distortion{-0.21, 0.06, 0.0012, -0.0008, -0.01});
}

TEST(PinholeCamera, ProjectMatchesOpenCV) {
  const PinholeCamera cam = DistortedCamera();
  ASSERT_TRUE(cam.Validate().ok()) << cam.Validate().message();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 200; ++i) pts.emplace_back(u(rng) * 10, u(rng) * 8, 10 + u(rng));
  cv::Mat K(3, 3, CV_64F), dist = (cv::Mat_<double>(1, 5) << -0.21, 0.06, 0.0012, -0.0008, -0.01);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = cam.K()(r, c);
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist, ref);
  for (size_t i = 0; i < pts.size(); ++i) {
    const auto p = cam.Project({pts[i].x, pts[i].y, pts[i].z});
    ASSERT_TRUE(p.has_value());
    EXPECT_NEAR(p->x(), ref[i].x, 1e-9);
    EXPECT_NEAR(p->y(), ref[i].y, 1e-9);
  }
}

TEST(PinholeCamera, UnprojectInvertsProjectOverTheImage) {
  const PinholeCamera cam = DistortedCamera();
  for (double y = 0; y < 480; y += 37) {
    for (double x = 0; x < 640; x += 41) {
      const Eigen::Vector3d ray = cam.Unproject({x, y});
      EXPECT_DOUBLE_EQ(ray.z(), 1.0);
      const auto back = cam.Project(ray * 7.0);
      ASSERT_TRUE(back.has_value());
      EXPECT_NEAR(back->x(), x, 1e-6);
      EXPECT_NEAR(back->y(), y, 1e-6);
    }
  }
}

TEST(PinholeCamera, UndistortPixelMatchesOpenCV) {
  const PinholeCamera cam = DistortedCamera();
  cv::Mat K(3, 3, CV_64F), dist = (cv::Mat_<double>(1, 5) << -0.21, 0.06, 0.0012, -0.0008, -0.01);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = cam.K()(r, c);
  std::vector<cv::Point2d> in = {{10, 12}, {320, 240}, {600, 450}, {100, 400}}, out;
  cv::undistortPoints(in, out, K, dist, cv::noArray(), K);
  for (size_t i = 0; i < in.size(); ++i) {
    const Eigen::Vector2d u = cam.UndistortPixel({in[i].x, in[i].y});
    EXPECT_NEAR(u.x(), out[i].x, 0.05);  // OpenCV stops after 5 iterations
    EXPECT_NEAR(u.y(), out[i].y, 0.05);
  }
}

TEST(PinholeCamera, BehindTheCameraDoesNotProject) {
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  EXPECT_FALSE(cam.Project({0, 0, -1}).has_value());
  EXPECT_FALSE(cam.Project({0, 0, 0}).has_value());
  EXPECT_NEAR(cam.fx(), 320 / std::tan(M_PI / 6), 1e-9);
}

TEST(PinholeCamera, ValidateNamesTheProblem) {
  EXPECT_TRUE(PinholeCamera::FromHorizontalFov(640, 480, 60).Validate().ok());
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  EXPECT_NE(PinholeCamera(0, 480, K).Validate().message().find("size"), std::string::npos);
  K << -5, 0, 320, 0, 500, 240, 0, 0, 1;
  EXPECT_NE(PinholeCamera(640, 480, K).Validate().message().find("focal"), std::string::npos);
  K << 500, 0, 900, 0, 500, 240, 0, 0, 1;
  EXPECT_NE(PinholeCamera(640, 480, K).Validate().message().find("principal"), std::string::npos);
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  EXPECT_NE(PinholeCamera(640, 480, K, Distortion{5.0, 0, 0, 0, -40}).Validate().message().find("inverted"),
            std::string::npos);
  EXPECT_FALSE(PinholeCamera(640, 480, K, Distortion{NAN, 0, 0, 0, 0}).Validate().ok());
}

}  // namespace
}  // namespace touchdown
