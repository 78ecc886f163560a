#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include <gtest/gtest.h>

#include "calib/chessboard_calibration.h"
#include "calib/rotation_calibration.h"
#include "modules/common/pose.h"
#include "sim/calib_scene.h"
#include "sim/trajectory.h"

namespace touchdown::calib {
namespace {
namespace fs = std::filesystem;

Eigen::Matrix3d Rot(double x, double y, double z) {
  return (Eigen::AngleAxisd(z * kRadPerDeg, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(y * kRadPerDeg, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(x * kRadPerDeg, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// Roll/pitch/yaw noise of sigma_deg per axis, as a unit reports it.
Eigen::Matrix3d Noisy(const Eigen::Matrix3d& R, double sigma_deg, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, sigma_deg * kRadPerDeg);
  double r, p, y;
  RollPitchYawFromNedFromBody(R, &r, &p, &y);
  return NedFromBody(r + n(rng), p + n(rng), y + n(rng));
}

TEST(UnitToUnit, RecoversRotationWithin0p1DegFrom200NoisyPairs) {
  const Eigen::Matrix3d a_from_b = Rot(3, -2, 90);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Matrix3d> ra, rb;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Matrix3d world_from_a = NedFromBody(0.35 * u(rng), 0.3 * u(rng), M_PI * u(rng));
    ra.push_back(Noisy(world_from_a, 0.2, rng));
    rb.push_back(Noisy(world_from_a * a_from_b, 0.2, rng));
  }
  // Five gross outliers (a glitching unit).
  for (int k = 0; k < 5; ++k) rb[k] = rb[k] * Rot(0, 0, 20);
  auto c = CalibrateUnitToUnit(ra, rb, {});
  ASSERT_TRUE(c.ok()) << c.status().message();
  const double err = RotationAngleDeg(c->R, a_from_b);
  std::printf("unit-to-unit: error %.4f deg, %d used, %d rejected, residual %.3f deg RMS\n", err, c->pairs_used, c->pairs_rejected, c->residual_deg_rms);
  EXPECT_LT(err, 0.1);
  EXPECT_GE(c->pairs_rejected, 5);
  EXPECT_LT(c->residual_deg_rms, 0.6);
}

TEST(UnitToUnit, TooFewPairsIsAnError) {
  std::vector<Eigen::Matrix3d> r(3, Eigen::Matrix3d::Identity());
  auto c = CalibrateUnitToUnit(r, r, {});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("too few time-matched pairs"), std::string::npos);
}

TEST(Homography, NormalisedDltRecoversAPureRotation) {
  const Eigen::Matrix3d R = Rot(4, -6, 10);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  std::vector<Eigen::Vector2d> x1, x2;
  for (int k = 0; k < 30; ++k) {
    const Eigen::Vector3d d(u(rng), u(rng), 1);
    x1.push_back(d.head<2>());
    x2.push_back((R * d).hnormalized());
  }
  auto H = HomographyDlt(x1, x2);
  ASSERT_TRUE(H.ok());
  EXPECT_LT(RotationAngleDeg(RotationFromHomography(*H), R), 1e-5);
  EXPECT_LT(RotationAngleDeg(RotationFromHomography(-3.0 * *H), R), 1e-5);  // scale and sign free
  EXPECT_FALSE(HomographyDlt({x1.begin(), x1.begin() + 3}, {x2.begin(), x2.begin() + 3}).ok());
}

// A rig rotating in front of a board: views of its corners with pixel noise,
// and the unit's attitude. Returns views + attitudes for CalibrateCameraToGpsIns.
struct Rig {
  std::vector<BoardView> views;
  std::vector<AttitudeSample> attitudes;
  PinholeCamera camera = PinholeCamera::FromHorizontalFov(640, 480, 60, Distortion{-0.1, 0.03, 0, 0, 0});
  Eigen::Matrix3d cam_from_body = sim::CamFromBodyTilted(0).R * Rot(1.5, -0.8, 2.2);
};
Rig MakeRig(int views, double corner_noise_px, bool single_axis, double attitude_sigma_deg, int cols = 9, int rows = 6) {
  Rig rig;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> n(0, corner_noise_px);
  const Eigen::Matrix3d body_from_cam = rig.cam_from_body.transpose();
  for (int k = 0; k < views; ++k) {
    const Eigen::Matrix3d world_from_cam = single_axis ? Rot(0, 9 * u(rng), 0) : Rot(9 * u(rng), 9 * u(rng), 9 * u(rng));
    BoardView v;
    v.t_s = 10 + 2.0 * k;
    for (int j = 0; j < rows; ++j)
      for (int i = 0; i < cols; ++i) {
        const Eigen::Vector3d X(-0.4 + 0.1 * i, -0.25 + 0.1 * j, 2.5);  // board corners in the world
        const auto p = rig.camera.Project(world_from_cam.transpose() * X);
        v.corners_px.push_back(*p + Eigen::Vector2d(n(rng), n(rng)));
      }
    rig.views.push_back(v);
    std::mt19937_64 arng(100 + k);
    rig.attitudes.push_back({v.t_s + 0.004, Noisy(world_from_cam * body_from_cam.transpose(), attitude_sigma_deg, arng)});
  }
  return rig;
}

TEST(CameraToGpsIns, RecoversRotationWithin0p2DegFrom40ViewsAt0p3PxNoise) {
  const Rig rig = MakeRig(40, 0.3, false, 0.05);
  auto c = CalibrateCameraToGpsIns(rig.views, rig.camera, rig.attitudes, {});
  ASSERT_TRUE(c.ok()) << c.status().message();
  const double err = RotationAngleDeg(c->R.transpose(), rig.cam_from_body);
  std::printf("camera-to-GPS/INS: error %.4f deg over %d pairs, residual %.3f deg RMS\n", err, c->pairs_used, c->residual_deg_rms);
  EXPECT_LT(err, 0.2);
}

TEST(CameraToGpsIns, DegenerateMotionIsAnError) {
  const Rig rig = MakeRig(20, 0.0, /*single_axis=*/true, 0.0);
  auto c = CalibrateCameraToGpsIns(rig.views, rig.camera, rig.attitudes, {});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("degenerate motion"), std::string::npos) << c.status().message();
}

TEST(CameraToGpsIns, TooFewCommonCornersOrTimeMatchesAreErrors) {
  Rig rig = MakeRig(20, 0.3, false, 0.05, 3, 3);  // 9 corners < 10
  auto c = CalibrateCameraToGpsIns(rig.views, rig.camera, rig.attitudes, {});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("no view pair has 10 common chessboard corners"), std::string::npos) << c.status().message();
  rig = MakeRig(20, 0.3, false, 0.05);
  for (auto& a : rig.attitudes) a.t_s += 5;  // clocks disagree
  c = CalibrateCameraToGpsIns(rig.views, rig.camera, rig.attitudes, {});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("too few time-matched views"), std::string::npos);
}

TEST(AttitudeCsv, ExtraColumnsIgnoredAndBadLinesNamed) {
  const std::string path = (fs::temp_directory_path() / ("td_att_" + std::to_string(::getpid()) + ".csv")).string();
  std::ofstream(path) << "status,timestamp_s,yaw_rad,roll_rad,pitch_rad\nok,1.0,0.5,0.1,0.2\nok,1.1,0.5,0.1\n";
  auto a = ReadAttitudeCsv(path);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("line 3"), std::string::npos) << a.status().message();
  std::ofstream(path) << "status,timestamp_s,yaw_rad,roll_rad,pitch_rad\nok,1.0,0.5,0.1,0.2\nok,1.1,0.5,x,0.2\n";
  a = ReadAttitudeCsv(path);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("line 3"), std::string::npos);
  std::ofstream(path) << "status,timestamp_s,yaw_rad,roll_rad,pitch_rad\nok,1.0,0.5,0.1,0.2\n";
  a = ReadAttitudeCsv(path);
  ASSERT_TRUE(a.ok());
  EXPECT_TRUE((*a)[0].world_from_unit.isApprox(NedFromBody(0.1, 0.2, 0.5), 1e-12));
  std::ofstream(path) << "timestamp_s,roll_rad,pitch_rad\n1,2,3\n";
  a = ReadAttitudeCsv(path);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("no column 'yaw_rad'"), std::string::npos);
  fs::remove(path);
}

TEST(Compose, ChainsVehicleToPlatformToCamera) {
  const Eigen::Matrix3d v_from_p = Rot(1, 2, 3), p_from_c = Rot(-4, 5, 60);
  const Eigen::Vector3d x(0.3, -1, 2);
  EXPECT_TRUE((Compose(v_from_p, p_from_c) * x).isApprox(v_from_p * (p_from_c * x), 1e-12));
}

TEST(Board, ParseAndValidate) {
  auto b = ParseBoard("9x6", 0.1);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->cols, 9);
  EXPECT_EQ(b->rows, 6);
  EXPECT_FALSE(ParseBoard("9by6", 0.1).ok());
  EXPECT_FALSE(ParseBoard("1x6", 0.1).ok());
  EXPECT_FALSE(ParseBoard("9x6", -1).ok());
}

// The rendered session end to end: intrinsics from images, then the
// camera-to-GPS/INS rotation from detected corners.
TEST(CalibSession, IntrinsicsAndCameraToGpsInsFromRenderedImages) {
  const std::string dir = (fs::temp_directory_path() / ("td_calib_" + std::to_string(::getpid()))).string();
  sim::CalibSessionOptions o;
  o.intrinsics_views = 14;
  o.rotation_views = 24;
  o.unit_samples = 20;
  auto truth = sim::WriteCalibSession(o, dir);
  ASSERT_TRUE(truth.ok()) << truth.status().message();
  std::vector<std::string> paths;
  for (const auto& e : fs::directory_iterator(dir + "/intrinsics")) paths.push_back(e.path().string());
  std::sort(paths.begin(), paths.end());
  auto in = CalibrateIntrinsics(paths, {9, 6, 0.1});
  ASSERT_TRUE(in.ok()) << in.status().message();
  const double f_err = std::abs(in->camera.fx() - truth->camera.fx()) / truth->camera.fx();
  std::printf("intrinsics: fx %.3f (truth %.3f, %.3f%%), RMS %.4f px\n", in->camera.fx(), truth->camera.fx(), 100 * f_err, in->rms_px);
  EXPECT_LT(f_err, 0.005);
  EXPECT_LT(in->rms_px, 0.5);
  EXPECT_NEAR(in->camera.distortion().k1, truth->camera.distortion().k1, 0.02);
  // Rotation session through detection.
  std::vector<BoardView> views;
  std::ifstream frames(dir + "/rotation/frames.csv");
  std::string line;
  std::getline(frames, line);
  while (std::getline(frames, line)) {
    const size_t a = line.find(','), b = line.find(',', a + 1);
    BoardView v;
    v.t_s = std::stod(line.substr(a + 1, b - a - 1));
    const auto c = DetectBoard(cv::imread(dir + "/rotation/" + line.substr(b + 1), cv::IMREAD_UNCHANGED), {9, 6, 0.1});
    ASSERT_TRUE(c.has_value()) << line;
    v.corners_px = *c;
    views.push_back(v);
  }
  auto att = ReadAttitudeCsv(dir + "/rotation/gpsins.csv");
  ASSERT_TRUE(att.ok());
  auto c = CalibrateCameraToGpsIns(views, in->camera, *att, {});
  ASSERT_TRUE(c.ok()) << c.status().message();
  const double err = RotationAngleDeg(c->R.transpose(), truth->cam_from_body);
  std::printf("camera-to-GPS/INS from rendered images: error %.4f deg\n", err);
  EXPECT_LT(err, 0.2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace touchdown::calib
