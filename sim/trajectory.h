#pragma once
// Open-loop flights (DESIGN §4): line, lawnmower, outward box search and
// screw (helix), at constant speed, with fillets at corners (bank-to-turn),
// and the camera rigidly mounted nadir or tilted forward.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/pose.h"
#include "modules/common/status.h"

namespace touchdown::sim {

struct FlightOptions {
  enum class Pattern { kLine, kLawnmower, kBox, kScrew };
  Pattern pattern = Pattern::kLine;
  double altitude_agl_m = 120;     // above the ground at the start point; held constant
  double speed_mps = 8;
  double start_east_m = 0;         // line start / pattern centre [m, world frame]
  double start_north_m = 0;
  double heading_deg = 0;          // line/lawnmower direction, clockwise from north
  double leg_m = 300;              // lawnmower row length
  double spacing_m = 80;           // lawnmower row spacing; box leg increment
  double radius_m = 80;            // screw radius
  double climb_rate_mps = 0;       // screw vertical speed (negative descends)
  double turn_radius_m = 15;       // fillet radius at corners
  double camera_tilt_deg = 0;      // optical axis tilted forward from nadir, [0, 80]
  double attitude_wobble_deg = 0.3;  // amplitude of slow roll/pitch oscillation
  Status Validate() const;
};

// Parses "line", "lawnmower", "box", "screw".
StatusOr<FlightOptions::Pattern> ParsePattern(const std::string& name);
std::string PatternName(FlightOptions::Pattern p);

// cam_from_body for a camera looking down, tilted forward by `tilt_deg`
// (body forward-right-down; image top points forward).
Rigid3d CamFromBodyTilted(double tilt_deg);

// world_from_cam of a camera at `position` looking straight down (image x
// east, y south at yaw 0), turned by `yaw_rad` about up, then tilted by
// `tilt_rad` about the horizontal axis at `tilt_axis_rad` from east.
Rigid3d LookingDown(const Eigen::Vector3d& position, double yaw_rad, double tilt_rad = 0, double tilt_axis_rad = 0);

struct BodyState {
  Eigen::Vector3d position;           // [m] world (ENU)
  Eigen::Vector3d velocity;           // [m/s] world (ENU)
  double roll = 0, pitch = 0, yaw = 0;  // [rad] body w.r.t. NED
  Rigid3d world_from_body;            // ENU from FRD body
};

class Trajectory {
 public:
  // `start_altitude_m`: world z of the flight (ground at start + AGL).
  // `duration_s`: the path is made long enough to fly for that long.
  static StatusOr<Trajectory> Create(const FlightOptions& options, double start_altitude_m, double duration_s);
  // The body at t. Its position is the path flown at the speed, smoothed
  // by a triangle of half-width kSmoothS in time (a vehicle does not step
  // its velocity at each of the path's samples), so that it is C1 with a
  // piecewise-constant acceleration; the velocity is its exact derivative.
  BodyState At(double t_s) const;
  // The exact second derivative of At().position (what an accelerometer feels besides gravity).
  Eigen::Vector3d Acceleration(double t_s) const;
  const std::vector<Eigen::Vector3d>& path() const { return path_; }
  static constexpr double kSmoothS = 0.25;

 private:
  Eigen::Vector3d RawPosition(double t) const;  // on the polyline, at the speed (clamped at the ends)
  // The first and second time integrals of RawPosition - path_[0] from t = 0
  // (exact: the polyline is piecewise linear in time).
  void Integrals(double t, Eigen::Vector3d* i1, Eigen::Vector3d* i2) const;

  FlightOptions options_;
  std::vector<Eigen::Vector3d> path_;  // dense, ~0.25 m between samples
  std::vector<double> arc_;            // arc length at each sample
  std::vector<Eigen::Vector3d> int1_, int2_;  // the integrals at each sample's time
};

}  // namespace touchdown::sim
