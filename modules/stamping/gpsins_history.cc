#include "modules/stamping/gpsins_history.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace touchdown::stamping {

Rigid3d WorldFromBody(const GpsInsSample& s, const LocalFrame& frame) {
  return Rigid3d(EnuFromNed() * NedFromBody(s.roll_rad, s.pitch_rad, s.yaw_rad), frame.ToEnu(s.position));
}

Status GpsInsHistory::Add(const GpsInsSample& s) {
  const double t = s.timestamp.seconds();
  const bool finite = std::isfinite(t) && std::isfinite(s.position.lat_deg) && std::isfinite(s.position.lon_deg) &&
                      std::isfinite(s.position.height_m) && std::isfinite(s.roll_rad) && std::isfinite(s.pitch_rad) &&
                      std::isfinite(s.yaw_rad);
  if (!finite || !ValidateGeodetic(s.position, "GPS/INS").ok()) {
    ++counters_.rejected_nonfinite;
    return Status::Error("GPS/INS sample at t = " + std::to_string(t) + " s has a non-finite or out-of-range field");
  }
  if (!entries_.empty() && t <= entries_.back().t) {
    if (t == entries_.back().t) ++counters_.rejected_duplicate;
    else ++counters_.rejected_out_of_order;
    return Status::Error("GPS/INS sample at t = " + std::to_string(t) + " s is not after the previous one (" +
                         std::to_string(entries_.back().t) + " s)");
  }
  Entry e{t, WorldFromBody(s, frame_)};
  e.has_vel = s.vel_ned_mps.allFinite();
  if (e.has_vel) e.vel_enu = Eigen::Vector3d(s.vel_ned_mps.y(), s.vel_ned_mps.x(), -s.vel_ned_mps.z());
  entries_.push_back(e);
  ++counters_.accepted;
  return Status::Ok();
}

std::optional<Rigid3d> GpsInsHistory::WorldFromBodyAt(double t, double max_gap_s) const {
  if (entries_.empty() || !std::isfinite(t) || t < entries_.front().t || t > entries_.back().t) return std::nullopt;
  const auto it = std::lower_bound(entries_.begin(), entries_.end(), t, [](const Entry& e, double v) { return e.t < v; });
  if (it->t == t) return it->world_from_body;
  const Entry& b = *it;
  const Entry& a = *(it - 1);
  if (b.t - a.t > max_gap_s) return std::nullopt;
  const double f = (t - a.t) / (b.t - a.t);
  const Eigen::Quaterniond q = Eigen::Quaterniond(a.world_from_body.R).slerp(f, Eigen::Quaterniond(b.world_from_body.R));
  return Rigid3d(q.toRotationMatrix(), (1 - f) * a.world_from_body.t + f * b.world_from_body.t);
}

void GpsInsHistory::DropBefore(double t) {
  if (!std::isfinite(t)) return;
  const auto it = std::lower_bound(entries_.begin(), entries_.end(), t, [](const Entry& e, double v) { return e.t < v; });
  const size_t n = static_cast<size_t>(it - entries_.begin());
  if (n < 2) return;
  const size_t drop = n - 1;  // keep the sample just before t
  if (drop < 1024 && drop * 2 < entries_.size()) return;  // erase in batches: amortised O(1) per sample
  entries_.erase(entries_.begin(), entries_.begin() + static_cast<std::ptrdiff_t>(drop));
}

std::optional<GpsInsHistory::Displacement> GpsInsHistory::DisplacementBetween(double t0, double t1, double max_gap_s) const {
  if (entries_.size() < 2 || !(t1 > t0) || t0 < entries_.front().t || t1 > entries_.back().t) return std::nullopt;
  auto lo = std::upper_bound(entries_.begin(), entries_.end(), t0, [](double v, const Entry& e) { return v < e.t; });
  if (lo == entries_.begin()) ++lo;
  // Velocity at time t on segment [a, b].
  auto vel = [](const Entry& a, const Entry& b, double t) {
    const double f = (t - a.t) / (b.t - a.t);
    return Eigen::Vector3d((1 - f) * a.vel_enu + f * b.vel_enu);
  };
  Displacement out;
  double t = t0;
  for (auto it = lo; it != entries_.end(); ++it) {
    const Entry& a = *(it - 1);
    const Entry& b = *it;
    if (!a.has_vel || !b.has_vel || b.t - a.t > max_gap_s) return std::nullopt;
    const double te = std::min(b.t, t1);
    out.d += 0.5 * (te - t) * (vel(a, b, t) + vel(a, b, te));
    if (b.t <= t1) ++out.samples;
    t = te;
    if (b.t >= t1) break;
  }
  return out;
}

std::vector<GpsInsHistory::Entry> GpsInsHistory::Between(double t0, double t1) const {
  const auto lo = std::lower_bound(entries_.begin(), entries_.end(), t0, [](const Entry& e, double v) { return e.t < v; });
  const auto hi = std::upper_bound(entries_.begin(), entries_.end(), t1, [](double v, const Entry& e) { return v < e.t; });
  return std::vector<Entry>(lo, hi);
}

}  // namespace touchdown::stamping
