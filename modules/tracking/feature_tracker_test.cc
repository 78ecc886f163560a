#include "modules/tracking/feature_tracker.h"

#include "modules/tracking/sift_tracks.h"

#include <algorithm>
#include <iostream>
#include <set>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "sim/renderer.h"
#include "sim/world.h"

namespace touchdown::tracking {
namespace {

const sim::World& TestWorld() {
  static const std::unique_ptr<sim::World> w = [] {
    sim::WorldOptions o;
    o.size_east_m = o.size_north_m = 300;
    o.seed = 9;
    auto b = sim::World::Build(o);
    return std::move(*b);
  }();
  return *w;
}

Rigid3d Nadir(const Eigen::Vector3d& p, double yaw) {
  Eigen::Matrix3d nadir;
  nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  return Rigid3d(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * nadir, p);
}

struct Seq {
  PinholeCamera cam = PinholeCamera::FromHorizontalFov(320, 240, 60);
  std::vector<Rigid3d> poses;
  std::vector<sim::Renderer::Output> frames;
};

Seq Render(int n, double step_m, double yaw_per_frame = 0.01) {
  Seq s;
  sim::ImageOptions io;
  io.noise_sigma = 1;
  const sim::Renderer r(TestWorld(), s.cam, io);
  const double z = TestWorld().HeightAt(0, 0) + 60;
  for (int k = 0; k < n; ++k) {
    s.poses.push_back(Nadir({-20 + step_m * k, 5 + 0.3 * step_m * k, z}, yaw_per_frame * k));
    s.frames.push_back(r.Render(s.poses.back(), 0.4 * k, static_cast<uint64_t>(k)));
  }
  return s;
}

// Truth position in frame k of the ground point seen at `px0` in frame 0.
std::optional<Eigen::Vector2d> TruthProjection(const Seq& s, const Eigen::Vector2d& px0, int k) {
  const int u = static_cast<int>(std::lround(px0.x())), v = static_cast<int>(std::lround(px0.y()));
  const float d = s.frames[0].depth.at<float>(v, u);
  if (!std::isfinite(d)) return std::nullopt;
  // Depth at the nearest pixel centre, along that pixel's exact ray direction scaled from the centre's.
  const Eigen::Vector3d X = s.poses[0] * (s.cam.Unproject(px0) * d);
  return s.cam.Project(s.poses[k].Inverse() * X);
}

TEST(FeatureTracker, TracksMatchTruthProjectionsToAThirdOfAPixel) {
  const Seq s = Render(8, 3.0);
  FeatureTracker t(TrackerOptions{}, s.cam);
  std::unordered_map<uint64_t, Eigen::Vector2d> first;
  std::vector<double> err;
  for (int k = 0; k < 8; ++k) {
    auto f = t.Track(s.frames[static_cast<size_t>(k)].image, Timestamp::FromSeconds(0.4 * k));
    ASSERT_TRUE(f.ok()) << f.status().message();
    if (k == 0) {
      EXPECT_GT(f->features.size(), 150u);
      for (const auto& o : f->features) first[o.track_id] = o.px;
      continue;
    }
    EXPECT_GT(f->tracked, 100) << "frame " << k;
    for (const auto& o : f->features) {
      const auto it = first.find(o.track_id);
      if (it == first.end()) continue;
      // Only features at a pixel centre map exactly through the depth image; interpolate nothing.
      const Eigen::Vector2d c(std::round(it->second.x()), std::round(it->second.y()));
      if ((c - it->second).norm() > 0.15) continue;
      const auto truth = TruthProjection(s, it->second, k);
      if (truth) err.push_back((o.px - *truth).norm());
    }
  }
  ASSERT_GT(err.size(), 100u);
  std::nth_element(err.begin(), err.begin() + static_cast<std::ptrdiff_t>(err.size() / 2), err.end());
  EXPECT_LT(err[err.size() / 2], 0.3) << "median of " << err.size();
  std::cout << "tracker: median error " << err[err.size() / 2] << " px over " << err.size() << " observations\n";
}

// Median error of tracks 20-29 frames old against the truth projections.
double OldTrackError(const Seq& s, const TrackerOptions& o) {
  FeatureTracker t(o, s.cam);
  std::unordered_map<uint64_t, Eigen::Vector2d> first;
  std::vector<double> err;
  for (int k = 0; k < 30; ++k) {
    auto f = t.Track(s.frames[static_cast<size_t>(k)].image, Timestamp::FromSeconds(0.4 * k));
    EXPECT_TRUE(f.ok());
    for (const auto& ob : f->features) {
      if (k == 0) first[ob.track_id] = ob.px;
      const auto it = first.find(ob.track_id);
      if (k < 20 || it == first.end()) continue;
      const auto truth = TruthProjection(s, it->second, k);
      if (truth) err.push_back((ob.px - *truth).norm());
    }
  }
  EXPECT_GT(err.size(), 300u);
  if (err.empty()) return 1e9;
  std::nth_element(err.begin(), err.begin() + static_cast<std::ptrdiff_t>(err.size() / 2), err.end());
  return err[err.size() / 2];
}

TEST(FeatureTracker, LongTracksDoNotDriftInTurnsOrStraightFlight) {
  // 30 frames, 1 m apart: tracks live for the whole sequence. Turning at
  // 0.57 deg per frame, translation-only KLT on rotated patches drifts; the
  // turned re-fit removes it. Straight, the templates keep sub-pixel errors
  // from adding up along a track.
  const Seq turning = Render(30, 1.0, 0.01), straight = Render(30, 1.0, 0.0);
  TrackerOptions plain;
  plain.derotate_min_deg = 0;
  plain.anchor_templates = false;
  TrackerOptions derotated;
  derotated.anchor_templates = false;
  const double turn_plain = OldTrackError(turning, plain), turn = OldTrackError(turning, TrackerOptions{});
  std::cout << "turning, derotated but without templates: " << OldTrackError(turning, derotated) << " px\n";
  const double straight_plain = OldTrackError(straight, plain), straight_now = OldTrackError(straight, TrackerOptions{});
  std::cout << "tracks 20-29 frames old, median error: turning " << turn << " px (plain KLT " << turn_plain << "), straight "
            << straight_now << " px (plain " << straight_plain << ")\n";
  EXPECT_LT(turn, 0.2);
  EXPECT_LT(turn, 0.5 * turn_plain);
  EXPECT_LT(straight_now, 0.15);
  EXPECT_LE(straight_now, straight_plain);
}

TEST(FeatureTracker, RedetectsToKeepFeaturesSpreadAndIdsUnique) {
  const Seq s = Render(6, 12.0);  // fast motion: many tracks leave the view
  TrackerOptions o;
  o.max_features = 120;
  FeatureTracker t(o, s.cam);
  std::set<uint64_t> seen_new;
  for (int k = 0; k < 6; ++k) {
    auto f = t.Track(s.frames[static_cast<size_t>(k)].image, Timestamp::FromSeconds(k));
    ASSERT_TRUE(f.ok());
    EXPECT_GE(f->features.size(), 0.8 * o.max_features) << k;
    EXPECT_LE(f->features.size(), static_cast<size_t>(o.max_features));
    int cells[4] = {0, 0, 0, 0};  // quadrants all populated
    for (const auto& ob : f->features) {
      cells[(ob.px.x() > 160) + 2 * (ob.px.y() > 120)]++;
      if (ob.age == 0) {
        EXPECT_TRUE(seen_new.insert(ob.track_id).second) << "id reused";
      }
      // Normalised coordinates are the undistorted ray.
      EXPECT_LT((s.cam.Project(Eigen::Vector3d(ob.xy.x(), ob.xy.y(), 1)).value() - ob.px).norm(), 1e-6);
    }
    for (int c : cells) EXPECT_GT(c, 5) << "frame " << k;
  }
}

TEST(FeatureTracker, PredictionsLetItFollowLargeMotionAndBadFramesAreErrors) {
  const Seq s = Render(2, 25.0);  // ~115 px between frames: beyond plain KLT
  FeatureTracker plain(TrackerOptions{}, s.cam), guided(TrackerOptions{}, s.cam);
  ASSERT_TRUE(plain.Track(s.frames[0].image, {}).ok());
  auto f0 = guided.Track(s.frames[0].image, {});
  ASSERT_TRUE(f0.ok());
  std::unordered_map<uint64_t, Eigen::Vector2d> first;
  for (const auto& o : f0->features) first[o.track_id] = o.px;
  auto a = plain.Track(s.frames[1].image, Timestamp::FromSeconds(1));
  auto b = guided.Track(s.frames[1].image, Timestamp::FromSeconds(1), [&](uint64_t, const Eigen::Vector2d& p) {
    return TruthProjection(s, p, 1);  // a perfect motion stamp
  });
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(b->tracked, 2 * std::max(a->tracked, 10));
  // Bad input.
  EXPECT_FALSE(guided.Track(cv::Mat(), {}).ok());
  EXPECT_FALSE(guided.Track(cv::Mat(100, 100, CV_8U), {}).ok());  // wrong size
  EXPECT_FALSE(guided.Track(cv::Mat(240, 320, CV_8UC3), {}).ok());
  // A textureless frame: nothing to track or detect, no crash; tracking resumes on texture.
  auto blank = guided.Track(cv::Mat(240, 320, CV_8U, cv::Scalar(128)), {});
  ASSERT_TRUE(blank.ok());
  EXPECT_EQ(blank->features.size(), 0u);
  auto again = guided.Track(s.frames[1].image, {});
  ASSERT_TRUE(again.ok());
  EXPECT_GT(again->features.size(), 100u);
}

TEST(SiftTracker, MatchedTracksAgreeWithTruthProjections) {
  const Seq s = Render(4, 4.0);
  SiftTracker t(SiftOptions{}, s.cam);
  std::unordered_map<uint64_t, Eigen::Vector2d> first;
  std::vector<double> err;
  for (int k = 0; k < 4; ++k) {
    auto f = t.Track(s.frames[static_cast<size_t>(k)].image, Timestamp::FromSeconds(k));
    ASSERT_TRUE(f.ok());
    for (const auto& o : f->features) {
      if (k == 0) first[o.track_id] = o.px;
      const auto it = first.find(o.track_id);
      if (k == 0 || it == first.end()) continue;
      const auto truth = TruthProjection(s, it->second, k);
      if (truth) err.push_back((o.px - *truth).norm());
    }
    if (k > 0) {
      EXPECT_GT(f->tracked, 50) << k;
    }
  }
  ASSERT_GT(err.size(), 50u);
  std::nth_element(err.begin(), err.begin() + static_cast<std::ptrdiff_t>(err.size() / 2), err.end());
  EXPECT_LT(err[err.size() / 2], 1.0);  // SIFT keypoints are less precise than KLT, and depth is sampled at the nearest pixel
}

}  // namespace
}  // namespace touchdown::tracking
