#include "sim/trajectory.h"
#include "modules/common/pose.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace touchdown::sim {
namespace {
constexpr double kG = 9.80665;

// Dense samples of a polyline with circular fillets of radius r at corners.
std::vector<Eigen::Vector3d> FilletPolyline(const std::vector<Eigen::Vector2d>& pts, double r, double z,
                                            double step) {
  std::vector<Eigen::Vector3d> out;
  auto line = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const double len = (b - a).norm();
    const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d p = a + (b - a) * (static_cast<double>(k) / n);
      out.emplace_back(p.x(), p.y(), z);
    }
  };
  Eigen::Vector2d cur = pts.front();
  for (size_t k = 1; k + 1 < pts.size(); ++k) {
    const Eigen::Vector2d d0 = (pts[k] - pts[k - 1]).normalized(), d1 = (pts[k + 1] - pts[k]).normalized();
    const double turn = std::acos(std::clamp(d0.dot(d1), -1.0, 1.0));
    const double cut = std::min({r * std::tan(0.5 * turn), 0.45 * (pts[k] - pts[k - 1]).norm(),
                                 0.45 * (pts[k + 1] - pts[k]).norm()});
    if (turn < 1e-6 || cut < 1e-6) {
      line(cur, pts[k]);
      cur = pts[k];
      continue;
    }
    const Eigen::Vector2d a = pts[k] - d0 * cut, b = pts[k] + d1 * cut;
    line(cur, a);
    // Arc from a to b tangent to both legs.
    const double rr = cut / std::tan(0.5 * turn);
    const double side = d0.x() * d1.y() - d0.y() * d1.x() > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d centre = a + side * rr * Eigen::Vector2d(-d0.y(), d0.x());
    const double a0 = std::atan2(a.y() - centre.y(), a.x() - centre.x());
    const int n = std::max(2, static_cast<int>(std::ceil(rr * turn / step)));
    for (int i = 0; i < n; ++i) {
      const double ang = a0 + side * turn * i / n;
      out.emplace_back(centre.x() + rr * std::cos(ang), centre.y() + rr * std::sin(ang), z);
    }
    cur = b;
  }
  line(cur, pts.back());
  out.emplace_back(pts.back().x(), pts.back().y(), z);
  return out;
}
}  // namespace

Status FlightOptions::Validate() const {
  std::ostringstream e;
  if (!(altitude_agl_m >= 5 && altitude_agl_m <= 5000)) e << "flight.altitude_agl_m must be in [5, 5000], got " << altitude_agl_m;
  else if (!(speed_mps > 0 && speed_mps <= 100)) e << "flight.speed_mps must be in (0, 100], got " << speed_mps;
  else if (!std::isfinite(start_east_m) || !std::isfinite(start_north_m)) e << "flight.start_m must be finite";
  else if (!std::isfinite(heading_deg)) e << "flight.heading_deg must be finite, got " << heading_deg;
  else if (!(leg_m >= 10)) e << "flight.leg_m must be >= 10, got " << leg_m;
  else if (!(spacing_m >= 1)) e << "flight.spacing_m must be >= 1, got " << spacing_m;
  else if (!(radius_m >= 5)) e << "flight.radius_m must be >= 5, got " << radius_m;
  else if (!(std::abs(climb_rate_mps) <= 20)) e << "flight.climb_rate_mps must be in [-20, 20], got " << climb_rate_mps;
  else if (!(turn_radius_m >= 0 && turn_radius_m <= 1000)) e << "flight.turn_radius_m must be in [0, 1000], got " << turn_radius_m;
  else if (!(camera_tilt_deg >= 0 && camera_tilt_deg <= 80)) e << "flight.camera_tilt_deg must be in [0, 80], got " << camera_tilt_deg;
  else if (!(attitude_wobble_deg >= 0 && attitude_wobble_deg <= 20)) e << "flight.attitude_wobble_deg must be in [0, 20], got " << attitude_wobble_deg;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

StatusOr<FlightOptions::Pattern> ParsePattern(const std::string& n) {
  if (n == "line") return FlightOptions::Pattern::kLine;
  if (n == "lawnmower") return FlightOptions::Pattern::kLawnmower;
  if (n == "box") return FlightOptions::Pattern::kBox;
  if (n == "screw") return FlightOptions::Pattern::kScrew;
  return Status::Error("flight.pattern must be one of line, lawnmower, box, screw; got '" + n + "'");
}

std::string PatternName(FlightOptions::Pattern p) {
  switch (p) {
    case FlightOptions::Pattern::kLine: return "line";
    case FlightOptions::Pattern::kLawnmower: return "lawnmower";
    case FlightOptions::Pattern::kBox: return "box";
    case FlightOptions::Pattern::kScrew: return "screw";
  }
  return "line";
}

Rigid3d LookingDown(const Eigen::Vector3d& position, double yaw_rad, double tilt_rad, double tilt_axis_rad) {
  Eigen::Matrix3d nadir;
  nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const Eigen::Vector3d axis(std::cos(tilt_axis_rad), std::sin(tilt_axis_rad), 0);
  return Rigid3d(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                     Eigen::AngleAxisd(tilt_rad, axis).toRotationMatrix() * nadir,
                 position);
}

Rigid3d CamFromBodyTilted(double tilt_deg) {
  const double a = tilt_deg * kRadPerDeg;
  Eigen::Matrix3d R;
  R << 0, 1, 0,                          // camera x = body right
      -std::cos(a), 0, std::sin(a),      // camera y (image down) = backward when nadir
      std::sin(a), 0, std::cos(a);       // optical axis = down, tilted forward
  return Rigid3d(R, Eigen::Vector3d::Zero());
}

StatusOr<Trajectory> Trajectory::Create(const FlightOptions& o, double z, double duration_s) {
  TD_RETURN_IF_ERROR(o.Validate());
  Trajectory tr;
  tr.options_ = o;
  const double length = o.speed_mps * std::max(duration_s, 1.0) + 50;  // a little spare
  const Eigen::Vector2d start(o.start_east_m, o.start_north_m);
  const double hd = o.heading_deg * kRadPerDeg;
  const Eigen::Vector2d fwd(std::sin(hd), std::cos(hd)), right(std::cos(hd), -std::sin(hd));
  const double step = 0.25;
  std::vector<Eigen::Vector2d> pts;
  switch (o.pattern) {
    case FlightOptions::Pattern::kLine:
      pts = {start, start + fwd * length};
      break;
    case FlightOptions::Pattern::kLawnmower: {
      double total = 0;
      Eigen::Vector2d p = start - fwd * (0.5 * o.leg_m);
      pts.push_back(p);
      for (int row = 0; total < length; ++row) {
        p += (row % 2 == 0 ? fwd : -fwd) * o.leg_m;
        pts.push_back(p);
        p += right * o.spacing_m;
        pts.push_back(p);
        total += o.leg_m + o.spacing_m;
      }
      break;
    }
    case FlightOptions::Pattern::kBox: {
      // Outward square spiral: legs d, d, 2d, 2d, 3d, ... turning left.
      const Eigen::Vector2d dirs[4] = {fwd, -right, -fwd, right};
      Eigen::Vector2d p = start;
      pts.push_back(p);
      double total = 0;
      for (int leg = 0; total < length; ++leg) {
        const double len = o.spacing_m * (leg / 2 + 1);
        p += dirs[leg % 4] * len;
        pts.push_back(p);
        total += len;
      }
      break;
    }
    case FlightOptions::Pattern::kScrew: {
      const double omega = o.speed_mps / o.radius_m;
      const int n = static_cast<int>(std::ceil(length / step));
      for (int k = 0; k <= n; ++k) {
        const double t = k * step / o.speed_mps, ang = omega * t;
        tr.path_.emplace_back(start.x() + o.radius_m * std::sin(ang), start.y() - o.radius_m * std::cos(ang) + o.radius_m,
                              z + o.climb_rate_mps * t);
      }
      break;
    }
  }
  if (tr.path_.empty()) tr.path_ = FilletPolyline(pts, o.turn_radius_m, z, step);
  tr.arc_.resize(tr.path_.size());
  tr.arc_[0] = 0;
  for (size_t k = 1; k < tr.path_.size(); ++k) {
    // Screw: arc length is horizontal (speed is the horizontal speed).
    tr.arc_[k] = tr.arc_[k - 1] + (tr.path_[k] - tr.path_[k - 1]).head<2>().norm();
  }
  // The position's integrals at the samples: over each segment the position
  // is linear in time, so I1 gains (p_a + p_b)/2 dt and I2 gains
  // I1_a dt + (2 p_a + p_b) dt^2 / 6.
  tr.int1_.assign(tr.path_.size(), Eigen::Vector3d::Zero());
  tr.int2_.assign(tr.path_.size(), Eigen::Vector3d::Zero());
  // (Of the position relative to the start, so that a constant altitude stays exact.)
  for (size_t k = 1; k < tr.path_.size(); ++k) {
    const double dt = (tr.arc_[k] - tr.arc_[k - 1]) / o.speed_mps;
    const Eigen::Vector3d pa = tr.path_[k - 1] - tr.path_[0], pb = tr.path_[k] - tr.path_[0];
    tr.int1_[k] = tr.int1_[k - 1] + 0.5 * (pa + pb) * dt;
    tr.int2_[k] = tr.int2_[k - 1] + tr.int1_[k - 1] * dt + (2 * pa + pb) * (dt * dt / 6);
  }
  return tr;
}

Eigen::Vector3d Trajectory::RawPosition(double time) const {
  const double s = std::clamp(time * options_.speed_mps, 0.0, arc_.back());
  const size_t k = std::min<size_t>(std::upper_bound(arc_.begin(), arc_.end(), s) - arc_.begin(), arc_.size() - 1);
  const size_t a = k == 0 ? 0 : k - 1;
  const double seg = arc_[k] - arc_[a];
  const double f = seg > 0 ? (s - arc_[a]) / seg : 0;
  return path_[a] + f * (path_[k] - path_[a]);
}

void Trajectory::Integrals(double t, Eigen::Vector3d* i1, Eigen::Vector3d* i2) const {
  const double v = options_.speed_mps, t_end = arc_.back() / v;
  if (t <= 0) {  // held at the start before it
    i1->setZero();
    i2->setZero();
    return;
  }
  if (t >= t_end) {  // and at the end after it
    const double u = t - t_end;
    const Eigen::Vector3d q = path_.back() - path_.front();
    *i1 = int1_.back() + q * u;
    *i2 = int2_.back() + int1_.back() * u + q * (0.5 * u * u);
    return;
  }
  const double s = t * v;
  const size_t k = std::min<size_t>(std::upper_bound(arc_.begin(), arc_.end(), s) - arc_.begin(), arc_.size() - 1);
  const size_t a = k == 0 ? 0 : k - 1;
  const double u = t - arc_[a] / v, seg = (arc_[k] - arc_[a]) / v;
  const Eigen::Vector3d m = seg > 0 ? Eigen::Vector3d((path_[k] - path_[a]) / seg) : Eigen::Vector3d::Zero();
  const Eigen::Vector3d q = path_[a] - path_.front();
  *i1 = int1_[a] + q * u + m * (0.5 * u * u);
  *i2 = int2_[a] + int1_[a] * u + q * (0.5 * u * u) + m * (u * u * u / 6);
}

Eigen::Vector3d Trajectory::Acceleration(double t) const {
  constexpr double H = kSmoothS;
  return (RawPosition(t + H) - 2 * RawPosition(t) + RawPosition(t - H)) / (H * H);
}

BodyState Trajectory::At(double t) const {
  auto pos = [&](double time) { return RawPosition(time); };
  const double dt = 0.25;
  BodyState st;
  // Position and velocity: the triangle-smoothed path, from the integrals
  // (the triangle of half-width H is two boxes of width H, so its second
  // derivative is the second difference of the path over +-H: what
  // Acceleration returns, and what the simulated IMU reads). The smoothing
  // moves the path by ~v^2 H^2 / (6 r) inward in a turn of radius r (6 mm
  // at 8 m/s and 60 m) and not at all on a straight leg.
  {
    constexpr double H = kSmoothS;
    Eigen::Vector3d a1, a2, b1, b2, c1, c2;
    Integrals(t - H, &a1, &a2);
    Integrals(t, &b1, &b2);
    Integrals(t + H, &c1, &c2);
    st.position = path_.front() + (c2 - 2 * b2 + a2) / (H * H);
    st.velocity = (c1 - 2 * b1 + a1) / (H * H);
  }
  const Eigen::Vector3d p0 = pos(t - dt), p1 = pos(t + dt);
  // Heading (yaw from north, clockwise) along the horizontal motion over +-dt.
  const Eigen::Vector3d chord = (p1 - p0) / (2 * dt);
  // Held before the start and after the end, the heading is the path's
  // there (north was a jump of up to 180 deg at the start of any path not
  // flown north: a screw's IMU read 785 rad/s).
  Eigen::Vector2d v = chord.head<2>();
  if (v.norm() <= 1e-6) {
    const size_t n = path_.size();
    v = n < 2 ? Eigen::Vector2d(0, 1) : t <= 0 ? Eigen::Vector2d((path_[1] - path_[0]).head<2>())
                                               : Eigen::Vector2d((path_[n - 1] - path_[n - 2]).head<2>());
    if (v.norm() <= 1e-9) v = Eigen::Vector2d(0, 1);
  }
  st.yaw = std::atan2(v.x(), v.y());
  // Coordinated turn: roll = atan(a_lateral / g), from the smoothed motion
  // (continuous: the raw path's chords stepped the bank at a screw's start,
  // where the vehicle held before it sets off already turning).
  double lateral = 0;
  const Eigen::Vector2d vh = st.velocity.head<2>();
  if (vh.norm() > 0.1) {
    const Eigen::Vector2d ah = Acceleration(t).head<2>();
    lateral = -(vh.x() * ah.y() - vh.y() * ah.x()) / vh.norm();  // towards the right of the track: a clockwise turn
  }
  const double w = options_.attitude_wobble_deg * kRadPerDeg;
  st.roll = std::atan(lateral / kG) + w * std::sin(2 * M_PI * 0.23 * t);
  st.pitch = w * std::sin(2 * M_PI * 0.17 * t + 1.0);
  st.world_from_body = Rigid3d(EnuFromNed() * NedFromBody(st.roll, st.pitch, st.yaw), st.position);
  return st;
}

}  // namespace touchdown::sim
