#include "modules/depth/planar_parallax.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <gtest/gtest.h>

#include "sim/noise.h"
#include "sim/renderer.h"
#include "sim/trajectory.h"
#include "sim/world.h"

namespace touchdown::depth {
namespace {

using sim::Grid;
using sim::HeightGrid;

// A tilted plane with Gaussian bumps, textured with fractal noise; an
// optional square untextured patch, and an optional box (8 x 8 m at (20, -10), box_m high).
double Ground(double x, double y) {
  return 0.05 * x + 0.03 * y + 6 * std::exp(-((x - 10) * (x - 10) + (y - 20) * (y - 20)) / (2 * 12 * 12)) +
         4 * std::exp(-((x + 20) * (x + 20) + (y - 60) * (y - 60)) / (2 * 8 * 8));
}
// Rocks for the resolution test: half-ellipsoids 0.5 m tall, 1.2 m across, in a row along the flight.
std::vector<Eigen::Vector2d> Rocks() {
  std::vector<Eigen::Vector2d> r;
  for (int k = 0; k < 8; ++k) r.emplace_back(-6 + 4 * (k % 4), 2 + 5 * (k / 4));
  return r;
}
constexpr double kRockM = 0.5, kRockRadiusM = 0.6;

std::unique_ptr<sim::World> TiltedWorld(bool flat_patch = false, bool box = false, double box_m = 5, bool rocks = false) {
  const int n = rocks ? 3201 : 1601;
  const double s = rocks ? 0.125 : 0.25;
  HeightGrid h(n, n, -200, -200, s);
  Grid<uint8_t> tex(n, n, -200, -200, s);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const double x = h.x(i), y = h.y(j);
      double z = 0.05 * x + 0.03 * y;
      z += 6 * std::exp(-((x - 10) * (x - 10) + (y - 20) * (y - 20)) / (2 * 12 * 12));
      z += 4 * std::exp(-((x + 20) * (x + 20) + (y - 60) * (y - 60)) / (2 * 8 * 8));
      if (box && std::abs(x - 20) < 4 && std::abs(y + 10) < 4) z += box_m;
      if (rocks) {
        for (const Eigen::Vector2d& c : Rocks()) {
          const double r2 = ((x - c.x()) * (x - c.x()) + (y - c.y()) * (y - c.y())) / (kRockRadiusM * kRockRadiusM);
          if (r2 < 1) z += kRockM * std::sqrt(1 - r2);
        }
      }
      h.at(i, j) = static_cast<float>(z);
      double a = 0.5 + 0.22 * sim::Fbm(x / 5, y / 5, 5, 0.65, 3) + 0.1 * sim::Fbm(x / 40, y / 40, 2, 0.5, 4);
      if (flat_patch && std::abs(x - 0) < 6 && std::abs(y - 40) < 6) a = 0.5;
      tex.at(i, j) = static_cast<uint8_t>(std::clamp(255 * a, 0.0, 255.0));
    }
  return sim::World::FromGrids({37, -122, 0}, std::move(h), std::move(tex));
}

struct Flight {
  std::vector<cv::Mat> images;
  std::vector<cv::Mat> depths;
  std::vector<Rigid3d> poses;
};

// Nadir line flight north at 8 m/s, 5 frames/s.
Flight Fly(const sim::World& world, int frames, double agl, double noise = 1.0, double speed = 8,
           int width = 320, int height = 240, double vignetting = 0, double blur_px = 0.5) {
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(width, height, 60);
  sim::ImageOptions io;
  io.noise_sigma = noise;
  io.vignetting = vignetting;
  io.blur_px = blur_px;
  const sim::Renderer r(world, cam, io);
  Flight f;
  for (int k = 0; k < frames; ++k) {
    const double y = -10 + speed * k / 5.0;
    const Eigen::Vector3d c(0, y, world.HeightAt(0, 0) + agl);
    const Rigid3d pose = Rigid3d(EnuFromNed() * NedFromBody(0.002 * k, -0.001 * k, 0), c) * sim::CamFromBodyTilted(0).Inverse();
    const auto out = r.Render(pose, 0, 100 + k);
    f.images.push_back(out.image);
    f.depths.push_back(out.depth);
    f.poses.push_back(pose);
  }
  return f;
}

Eigen::Matrix3d K320() { return PinholeCamera::FromHorizontalFov(320, 240, 60).K(); }

struct Errors {
  double median_rel = 1, coverage = 0, within1 = 0, within2 = 0;
  int n = 0;
};

Errors Evaluate(const PlanarParallax::Estimate& e, const cv::Mat& truth) {
  std::vector<double> rel;
  int w1 = 0, w2 = 0;
  for (int v = 0; v < truth.rows; ++v)
    for (int u = 0; u < truth.cols; ++u) {
      const float z = e.depth.at<float>(v, u);
      if (!std::isfinite(z)) continue;
      const double err = z - truth.at<float>(v, u);
      rel.push_back(std::abs(err) / truth.at<float>(v, u));
      const double sg = e.depth_sigma.at<float>(v, u);
      w1 += std::abs(err) <= sg;
      w2 += std::abs(err) <= 2 * sg;
    }
  Errors out;
  out.n = static_cast<int>(rel.size());
  if (rel.empty()) return out;
  std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
  out.median_rel = rel[rel.size() / 2];
  out.coverage = static_cast<double>(rel.size()) / (truth.rows * truth.cols);
  out.within1 = static_cast<double>(w1) / rel.size();
  out.within2 = static_cast<double>(w2) / rel.size();
  return out;
}

PlanarParallax RunParallax(const Flight& f, int frames, const PlanarParallax::Options& o = {}) {
  PlanarParallax pp(K320(), 320, 240, o);
  const Status s = pp.Reset(f.images[0], f.poses[0], PlaneFromHeight(0.0, f.poses[0]));
  EXPECT_TRUE(s.ok()) << s.message();
  for (int k = 1; k < frames; ++k) {
    auto st = pp.AddFrame(f.images[k], f.poses[k]);
    EXPECT_TRUE(st.ok()) << st.status().message();
  }
  return pp;
}

class RmfppFlight : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    world_ = TiltedWorld().release();
    flight_ = new Flight(Fly(*world_, 40, 120));
  }
  static void TearDownTestSuite() {
    delete flight_;
    delete world_;
  }
  static sim::World* world_;
  static Flight* flight_;
};
sim::World* RmfppFlight::world_ = nullptr;
Flight* RmfppFlight::flight_ = nullptr;

TEST_F(RmfppFlight, RecoversDepthOfTiltedPlanePlusBumps) {
  const PlanarParallax pp = RunParallax(*flight_, 40);
  const Errors e = Evaluate(pp.Current({}), flight_->depths[0]);
  std::printf("40 frames at 120 m: median rel err %.5f%%, coverage %.3f, within 1/2 sigma %.3f/%.3f, sigma %.2f\n",
              100 * e.median_rel, e.coverage, e.within1, e.within2, pp.noise_sigma());
  EXPECT_LT(e.median_rel, 0.0006);  // 0.06 % of range on 320x240 (f = 277 px)
  EXPECT_GT(e.coverage, 0.85);
  EXPECT_NEAR(pp.noise_sigma(), 1.0, 0.25);  // estimated from the residuals
}

TEST_F(RmfppFlight, EveryGradientModeRecoversTheSurface) {
  // kFrame and kEsm run the SSE gather of the interleaved frame gradient,
  // kReference the reference's gradient mapped through the warp.
  double rel[3];
  int i = 0;
  for (const auto mode : {PlanarParallax::Options::Gradient::kReference, PlanarParallax::Options::Gradient::kFrame,
                          PlanarParallax::Options::Gradient::kEsm}) {
    PlanarParallax::Options o;
    o.gradient = mode;
    const Errors e = Evaluate(RunParallax(*flight_, 40, o).Current({}), flight_->depths[0]);
    std::printf("gradient mode %d: median rel err %.5f%%, coverage %.3f, within 2 sigma %.3f\n", i, 100 * e.median_rel,
                e.coverage, e.within2);
    EXPECT_LT(e.median_rel, 0.0008);
    EXPECT_GT(e.coverage, 0.8);
    rel[i++] = e.median_rel;
  }
  // (ESM, the default, pays off where the parallax is large: from 60 m its
  // map has a tenth of the false obstacles of kReference's; see eval landing.)
  EXPECT_LE(rel[2], std::min(rel[0], rel[1]) * 1.02);
}

TEST_F(RmfppFlight, FramesThatRepeatTheReferenceDoNotMakeItRefuseTheScene) {
  // A source that re-sends the reference's own image (residual ~0) must not
  // set the refusal gate's yardstick to zero: the CI run of stop 33 saw a
  // cycling test camera whose every later frame (1.4 grey) was refused.
  PlanarParallax pp(K320(), 320, 240, PlanarParallax::Options{});
  ASSERT_TRUE(pp.Reset(flight_->images[0], flight_->poses[0], PlaneFromHeight(0.0, flight_->poses[0])).ok());
  for (int k = 0; k < 3; ++k) {
    auto same = pp.AddFrame(flight_->images[0], flight_->poses[0]);
    ASSERT_TRUE(same.ok());
    EXPECT_TRUE(same->used);
    EXPECT_LT(same->residual_sigma, 0.5);
  }
  for (int k = 1; k <= 4; ++k) {
    auto real = pp.AddFrame(flight_->images[k], flight_->poses[k]);
    ASSERT_TRUE(real.ok());
    EXPECT_TRUE(real->used) << "frame " << k << ": " << real->refused;
    EXPECT_TRUE(real->refused.empty());
  }
  // The gate still refuses what is not the scene.
  auto black = pp.AddFrame(cv::Mat::zeros(240, 320, CV_8U), flight_->poses[5]);
  ASSERT_TRUE(black.ok());
  EXPECT_FALSE(black->used);
  EXPECT_FALSE(black->refused.empty());
}

TEST_F(RmfppFlight, PointsCarryTheirPixelsGroundFootprint) {
  const PointBatch batch = RunParallax(*flight_, 40).Points({});
  ASSERT_FALSE(batch.points.empty());
  // 120 m above a gently tilted plane, f = 277 px: 0.43 m at nadir, a little
  // more off nadir (range and slant).
  float lo = 1e9f, hi = 0;
  for (const TerrainPoint& p : batch.points) {
    lo = std::min(lo, p.footprint_m);
    hi = std::max(hi, p.footprint_m);
  }
  EXPECT_GT(lo, 0.38f);
  EXPECT_LT(hi, 0.75f);
}

TEST_F(RmfppFlight, ErrorFallsAsFramesAreAdded) {
  double prev = 1;
  for (int frames : {6, 15, 40}) {
    const Errors e = Evaluate(RunParallax(*flight_, frames).Current({}), flight_->depths[0]);
    std::printf("%d frames: median rel err %.5f%% coverage %.3f\n", frames, 100 * e.median_rel, e.coverage);
    EXPECT_LT(e.median_rel, prev);
    prev = e.median_rel;
  }
}

TEST_F(RmfppFlight, PredictedSigmaIsCalibrated) {
  const Errors e = Evaluate(RunParallax(*flight_, 40).Current({}), flight_->depths[0]);
  std::printf("calibration: within 1 sigma %.3f, 2 sigma %.3f\n", e.within1, e.within2);
  EXPECT_GT(e.within1, 0.60);
  EXPECT_LT(e.within1, 0.76);
  EXPECT_GT(e.within2, 0.90);
  EXPECT_LT(e.within2, 0.98);
}

// A lens that darkens its corners by 35 % (the renderer's V = 1 - 0.35 rho^4):
// the photometric fit finds the falloff; depth loses only what the darker
// corners' lower contrast costs, and its sigma stays near its band (0.56
// within 1 sigma against 0.73 without vignetting: the fitted corner falloff
// is 2-3 % off, weighting the corrected samples by their amplified noise
// changed nothing).
// Unmodelled, the same flight's error is 7x and its sigma far over-confident.
TEST_F(RmfppFlight, VignettingIsFittedSoDepthAndSigmaStayHonest) {
  const Flight vignetted = Fly(*world_, 40, 120, 1.0, 8, 320, 240, 0.35);
  PlanarParallax pp(K320(), 320, 240, {});
  ASSERT_TRUE(pp.Reset(vignetted.images[0], vignetted.poses[0], PlaneFromHeight(0.0, vignetted.poses[0])).ok());
  PlanarParallax::FrameStats last;
  for (int k = 1; k < 40; ++k) {
    auto st = pp.AddFrame(vignetted.images[k], vignetted.poses[k]);
    ASSERT_TRUE(st.ok());
    last = *st;
  }
  const double corner = 1 + last.vignetting_a1 + last.vignetting_a2, mid = 1 + 0.25 * last.vignetting_a1 + 0.0625 * last.vignetting_a2;
  std::printf("vignetting 0.35: fitted a1 %.3f a2 %.3f (V corner %.3f, half-way %.3f; truth 0.650, 0.978)\n",
              last.vignetting_a1, last.vignetting_a2, corner, mid);
  EXPECT_NEAR(corner, 0.65, 0.03);
  EXPECT_NEAR(mid, 1 - 0.35 * 0.0625, 0.02);
  const Errors plain = Evaluate(RunParallax(*flight_, 40).Current({}), flight_->depths[0]);
  const Errors fitted = Evaluate(pp.Current({}), vignetted.depths[0]);
  PlanarParallax::Options off;
  off.fit_vignetting = false;
  const Errors unmodelled = Evaluate(RunParallax(vignetted, 40, off).Current({}), vignetted.depths[0]);
  std::printf("median rel err / within 1 sigma: no vignetting %.5f%% / %.3f, fitted %.5f%% / %.3f, unmodelled %.5f%% / %.3f\n",
              100 * plain.median_rel, plain.within1, 100 * fitted.median_rel, fitted.within1, 100 * unmodelled.median_rel,
              unmodelled.within1);
  EXPECT_LT(fitted.median_rel, 1.7 * plain.median_rel);
  EXPECT_LT(fitted.median_rel, 0.3 * unmodelled.median_rel);
  EXPECT_GT(fitted.within1, 0.52);
  EXPECT_LT(fitted.within1, 0.80);
  EXPECT_GT(fitted.coverage, 0.9 * plain.coverage);
  EXPECT_LT(unmodelled.within1, 0.5);  // what the fit is for
  // Without vignetting the fit finds none and changes nothing.
  PlanarParallax clean(K320(), 320, 240, {});
  ASSERT_TRUE(clean.Reset(flight_->images[0], flight_->poses[0], PlaneFromHeight(0.0, flight_->poses[0])).ok());
  for (int k = 1; k < 40; ++k) {
    auto st = clean.AddFrame(flight_->images[k], flight_->poses[k]);
    ASSERT_TRUE(st.ok());
    last = *st;
  }
  EXPECT_NEAR(1 + last.vignetting_a1 + last.vignetting_a2, 1.0, 0.02);
  const Errors not_fitted = Evaluate(RunParallax(*flight_, 40, off).Current({}), flight_->depths[0]);
  EXPECT_LT(plain.median_rel, 1.05 * not_fitted.median_rel);
}

// Issue 22's per-world band (0.55-0.80 within 1 sigma, 0.85-0.99 within 2)
// on two flights whose images differ in noise (0.7 and 2.5 grey), optics
// blur (0.3 and 1.8 px) and lens falloff (none and 20 %).
TEST_F(RmfppFlight, SigmaIsCalibratedOnImagesThatDifferInNoiseBlurAndFalloff) {
  struct Case {
    double noise, blur, vignetting;
  };
  for (const Case c : {Case{0.7, 0.3, 0.0}, Case{2.5, 1.8, 0.2}}) {
    const Flight f = Fly(*world_, 40, 120, c.noise, 8, 320, 240, c.vignetting, c.blur);
    const Errors e = Evaluate(RunParallax(f, 40).Current({}), f.depths[0]);
    std::printf("noise %.1f, blur %.1f px, vignetting %.1f: within 1/2 sigma %.3f/%.3f, median rel err %.5f%%\n", c.noise,
                c.blur, c.vignetting, e.within1, e.within2, 100 * e.median_rel);
    EXPECT_GT(e.within1, 0.55);
    EXPECT_LT(e.within1, 0.80);
    EXPECT_GT(e.within2, 0.85);
    EXPECT_LT(e.within2, 0.99);
  }
}

TEST_F(RmfppFlight, WorldPointsLandOnTheSurface) {
  const PointBatch batch = RunParallax(*flight_, 40).Points({});
  ASSERT_GT(batch.points.size(), 20000u);
  int within = 0;
  for (const TerrainPoint& p : batch.points) {
    ASSERT_TRUE(p.xyz.allFinite());
    ASSERT_TRUE(std::isfinite(p.var_z) && p.var_z > 0);
    ASSERT_GE(p.appearance, 0.0f);
    ASSERT_LE(p.appearance, 1.0f);
    const double dz = p.xyz.z() - world_->HeightAt(p.xyz.x(), p.xyz.y());
    within += std::abs(dz) <= 3 * std::sqrt(p.var_z) + 0.05;
  }
  std::printf("%zu world points, %.4f within 3 sigma + 5 cm of the surface\n", batch.points.size(),
              static_cast<double>(within) / batch.points.size());
  EXPECT_GT(static_cast<double>(within) / batch.points.size(), 0.97);
}

TEST_F(RmfppFlight, MovingOcclusionIsRejected) {
  // A bright square that moves across frames 5..39 (a vehicle driving by).
  Flight f = *flight_;
  for (auto& img : f.images) img = img.clone();  // cv::Mat copies share pixels
  for (int k = 5; k < 40; ++k) {
    const int x0 = 100 + 2 * k, y0 = 60;
    f.images[k](cv::Rect(x0, y0, 30, 30)).setTo(cv::Scalar(250));
  }
  const PlanarParallax::Estimate est = RunParallax(f, 40).Current({});
  const Errors clean = Evaluate(RunParallax(*flight_, 40).Current({}), flight_->depths[0]);
  const Errors e = Evaluate(est, flight_->depths[0]);
  EXPECT_LT(e.median_rel, 1.5 * clean.median_rel);
  // Where the occluder passed, estimates are unknown or as right as without it.
  const PlanarParallax::Estimate ref_est = RunParallax(*flight_, 40).Current({});
  auto count_bad = [&](const PlanarParallax::Estimate& x, int* known) {
    int bad = 0;
    *known = 0;
    // Reference pixels the square covered in some frame (ground moves ~3.7 px/frame down).
    for (int v = 10; v < 60; ++v)
      for (int u = 125; u < 190; ++u) {
        const float z = x.depth.at<float>(v, u);
        if (!std::isfinite(z)) continue;
        ++*known;
        bad += std::abs(z - flight_->depths[0].at<float>(v, u)) > 0.002 * z;
      }
    return bad;
  };
  int known = 0, known_clean = 0;
  const int bad = count_bad(est, &known), bad_clean = count_bad(ref_est, &known_clean);
  std::printf("occluded area: %d known, %d off by > 0.2%% (clean run: %d known, %d off)\n", known, bad, known_clean, bad_clean);
  EXPECT_LE(bad, bad_clean + 0.08 * known + 5);  // edge pixels of the square blend below the gross-outlier cut
  EXPECT_GT(known, 0.5 * known_clean);
}

TEST(Rmfpp, HoveringCameraLeavesEveryPixelUnknown) {
  const auto world = TiltedWorld();
  Flight f = Fly(*world, 10, 120, 1.0, /*speed=*/0.0);
  const PlanarParallax pp = RunParallax(f, 10);
  const auto est = pp.Current({});
  EXPECT_EQ(cv::countNonZero(est.known), 0);
  for (int v = 0; v < 240; ++v)
    for (int u = 0; u < 320; ++u) ASSERT_TRUE(std::isnan(est.depth.at<float>(v, u)));
  EXPECT_TRUE(pp.Points({}).points.empty());
}

TEST(Rmfpp, PureRotationGivesNoDepth) {
  const auto world = TiltedWorld();
  Flight f = Fly(*world, 2, 120, 1.0, 0.0);
  PlanarParallax pp(K320(), 320, 240, {});
  ASSERT_TRUE(pp.Reset(f.images[0], f.poses[0], PlaneFromHeight(0, f.poses[0])).ok());
  Rigid3d rotated = f.poses[0];
  rotated.R = rotated.R * Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitY()).toRotationMatrix();
  ASSERT_TRUE(pp.AddFrame(f.images[1], rotated).ok());
  EXPECT_EQ(cv::countNonZero(pp.Current({}).known), 0);
}

TEST(Rmfpp, ABoxsRimIsAnEdgeNotADepth) {
  // A 5 m box: windows straddling its rim fit neither the roof nor the
  // ground; they are flagged as edges (obstacle evidence), not given depth.
  const auto world = TiltedWorld(false, /*box=*/true);
  const Flight f = Fly(*world, 40, 120);
  const auto est = RunParallax(f, 40).Current({});
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  int rim = 0, rim_edges = 0, far_known = 0, far_edges = 0, rim_bad = 0;
  for (int v = 0; v < 240; ++v)
    for (int u = 0; u < 320; ++u) {
      const float zt = f.depths[0].at<float>(v, u);
      const Eigen::Vector3d X = f.poses[0] * (cam.Unproject({double(u), double(v)}) * zt);
      const double out = std::max(std::abs(X.x() - 20), std::abs(X.y() + 10)) - 4;  // > 0 outside the box
      const bool edge = est.edge.at<uint8_t>(v, u) != 0, known = est.known.at<uint8_t>(v, u) != 0;
      EXPECT_FALSE(edge && known);
      if (std::abs(out) < 0.6) {
        ++rim;
        rim_edges += edge;
        rim_bad += known && std::abs(est.depth.at<float>(v, u) - zt) > 1.0;
      } else if (std::abs(out) > 3) {
        far_known += known;
        far_edges += edge;
      }
    }
  std::printf("box rim: %d pixels, %d edges, %d known more than 1 m off; elsewhere %d edges of %d known\n", rim, rim_edges,
              rim_bad, far_edges, far_known);
  ASSERT_GT(rim, 100);
  EXPECT_GT(rim_edges, rim / 3);
  EXPECT_LT(rim_bad, rim / 50 + 1);
  EXPECT_LT(far_edges, far_known / 500 + 1);
  // No depth within a window (2 pixels) of an edge: such windows share part of the rim.
  cv::Mat near;
  cv::dilate(est.edge, near, cv::getStructuringElement(cv::MORPH_RECT, {5, 5}));
  EXPECT_EQ(cv::countNonZero(near & est.known), 0);
  // Points() hands the edges on as obstacle evidence.
  PlanarParallax pp = RunParallax(f, 40);
  int edge_points = 0;
  for (const TerrainPoint& p : pp.Points({}).points) edge_points += p.edge;
  EXPECT_EQ(edge_points, cv::countNonZero(pp.Current({}).edge));
}

// The fine read-out (Options::fine_window_radius): from 60 m a 320-pixel
// camera's 5-pixel window spans 1.1 m, so a 0.5 m rock 1.2 m across comes
// out at a fraction of its height (issue 22's campaign: such rocks were
// most of the false-safe sites). The 3-pixel read-out of the same costs
// recovers more of it; on smooth ground it is the window estimate with
// about (5/3) times the noise, and its sigma says so.
TEST(Rmfpp, TheFineReadoutResolvesRocksTheWindowSmoothsAway) {
  const auto world = TiltedWorld(false, false, 0, /*rocks=*/true);
  const Flight f = Fly(*world, 40, 60, 1.0, 4);
  const PlanarParallax pp = RunParallax(f, 40);
  const auto est = pp.Current({});
  ASSERT_FALSE(est.depth_fine.empty());
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  const auto rocks = Rocks();
  std::vector<double> peak(rocks.size(), -1), peak_fine(rocks.size(), -1);
  std::vector<double> e, ef, z_fine_in_sigma;
  for (int v = 0; v < 240; ++v)
    for (int u = 0; u < 320; ++u) {
      if (!est.known.at<uint8_t>(v, u)) continue;
      const Eigen::Vector3d ray = cam.Unproject({double(u), double(v)});
      const Eigen::Vector3d X = f.poses[0] * (ray * est.depth.at<float>(v, u));
      const Eigen::Vector3d Xf = f.poses[0] * (ray * est.depth_fine.at<float>(v, u));
      double near_rock = 1e9;
      for (size_t k = 0; k < rocks.size(); ++k) {
        const double d = (X.head<2>() - rocks[k]).norm();
        near_rock = std::min(near_rock, d);
        if (d < 0.35) {
          peak[k] = std::max(peak[k], X.z() - Ground(X.x(), X.y()));
          peak_fine[k] = std::max(peak_fine[k], Xf.z() - Ground(Xf.x(), Xf.y()));
        }
      }
      if (near_rock > 3) {  // smooth ground
        const double zt = f.depths[0].at<float>(v, u);
        e.push_back(est.depth.at<float>(v, u) - zt);
        ef.push_back(est.depth_fine.at<float>(v, u) - zt);
        z_fine_in_sigma.push_back(std::abs(ef.back()) <= est.depth_fine_sigma.at<float>(v, u));
      }
    }
  double sum = 0, sum_fine = 0;
  int seen = 0;
  for (size_t k = 0; k < rocks.size(); ++k) {
    if (peak[k] < -0.5 || peak_fine[k] < -0.5) continue;
    sum += peak[k] / kRockM;
    sum_fine += peak_fine[k] / kRockM;
    ++seen;
  }
  ASSERT_GE(seen, 4);
  auto rms = [](const std::vector<double>& v) {
    double s2 = 0;
    for (double x : v) s2 += x * x;
    return std::sqrt(s2 / static_cast<double>(v.size()));
  };
  double within = 0;
  for (double w : z_fine_in_sigma) within += w;
  within /= static_cast<double>(z_fine_in_sigma.size());
  std::printf("rocks (%d seen): window estimate %.2f of their height, fine read-out %.2f; smooth ground: rms %.3f vs %.3f m "
              "(x%.2f), fine within 1 sigma %.2f\n",
              seen, sum / seen, sum_fine / seen, rms(e), rms(ef), rms(ef) / rms(e), within);
  EXPECT_LT(sum / seen, 0.8);
  EXPECT_GT(sum_fine / seen, sum / seen + 0.1);
  EXPECT_GT(rms(ef) / rms(e), 1.1);
  EXPECT_LT(rms(ef) / rms(e), 3.0);
  EXPECT_GT(within, 0.55);
  EXPECT_LT(within, 0.85);
}

TEST(Rmfpp, ATallRoofOutsideTheFirstFramesBasinIsFoundByTheInitialSearch) {
  // A 15 m roof seen from 60 m: in the first frame (3.2 m on) it is 5 px
  // off the reference plane, beyond where the Gauss-Newton updates converge.
  // Started on the plane its pixels settle on wrong depths or none; the
  // initial search starts them near the roof, and adds no wrong depths elsewhere.
  const auto world = TiltedWorld(false, /*box=*/true, /*box_m=*/15);
  const Flight f = Fly(*world, 30, 60, 1.0, /*speed=*/16);
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  struct Count { int roof = 0, roof_right = 0, wrong = 0, known = 0; };
  auto count = [&](double search_px) {
    PlanarParallax::Options o;
    o.initial_search_px = search_px;
    const auto est = RunParallax(f, 30, o).Current({});
    Count c;
    for (int v = 0; v < 240; ++v)
      for (int u = 0; u < 320; ++u) {
        const float zt = f.depths[0].at<float>(v, u);
        const Eigen::Vector3d X = f.poses[0] * (cam.Unproject({double(u), double(v)}) * zt);
        const double out = std::max(std::abs(X.x() - 20), std::abs(X.y() + 10)) - 4;  // < 0 on the roof
        const bool known = est.known.at<uint8_t>(v, u) != 0;
        const bool right = known && std::abs(est.depth.at<float>(v, u) - zt) < 0.005 * zt;  // a quarter of the variance gate
        c.known += known;
        c.wrong += known && !right;
        if (out < -1) {
          ++c.roof;
          c.roof_right += right;
        }
      }
    return c;
  };
  const Count off = count(0), on = count(12);
  std::printf("roof %d pixels: %d within 0.5 %% without the initial search (%d of %d known pixels off), %d with it (%d of %d off)\n",
              on.roof, off.roof_right, off.wrong, off.known, on.roof_right, on.wrong, on.known);
  ASSERT_GT(on.roof, 300);
  EXPECT_GT(on.roof_right, on.roof / 2);
  EXPECT_LT(off.roof_right, on.roof_right / 10);  // the search is what finds the roof
  EXPECT_LT(on.wrong, 1.05 * off.wrong + 10);
}

TEST(Rmfpp, UntexturedPatchStaysUnknown) {
  const auto world = TiltedWorld(/*flat_patch=*/true);
  const Flight f = Fly(*world, 25, 120);
  const auto est = RunParallax(f, 25).Current({});
  // The patch (x in [-6, 6], y in [34, 46] m) seen from the reference: find its pixels.
  const PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  int inside = 0, known = 0;
  for (int v = 0; v < 240; ++v)
    for (int u = 0; u < 320; ++u) {
      const Eigen::Vector3d X = f.poses[0] * (cam.Unproject({double(u), double(v)}) * f.depths[0].at<float>(v, u));
      if (std::abs(X.x()) < 3.5 && std::abs(X.y() - 40) < 3.5) {  // beyond the 5x5 window from texture
        ++inside;
        known += est.known.at<uint8_t>(v, u) != 0;
      }
    }
  ASSERT_GT(inside, 100);
  EXPECT_LT(known, 0.02 * inside);
}

TEST(Rmfpp, BadInputIsAnErrorNotACrash) {
  const auto world = TiltedWorld();
  const Flight f = Fly(*world, 2, 120);
  PlanarParallax pp(K320(), 320, 240, {});
  EXPECT_FALSE(pp.AddFrame(f.images[1], f.poses[1]).ok());  // no reference yet
  EXPECT_NE(pp.Reset(cv::Mat(10, 10, CV_8UC1), f.poses[0], PlaneFromHeight(0, f.poses[0])).message().find("expected 320x240"),
            std::string::npos);
  EXPECT_FALSE(pp.Reset(cv::Mat(240, 320, CV_32FC1), f.poses[0], PlaneFromHeight(0, f.poses[0])).ok());
  Rigid3d nan_pose = f.poses[0];
  nan_pose.t.x() = NAN;
  EXPECT_NE(pp.Reset(f.images[0], nan_pose, PlaneFromHeight(0, f.poses[0])).message().find("not finite"), std::string::npos);
  // A plane nearly parallel to the rays.
  ReferencePlane wall;
  wall.N = Eigen::Vector3d(1, 0, 0.05).normalized();
  wall.d = 10;
  EXPECT_NE(pp.Reset(f.images[0], f.poses[0], wall).message().find("parallel"), std::string::npos);
  ASSERT_TRUE(pp.Reset(f.images[0], f.poses[0], PlaneFromHeight(0, f.poses[0])).ok());
  EXPECT_FALSE(pp.AddFrame(cv::Mat(240, 321, CV_8UC1), f.poses[1]).ok());
  Rigid3d bad = f.poses[1];
  bad.R(0, 0) = INFINITY;
  EXPECT_FALSE(pp.AddFrame(f.images[1], bad).ok());
  // A frame that does not overlap at all is skipped, not accumulated.
  Rigid3d away = f.poses[1];
  away.t.y() += 5000;
  auto st = pp.AddFrame(f.images[1], away);
  ASSERT_TRUE(st.ok());
  EXPECT_FALSE(st->used);
  EXPECT_EQ(pp.frames(), 0);
}

TEST(Rmfpp, OptionsValidation) {
  EXPECT_TRUE(PlanarParallax::Options().Validate().ok());
  PlanarParallax::Options o;
  o.window_radius = -1;
  EXPECT_NE(o.Validate().message().find("depth.window_radius"), std::string::npos);
  o = {};
  o.fine_window_radius = 2;  // not finer than the window
  EXPECT_NE(o.Validate().message().find("depth.fine_window_radius"), std::string::npos);
  o.fine_window_radius = -1;
  EXPECT_TRUE(o.Validate().ok());
  o = {};
  o.huber_k = 0;
  EXPECT_NE(o.Validate().message().find("depth.huber_k"), std::string::npos);
  o = {};
  o.noise_sigma = -1;
  EXPECT_NE(o.Validate().message().find("depth.noise_sigma"), std::string::npos);
  o = {};
  o.initial_search_px = std::nan("");
  EXPECT_NE(o.Validate().message().find("depth.initial_search_px"), std::string::npos);
  o.initial_search_px = 65;
  EXPECT_NE(o.Validate().message().find("depth.initial_search_px"), std::string::npos);
  PlanarParallax::FilterOptions fo;
  EXPECT_TRUE(fo.Validate().ok());
  fo.max_rel_sigma = 0;
  EXPECT_NE(fo.Validate().message().find("depth.max_rel_sigma"), std::string::npos);
  fo = {};
  fo.min_parallax_deg = 95;
  EXPECT_NE(fo.Validate().message().find("depth.min_parallax_deg"), std::string::npos);
}

TEST(ReferencePlane, RobustFitIgnoresOutliers) {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 60; ++i) pts.emplace_back(i % 10 * 5.0, i / 10 * 5.0, 10 + 0.02 * (i % 10 * 5.0));
  for (int i = 0; i < 10; ++i) pts.emplace_back(i * 3.0, 7, 60);  // outliers (a tree line)
  const Rigid3d cam(EnuFromNed() * sim::CamFromBodyTilted(0).R.transpose(), {20, 10, 130});
  auto p = FitPlaneToWorldPoints(pts, cam, {});
  ASSERT_TRUE(p.ok()) << p.status().message();
  const ReferencePlane h = PlaneFromHeight(10.4, cam);
  EXPECT_NEAR(p->d, h.d, 0.2);
  EXPECT_LT(std::acos(std::min(1.0, p->N.dot(h.N))) * 180 / M_PI, 1.5);  // atan(0.02) = 1.15 deg
  EXPECT_FALSE(FitPlaneToWorldPoints({pts.begin(), pts.begin() + 5}, cam, {}).ok());
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(i, 0, 10);
  EXPECT_FALSE(FitPlaneToWorldPoints(line, cam, {}).ok());
}

}  // namespace
}  // namespace touchdown::depth

namespace touchdown::depth {
namespace {

// RMS image distance between where the true surface lands under two
// relative poses (cam_from_ref), over a grid of reference pixels [px].
double WarpError(const RelativeMotion& a, const RelativeMotion& b, const cv::Mat& depth) {
  const Eigen::Matrix3d K = K320(), Ki = K.inverse();
  double d2 = 0;
  int n = 0;
  for (int v = 10; v < depth.rows; v += 20)
    for (int u = 10; u < depth.cols; u += 20) {
      const Eigen::Vector3d P = depth.at<float>(v, u) * (Ki * Eigen::Vector3d(u, v, 1));
      const Eigen::Vector3d qa = K * (a.R * P + a.T), qb = K * (b.R * P + b.T);
      d2 += (qa.head<2>() / qa.z() - qb.head<2>() / qb.z()).squaredNorm();
      ++n;
    }
  return std::sqrt(d2 / n);
}

PlanarParallax::Options RefineOn() {
  PlanarParallax::Options o;
  o.refine.enabled = true;
  return o;
}

TEST_F(RmfppFlight, PoseRefinementLeavesTruePosesWhereTheyAre) {
  // Every frame refined against the reference's own gamma and folded in at
  // the refined pose: without holding the along-baseline shift this drifted
  // 0.5 px by frame 40 (each frame following gamma's early error).
  PlanarParallax pp(K320(), 320, 240, RefineOn());
  ASSERT_TRUE(pp.Reset(flight_->images[0], flight_->poses[0], PlaneFromHeight(0.0, flight_->poses[0])).ok());
  double worst = 0;
  int refined = 0;
  for (int k = 1; k < 40; ++k) {
    auto r = pp.RefinePose(flight_->images[k], flight_->poses[k]);
    ASSERT_TRUE(r.ok());
    refined += r->result.refined;
    worst = std::max(worst, WarpError(RelativeMotionBetween(flight_->poses[0], r->world_from_cam),
                                      RelativeMotionBetween(flight_->poses[0], flight_->poses[k]), flight_->depths[0]));
    ASSERT_TRUE(pp.AddFrame(flight_->images[k], r->world_from_cam).ok());
  }
  const Errors with = Evaluate(pp.Current({}), flight_->depths[0]);
  const Errors without = Evaluate(RunParallax(*flight_, 40).Current({}), flight_->depths[0]);
  std::printf("truth poses refined: %d of 39 frames, worst warp change %.3f px; depth %.4f%% (unrefined %.4f%%)\n", refined,
              worst, 100 * with.median_rel, 100 * without.median_rel);
  EXPECT_GE(refined, 30);
  EXPECT_LT(worst, 0.1);
  EXPECT_LT(with.median_rel, 1.3 * without.median_rel);
}

TEST_F(RmfppFlight, PoseRefinementRecoversAnErrorAcrossTheBaseline) {
  // Twenty frames folded at truth, then frame 25's stamp off by 0.05 deg
  // about the baseline and 0.1 m across it: a 0.45 px shift across the
  // parallax, which the per-pixel recursion cannot explain.
  PlanarParallax pp(K320(), 320, 240, RefineOn());
  ASSERT_TRUE(pp.Reset(flight_->images[0], flight_->poses[0], PlaneFromHeight(0.0, flight_->poses[0])).ok());
  for (int k = 1; k <= 20; ++k) ASSERT_TRUE(pp.AddFrame(flight_->images[k], flight_->poses[k]).ok());
  const int k = 25;
  const RelativeMotion truth = RelativeMotionBetween(flight_->poses[0], flight_->poses[k]);
  RelativeMotion off = truth;
  const Eigen::Vector3d along = truth.T.normalized();
  const Eigen::Vector3d across = Eigen::Vector3d::UnitZ().cross(along).normalized();
  off.R = Eigen::AngleAxisd(0.05 * M_PI / 180, along).toRotationMatrix() * truth.R;
  off.T = truth.T - 0.1 * across;  // the sign that adds to the rotation's shift
  const Rigid3d stamp = flight_->poses[0] * Rigid3d(off.R, off.T).Inverse();  // off is cam_from_ref
  const double before = WarpError(off, truth, flight_->depths[0]);
  auto r = pp.RefinePose(flight_->images[k], stamp);
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(r->result.refined) << r->result.fallback;
  const RelativeMotion got = RelativeMotionBetween(flight_->poses[0], r->world_from_cam);
  const double after = WarpError(got, truth, flight_->depths[0]);
  const double rot_err = Eigen::AngleAxisd(got.R * truth.R.transpose()).angle() * 180 / M_PI;
  std::printf("injected 0.05 deg + 0.1 m across: warp error %.3f -> %.3f px; pose error %.4f deg, %.3f m (%.2f ms)\n",
              before, after, rot_err, (got.T - truth.T).norm(), r->ms);
  EXPECT_GT(before, 0.3);
  EXPECT_LT(after, 0.05);
  EXPECT_LT(after, 0.15 * before);
}

TEST_F(RmfppFlight, PoseRefinementFallsBackToTheStampOnAFrameThatIsNotTheScene) {
  PlanarParallax pp(K320(), 320, 240, RefineOn());
  ASSERT_TRUE(pp.Reset(flight_->images[0], flight_->poses[0], PlaneFromHeight(0.0, flight_->poses[0])).ok());
  // Too young: the stamp, said so.
  auto young = pp.RefinePose(flight_->images[1], flight_->poses[1]);
  ASSERT_TRUE(young.ok());
  EXPECT_FALSE(young->result.refined);
  EXPECT_FALSE(young->result.fallback.empty());
  for (int k = 1; k <= 10; ++k) ASSERT_TRUE(pp.AddFrame(flight_->images[k], flight_->poses[k]).ok());
  cv::Mat noise(240, 320, CV_8U);
  cv::randu(noise, 0, 256);
  for (const cv::Mat& bad : {cv::Mat(cv::Mat::zeros(240, 320, CV_8U)), noise}) {
    auto r = pp.RefinePose(bad, flight_->poses[12]);
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r->world_from_cam.IsFinite());
    if (r->result.refined) {  // whatever it did, it stayed within the prior
      EXPECT_LE(r->result.mahalanobis, PoseRefiner::Options{}.max_correction_sigmas);
    } else {
      EXPECT_FALSE(r->result.fallback.empty());
    }
  }
  // A pose that is not finite is an error, not a NaN pose.
  Rigid3d nan_pose = flight_->poses[12];
  nan_pose.t.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(pp.RefinePose(flight_->images[12], nan_pose).ok());
  // Options.
  PoseRefiner::Options o;
  o.levels = 0;
  EXPECT_NE(o.Validate().message().find("depth.refine.levels"), std::string::npos);
  o = {};
  o.min_points = o.points + 1;
  EXPECT_NE(o.Validate().message().find("depth.refine.min_points"), std::string::npos);
}

}  // namespace
}  // namespace touchdown::depth
