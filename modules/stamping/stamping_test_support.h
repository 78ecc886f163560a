#pragma once
// Shared by the stamping tests: a local frame, GPS/INS samples from a body
// pose, and a synthetic nadir flight over ground landmarks with exact truth.

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "modules/common/camera.h"
#include "modules/common/geodesy.h"
#include "modules/common/pose.h"
#include "modules/common/vehicle_state.h"
#include "modules/tracking/feature_tracker.h"
#include "sim/trajectory.h"

namespace touchdown::stamping {

inline const LocalFrame& Frame() {
  static const LocalFrame f(Geodetic{0.33, 6.73, 0});
  return f;
}

// A sample at pose `world_from_body`; without `vel_enu` it carries no
// velocity (NaN: the stampers then use only its position and attitude).
inline GpsInsSample SampleOf(double t, const Rigid3d& world_from_body,
                             const Eigen::Vector3d& vel_enu = Eigen::Vector3d::Constant(std::nan(""))) {
  GpsInsSample s;
  s.timestamp = Timestamp::FromSeconds(t);
  s.position = Frame().ToGeodetic(world_from_body.t);
  RollPitchYawFromNedFromBody(EnuFromNed().transpose() * world_from_body.R, &s.roll_rad, &s.pitch_rad, &s.yaw_rad);
  s.vel_ned_mps = Eigen::Vector3d(vel_enu.y(), vel_enu.x(), -vel_enu.z());
  return s;
}

// A synthetic flight over landmarks on the ground: nadir camera, 120 m up,
// 8 m/s east, 2.5 frames/s, GPS/INS at 33.3 Hz.
struct Synthetic {
  PinholeCamera cam = PinholeCamera::FromHorizontalFov(640, 480, 60);
  Rigid3d cam_from_body = sim::CamFromBodyTilted(0);
  std::vector<Eigen::Vector3d> landmarks;
  std::mt19937_64 rng{4};
  Synthetic() {
    std::uniform_real_distribution<double> u(-150, 250), h(-2, 2);
    for (int i = 0; i < 4000; ++i) landmarks.emplace_back(u(rng), u(rng) - 50, h(rng));
  }
  Rigid3d WorldFromBody(double t) const {
    const double yaw = M_PI / 2;  // heading east
    return Rigid3d(EnuFromNed() * NedFromBody(0.01 * std::sin(0.5 * t), 0.01 * std::cos(0.3 * t), yaw),
                   Eigen::Vector3d(8 * t, 0.5 * std::sin(0.2 * t), 120));
  }
  Eigen::Vector3d BodyVelocity(double t) const { return Eigen::Vector3d(8, 0.1 * std::cos(0.2 * t), 0); }
  Rigid3d WorldFromCam(double t) const { return WorldFromBody(t) * cam_from_body.Inverse(); }
  tracking::TrackedFrame Observe(uint64_t k, double t, double px_sigma) {
    std::normal_distribution<double> n(0, px_sigma);
    tracking::TrackedFrame f;
    f.frame_index = k;
    f.timestamp = Timestamp::FromSeconds(t);
    const Rigid3d cw = WorldFromCam(t).Inverse();
    for (size_t i = 0; i < landmarks.size(); ++i) {
      const auto px = cam.Project(cw * landmarks[i]);
      if (!px || !cam.InImage(*px, 5)) continue;
      if (f.features.size() >= 300 && i % 3) continue;
      tracking::Observation o;
      o.track_id = i + 1;
      o.px = *px + Eigen::Vector2d(n(rng), n(rng));
      o.xy = cam.Unproject(o.px).head<2>();
      f.features.push_back(o);
    }
    return f;
  }
};

inline double PosErr(const Rigid3d& a, const Rigid3d& b) { return (a.t - b.t).norm(); }

}  // namespace touchdown::stamping
