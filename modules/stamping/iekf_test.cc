#include "modules/stamping/iekf.h"

#include <cmath>
#include <iostream>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "modules/stamping/stamping_test_support.h"
#include "sim/trajectory.h"

namespace touchdown::stamping {
namespace {

Rigid3d Noisy(Rigid3d wb, double pos_sigma, double rot_sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  wb.t += pos_sigma * Eigen::Vector3d(n(rng), n(rng), n(rng));
  const Eigen::Vector3d e = rot_sigma * Eigen::Vector3d(n(rng), n(rng), n(rng));
  wb.R = wb.R * Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix();
  return wb;
}

// Seed 4.6: a shallow screw over 85 features that stay in view, feature and
// GPS/INS measurements interleaved, every input corrupted by noise.
struct Screw {
  PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  PinholeCamera lens = cam;  // the camera that takes the images (cam is the calibration)
  Rigid3d cam_from_body = sim::CamFromBodyTilted(0);
  double wobble_rad = 0.02;  // tilt amplitude
  std::vector<Eigen::Vector3d> points;
  std::mt19937_64 rng{11};
  Screw() {
    std::uniform_real_distribution<double> r(0, 20), a(0, 2 * M_PI), h(-5, 5);
    for (int i = 0; i < 85; ++i) {
      const double rr = r(rng), aa = a(rng);
      points.emplace_back(rr * std::cos(aa), rr * std::sin(aa), h(rng));
    }
  }
  // Radius 15 m around the origin, 100 m up rising 4 m, turning 180 degrees in 20 s (2.4 m/s).
  Rigid3d WorldFromCam(double t) const {
    const double th = 0.5 * M_PI * t / 10;
    return sim::LookingDown(Eigen::Vector3d(15 * std::cos(th), 15 * std::sin(th), 100 + 0.2 * t), th, wobble_rad * std::sin(0.7 * t));
  }
  Rigid3d WorldFromBody(double t) const { return WorldFromCam(t) * cam_from_body; }
  tracking::TrackedFrame Observe(uint64_t k, double t, double px_sigma, std::vector<Eigen::Vector2d>* clean = nullptr) {
    std::normal_distribution<double> n(0, px_sigma);
    tracking::TrackedFrame f;
    f.frame_index = k;
    f.timestamp = Timestamp::FromSeconds(t);
    const Rigid3d cw = WorldFromCam(t).Inverse();
    if (clean) clean->clear();
    for (size_t i = 0; i < points.size(); ++i) {
      const auto px = lens.Project(cw * points[i]);
      if (!px || !cam.InImage(*px)) continue;
      tracking::Observation o;
      o.track_id = i + 1;
      o.px = *px + Eigen::Vector2d(n(rng), n(rng));
      o.xy = cam.Unproject(o.px).head<2>();
      f.features.push_back(o);
      if (clean) clean->push_back(*px);
    }
    return f;
  }
};

TEST(Iekf, ScrewTrajectoryHalvesTheGpsInsErrorAndPredictsTheFeatures) {
  Screw s;
  IekfOptions o;
  o.max_features = 85;
  o.initial_depth_m = 100;
  o.gps_position_sigma_m = 1.0;
  o.gps_attitude_sigma_rad = 0.01;
  o.pixel_sigma = 0.5;
  o.angular_accel_sigma = 0.05;  // a smooth screw (the default follows banked turns)
  o.reference_walk_sigma_m = o.reference_walk_sigma_rad = 0;  // the seed's model: one reference all along
  IekfStamper f(o, s.cam, s.cam_from_body, Frame());
  const double fps = 2.5, gps_hz = 33.3;
  const int frames = 50;
  // GPS/INS at its own rate between the frames; the raw baseline is its
  // interpolation to the frame times.
  std::vector<GpsInsSample> gps;
  GpsInsHistory raw(Frame());
  for (int i = 0; i / gps_hz <= frames / fps; ++i) {
    gps.push_back(SampleOf(i / gps_hz, Noisy(s.WorldFromBody(i / gps_hz), 1.0, 0.01, s.rng)));
    ASSERT_TRUE(raw.Add(gps.back()).ok());
  }
  double se = 0, se_gps = 0, re = 0, re_gps = 0, pred_err = 0;
  int counted = 0;
  size_t g_next = 0;
  for (int k = 0; k < frames; ++k) {
    const double t = k / fps;
    for (; g_next < gps.size() && gps[g_next].timestamp.seconds() <= t + 1e-9; ++g_next) ASSERT_TRUE(f.AddGpsIns(gps[g_next]).ok());
    ASSERT_TRUE(f.EvolveTo(t).ok());
    std::vector<Eigen::Vector2d> clean;
    const tracking::TrackedFrame tf = s.Observe(static_cast<uint64_t>(k), t, 0.5, &clean);
    ASSERT_EQ(tf.features.size(), 85u);  // every feature stays in view (seed 4.6)
    if (k == frames - 1) {  // seed fig. 4.5: predicted features on the last frame against the noiseless ones
      double e = 0;
      for (size_t i = 0; i < tf.features.size(); ++i) {
        const auto p = f.PredictPixel(tf.features[i].track_id);
        ASSERT_TRUE(p.has_value());
        e += (*p - clean[i]).norm();
      }
      pred_err = e / static_cast<double>(tf.features.size());
    }
    const StampResult r = f.AddFrame(tf);
    ASSERT_TRUE(r.ok) << k << " " << r.status;
    if (k < 10) continue;  // the filter converges from its arbitrary depths
    const Rigid3d truth = s.WorldFromCam(t);
    const Rigid3d g = *raw.WorldFromBodyAt(t) * s.cam_from_body.Inverse();
    se += (r.world_from_cam.t - truth.t).squaredNorm();
    se_gps += (g.t - truth.t).squaredNorm();
    re += std::pow(RotationAngleDeg(r.world_from_cam.R, truth.R), 2);
    re_gps += std::pow(RotationAngleDeg(g.R, truth.R), 2);
    ++counted;
  }
  const double pos = std::sqrt(se / counted), pos_gps = std::sqrt(se_gps / counted);
  const double rot = std::sqrt(re / counted), rot_gps = std::sqrt(re_gps / counted);
  std::cout << "iekf screw: pos rmse " << pos << " m (GPS/INS " << pos_gps << "), rot rmse " << rot << " deg (GPS/INS " << rot_gps
            << "), last-frame prediction " << pred_err << " px\n";
  EXPECT_LT(pos, 0.5 * pos_gps);
  EXPECT_LT(rot, 0.5 * rot_gps);
  EXPECT_LT(pred_err, 5.0);  // the tracker's search window is 21 px
  EXPECT_EQ(f.main_features(), 85);
  // Depths converged: the features in the world lie within 5 % of the 100 m range of the truth.
  std::vector<double> ze;
  for (const auto& e : f.Features()) ze.push_back((e.world - s.points[e.track_id - 1]).norm());
  std::sort(ze.begin(), ze.end());
  EXPECT_LT(ze[ze.size() / 2], 5.0);
}

// With the poses pinned by near-perfect GPS/INS, the feature depths are a
// pure triangulation: their errors must agree with their claimed sigmas.
TEST(Iekf, TriangulatedDepthsAgreeWithTheirSigmas) {
  Screw s;
  IekfOptions o;
  o.max_features = 85;
  o.initial_depth_m = 100;
  o.gps_position_sigma_m = 0.02;
  o.gps_attitude_sigma_rad = 2e-4;
  o.mount_rotation_sigma_rad = 1e-6;
  o.mount_translation_sigma_m = 1e-6;
  o.reference_walk_sigma_m = o.reference_walk_sigma_rad = 0;  // the reference pinned too
  o.pixel_sigma = 0.5;
  IekfStamper f(o, s.cam, s.cam_from_body, Frame());
  for (int k = 0; k < 40; ++k) {
    const double t = k / 2.5;
    for (double tg = std::max(0.0, t - 0.36); tg <= t + 1e-9; tg += 0.04) {
      ASSERT_TRUE(f.AddGpsIns(SampleOf(tg, Noisy(s.WorldFromBody(tg), 0.02, 2e-4, s.rng))).ok());
    }
    const StampResult rr = f.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.5));
    ASSERT_TRUE(rr.ok);
    if (k % 5 != 4) continue;
    const Rigid3d cam0 = s.WorldFromCam(0).Inverse();
    int within = 0;
    double nees = 0;
    const auto fe = f.Features();
    for (const auto& e : fe) {
      const double truth = (cam0 * s.points[e.track_id - 1]).z();
      const double z = (e.depth_m - truth) / e.depth_sigma_m;
      nees += z * z;
      within += std::abs(z) <= 3;
    }
    std::cout << "frame " << k << ": depth NEES " << nees / fe.size() << ", within 3 sigma " << within << "/" << fe.size() << "\n";
    EXPECT_GE(within, static_cast<int>(0.9 * fe.size()));
  }
}

TEST(Iekf, LongFlightPromotesSubfiltersRecentersAndBeatsRawGpsIns) {
  Synthetic s;  // 120 m up, 8 m/s east: every feature leaves the view within about 25 s
  IekfOptions o;
  o.initial_depth_m = 100;
  IekfStamper f(o, s.cam, s.cam_from_body, Frame());
  GpsInsHistory raw(Frame());
  const double fps = 2.5, dt_gps = 1 / 33.3;
  const int frames = 120;
  std::vector<GpsInsSample> gps;
  for (int i = 0; i * dt_gps <= frames / fps + 1; ++i) {
    gps.push_back(SampleOf(i * dt_gps, Noisy(s.WorldFromBody(i * dt_gps), 3.0, 0.02, s.rng)));
    ASSERT_TRUE(raw.Add(gps.back()).ok());
  }
  double se = 0, se_gps = 0, re = 0, re_gps = 0;
  int counted = 0;
  size_t g_next = 0;
  for (int k = 0; k < frames; ++k) {
    const double t = k / fps;
    for (; g_next < gps.size() && gps[g_next].timestamp.seconds() <= t + 1e-9; ++g_next) ASSERT_TRUE(f.AddGpsIns(gps[g_next]).ok());
    ASSERT_TRUE(f.EvolveTo(t).ok());
    const StampResult r = f.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.5));
    ASSERT_TRUE(r.ok) << k << " " << r.status;
    ASSERT_TRUE(r.world_from_cam.IsFinite());
    if (k < 20) continue;
    const Rigid3d truth = s.WorldFromCam(t);
    const auto g = raw.WorldFromBodyAt(t);
    ASSERT_TRUE(g.has_value());
    const Rigid3d gc = *g * s.cam_from_body.Inverse();
    se += (r.world_from_cam.t - truth.t).squaredNorm();
    se_gps += (gc.t - truth.t).squaredNorm();
    re += std::pow(RotationAngleDeg(r.world_from_cam.R, truth.R), 2);
    re_gps += std::pow(RotationAngleDeg(gc.R, truth.R), 2);
    ++counted;
  }
  const auto& c = f.counters();
  const double pos = std::sqrt(se / counted), pos_gps = std::sqrt(se_gps / counted);
  const double rot = std::sqrt(re / counted), rot_gps = std::sqrt(re_gps / counted);
  std::cout << "iekf long flight: pos rmse " << pos << " m (GPS/INS " << pos_gps << "), rot rmse " << rot << " deg (GPS/INS "
            << rot_gps << "); promoted " << c.promoted << ", recenterings " << c.recenterings << ", gated " << c.gated << "\n";
  EXPECT_GT(c.promoted, 40u);
  EXPECT_GE(c.recenterings, 2u);
  EXPECT_LT(pos, 0.5 * pos_gps);
  EXPECT_LT(rot, 0.5 * rot_gps);
}

TEST(Iekf, RecenteringLeavesTheWorldPoseAndPointsWhereTheyWere) {
  Screw s;
  IekfOptions o;
  o.max_features = 85;
  o.initial_depth_m = 100;
  o.angular_accel_sigma = 0.05;
  IekfStamper f(o, s.cam, s.cam_from_body, Frame());
  for (int k = 0; k < 30; ++k) {
    const double t = k / 2.5;
    for (int j = 12; j >= 0; --j) {
      if (k > 0 || j == 0) {
        ASSERT_TRUE(f.AddGpsIns(SampleOf(t - j * 0.03, s.WorldFromBody(t - j * 0.03))).ok());
      }
    }
    ASSERT_TRUE(f.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.3)).ok);
  }
  const IekfStamper twin = f;  // the same filter, not recentred
  const Rigid3d before = *f.WorldFromCam();
  const auto pts = f.Points();
  f.Recenter();
  const Rigid3d after = *f.WorldFromCam();
  EXPECT_LT((before.t - after.t).norm(), 1e-9);
  EXPECT_LT(RotationAngleDeg(before.R, after.R), 1e-5);  // acos resolution
  const auto pts2 = f.Points();
  ASSERT_EQ(pts.size(), pts2.size());
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_LT((pts[i] - pts2[i]).norm(), 1e-8);
  // And it keeps filtering from the new reference as the twin does from the old one.
  IekfStamper other = twin;
  const double t = 30 / 2.5;
  const GpsInsSample g = SampleOf(t, s.WorldFromBody(t));
  const tracking::TrackedFrame tf = s.Observe(30, t, 0.3);
  ASSERT_TRUE(f.AddGpsIns(g).ok());
  ASSERT_TRUE(other.AddGpsIns(g).ok());
  const StampResult r = f.AddFrame(tf), r2 = other.AddFrame(tf);
  ASSERT_TRUE(r.ok && r2.ok);
  std::cout << "recentred vs not, one frame on: " << (r.world_from_cam.t - r2.world_from_cam.t).norm() << " m, "
            << RotationAngleDeg(r.world_from_cam.R, r2.world_from_cam.R) << " deg (pose error " << (r2.world_from_cam.t - s.WorldFromCam(t).t).norm() << " m)\n";
  EXPECT_LT((r.world_from_cam.t - r2.world_from_cam.t).norm(), 0.02);
  EXPECT_LT(RotationAngleDeg(r.world_from_cam.R, r2.world_from_cam.R), 0.01);
}

TEST(Iekf, FocalLengthRandomWalkRecoversAMiscalibratedFocalLength) {
  Screw s;
  Eigen::Matrix3d K = s.cam.K();
  K(0, 0) *= 1.03;
  K(1, 1) *= 1.03;
  s.lens = PinholeCamera(640, 480, K);  // the lens is 3 % longer than calibrated
  s.wobble_rad = 0.1;  // tilting against a precise INS attitude is what makes f observable
  IekfOptions o;
  o.max_features = 85;
  o.initial_depth_m = 100;
  o.angular_accel_sigma = 0.05;
  o.estimate_focal = true;
  o.gps_position_sigma_m = 0.3;
  o.gps_attitude_sigma_rad = 0.001;
  IekfStamper f(o, s.cam, s.cam_from_body, Frame());
  size_t g = 0;
  std::vector<GpsInsSample> gps;
  for (int i = 0; i / 33.3 <= 100 / 2.5; ++i) gps.push_back(SampleOf(i / 33.3, Noisy(s.WorldFromBody(i / 33.3), 0.3, 0.001, s.rng)));
  for (int k = 0; k < 100; ++k) {
    const double t = k / 2.5;
    for (; g < gps.size() && gps[g].timestamp.seconds() <= t + 1e-9; ++g) ASSERT_TRUE(f.AddGpsIns(gps[g]).ok());
    ASSERT_TRUE(f.AddFrame(s.Observe(static_cast<uint64_t>(k), t, 0.3)).ok);
  }
  std::cout << "focal: calibrated " << s.cam.fx() << " px, true " << K(0, 0) << " px, estimated " << f.focal_px() << " px\n";
  EXPECT_NEAR(f.focal_px(), K(0, 0), 0.01 * K(0, 0));  // within 1 % of the truth, from 3 % off
}

TEST(Iekf, BadInputIsRefusedAndNamed) {
  Screw s;
  IekfStamper f(IekfOptions{}, s.cam, s.cam_from_body, Frame());
  tracking::TrackedFrame tf = s.Observe(0, 1.0, 0);
  EXPECT_FALSE(f.AddFrame(tf).ok);  // no GPS/INS yet: no pose rather than a guess
  ASSERT_TRUE(f.AddGpsIns(SampleOf(1.0, s.WorldFromBody(1.0))).ok());
  ASSERT_TRUE(f.AddFrame(tf).ok);
  GpsInsSample nan = SampleOf(1.1, s.WorldFromBody(1.1));
  nan.roll_rad = NAN;
  EXPECT_FALSE(f.AddGpsIns(nan).ok());
  EXPECT_FALSE(f.AddGpsIns(SampleOf(0.5, s.WorldFromBody(0.5))).ok());  // out of order
  const Status st = f.EvolveTo(0.5);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("older"), std::string::npos);
  // dt = 0 evolution leaves the state alone.
  const Rigid3d p = *f.WorldFromCam();
  ASSERT_TRUE(f.EvolveTo(1.0).ok());
  EXPECT_LT((f.WorldFromCam()->t - p.t).norm(), 1e-12);
  EXPECT_EQ(f.counters().rejected_gps, 2u);
  IekfOptions bad;
  bad.iterations = 0;
  EXPECT_FALSE(bad.Validate().ok());
}

}  // namespace
}  // namespace touchdown::stamping
