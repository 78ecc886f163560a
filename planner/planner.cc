#include "planner/planner.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace touchdown::planner {

std::string PhaseName(Phase p) {
  switch (p) {
    case Phase::kDisabled: return "disabled";
    case Phase::kBoxSearch: return "box-search";
    case Phase::kSpiral: return "spiral";
    case Phase::kHoldForApproval: return "hold-for-approval";
    case Phase::kDescent: return "descent";
    case Phase::kFinalDescent: return "final-descent";
    case Phase::kLanded: return "landed";
    case Phase::kStateLossHold: return "state-loss-hold";
    case Phase::kAbort: return "abort";
  }
  return "?";
}

Status PlannerOptions::Validate() const {
  std::ostringstream e;
  // Each in (0, max]: the physical envelope of a small rotorcraft, and
  // bounded products (no leg or radius that would take a search past its fuel).
  auto in = [&](double v, double max, const char* name) {
    if (e.str().empty() && !(v > 0 && v <= max)) e << "planner." << name << " must be in (0, " << max << "], got " << v;
  };
  in(leg_spacing_m, 5000, "leg_spacing_m");
  in(cruise_speed_mps, 100, "cruise_speed_mps");
  in(spiral_speed_mps, 100, "spiral_speed_mps");
  in(spiral_radius_m, 5000, "spiral_radius_m");
  in(resolve_timeout_s, 3600, "resolve_timeout_s");
  in(hover_height_m, 10000, "hover_height_m");
  in(slow_descent_agl_m, 10000, "slow_descent_agl_m");
  in(descent_speed_mps, 30, "descent_speed_mps");
  in(final_descent_speed_mps, 30, "final_descent_speed_mps");
  in(contact_band_m, 100, "contact_band_m");
  in(contact_settle_s, 60, "contact_settle_s");
  in(yaw_rate_rps, 10, "yaw_rate_rps");
  in(max_candidate_distance_m, 50000, "max_candidate_distance_m");
  in(waypoint_reached_m, 1000, "waypoint_reached_m");
  in(state_hold_timeout_s, 60, "state_hold_timeout_s");
  in(state_abort_timeout_s, 3600, "state_abort_timeout_s");
  in(geofence_radius_m, 50000, "geofence_radius_m");
  in(max_speed_mps, 100, "max_speed_mps");
  in(max_vertical_speed_mps, 30, "max_vertical_speed_mps");
  in(max_yaw_rate_rps, 10, "max_yaw_rate_rps");
  in(max_agl_m, 10000, "max_agl_m");
  if (e.str().empty()) {
    if (spiral_turns < 1 || spiral_turns > 100) e << "planner.spiral_turns must be in [1, 100], got " << spiral_turns;
    else if (spiral_points_per_turn < 4 || spiral_points_per_turn > 360) {
      e << "planner.spiral_points_per_turn must be in [4, 360], got " << spiral_points_per_turn;
    } else if (static_cast<int64_t>(spiral_turns) * spiral_points_per_turn > 10000) {
      e << "planner.spiral_turns x spiral_points_per_turn must be at most 10000 waypoints, got "
        << static_cast<int64_t>(spiral_turns) * spiral_points_per_turn;
    }
    else if (!(landing_overshoot_m >= 0 && landing_overshoot_m <= 100)) {
      e << "planner.landing_overshoot_m must be in [0, 100], got " << landing_overshoot_m;
    }
    else if (!(reject_score_factor >= 1 && reject_score_factor <= 1000)) e << "planner.reject_score_factor must be in [1, 1000], got " << reject_score_factor;
    else if (!(state_abort_timeout_s > state_hold_timeout_s)) e << "planner.state_abort_timeout_s must exceed state_hold_timeout_s";
    else if (!(min_agl_m >= 0 && max_agl_m > min_agl_m)) e << "planner.min_agl_m / max_agl_m must satisfy 0 <= min < max";
    else if (!(hover_height_m >= min_agl_m && hover_height_m <= max_agl_m)) e << "planner.hover_height_m must lie within the AGL bounds";
    else if (!(slow_descent_agl_m < hover_height_m)) e << "planner.slow_descent_agl_m must be below hover_height_m";
    else if (cruise_speed_mps > max_speed_mps || spiral_speed_mps > max_speed_mps) e << "planner speeds must not exceed planner.max_speed_mps";
  }
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

Planner::Planner(const PlannerOptions& options) : o_(options) {}

Status Planner::Enable(const VehicleFix& fix, double ground_z_m) {
  TD_RETURN_IF_ERROR(o_.Validate());
  if (!fix.enu.allFinite() || !std::isfinite(ground_z_m)) return Status::Error("planner: enable position is not finite");
  const double agl = fix.enu.z() - ground_z_m;
  if (agl < o_.min_agl_m || agl > o_.max_agl_m) {
    return Status::Error("planner: enable altitude " + std::to_string(agl) + " m AGL is outside the envelope");
  }
  centre_ = fix.enu;
  ground_z_ = ground_z_m;
  altitude_ = fix.enu.z();
  last_position_ = fix.enu;
  // Outward square spiral of vertices: legs d, d, 2d, 2d, 3d, ... (seed fig. 2.4), inside the geofence.
  box_.clear();
  const Eigen::Vector2d dirs[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};
  Eigen::Vector2d p = fix.enu.head<2>();
  for (int leg = 0;; ++leg) {
    const Eigen::Vector2d q = p + dirs[leg % 4] * (o_.leg_spacing_m * (leg / 2 + 1));
    if ((q - centre_.head<2>()).norm() > o_.geofence_radius_m * 0.95) break;
    box_.push_back(q);
    p = q;
  }
  if (box_.empty()) return Status::Error("planner: geofence too small for one box-search leg");
  box_index_ = box_reached_ = 0;
  rejected_.clear();
  site_.reset();
  phase_ = Phase::kBoxSearch;
  return Status::Ok();
}

Planner::OperatorOutcome Planner::OnOperator(OperatorCommand command, uint32_t sequence, OperatorSource source) {
  std::optional<uint32_t>& last = last_sequence_[static_cast<int>(source)];
  if (last && !SequenceAfter(sequence, *last)) return OperatorOutcome::kDuplicate;  // duplicate or out of order
  last = sequence;
  switch (command) {
    case OperatorCommand::kAbort:
      hold_point_ = last_position_;
      phase_ = Phase::kAbort;
      return OperatorOutcome::kTaken;
    case OperatorCommand::kApproveLanding:
      if (phase_ != Phase::kHoldForApproval) return OperatorOutcome::kNotNow;
      approved_ = true;
      return OperatorOutcome::kTaken;
    case OperatorCommand::kRejectSite:
      if (phase_ != Phase::kSpiral && phase_ != Phase::kHoldForApproval) return OperatorOutcome::kNotNow;
      RejectSite();
      return OperatorOutcome::kTaken;
    case OperatorCommand::kResumeSearch:
      if (phase_ == Phase::kDisabled || phase_ == Phase::kLanded) return OperatorOutcome::kNotNow;
      site_.reset();
      phase_ = Phase::kBoxSearch;
      return OperatorOutcome::kTaken;
  }
  return OperatorOutcome::kNotNow;
}

void Planner::RejectSite() {
  if (site_) rejected_.push_back(site_->id);
  site_.reset();
  approved_ = false;
  phase_ = Phase::kBoxSearch;  // the next Step picks another candidate, if any
}

bool Planner::PickCandidate(const CandidateSource& candidates, const Eigen::Vector3d& at) {
  for (const Candidate& c : candidates.Candidates()) {
    if (std::find(rejected_.begin(), rejected_.end(), c.id) != rejected_.end()) continue;
    if (!c.en.allFinite() || !std::isfinite(c.ground_z_m) || !std::isfinite(c.score)) continue;
    if ((c.en - at.head<2>()).norm() > o_.max_candidate_distance_m) continue;
    if ((c.en - centre_.head<2>()).norm() > o_.geofence_radius_m * 0.95) continue;
    EnterSpiral(c, at);
    return true;
  }
  return false;
}

void Planner::EnterSpiral(const Candidate& c, const Eigen::Vector3d& from) {
  site_ = c;
  site_resolved_ = c.resolved;
  site_score_at_choice_ = c.score;
  approved_ = false;
  path_.clear();
  const Eigen::Vector3d hover(c.en.x(), c.en.y(), c.ground_z_m + o_.hover_height_m);
  const int n = o_.spiral_turns * o_.spiral_points_per_turn;
  const double a0 = std::atan2(from.y() - c.en.y(), from.x() - c.en.x());
  for (int k = 1; k <= n; ++k) {
    const double f = static_cast<double>(k) / n;  // 0 -> 1 along the spiral
    const double r = o_.spiral_radius_m * (1 - f);
    const double a = a0 + 2 * M_PI * o_.spiral_turns * f;
    const double z = from.z() + f * (hover.z() - from.z());
    path_.emplace_back(c.en.x() + r * std::cos(a), c.en.y() + r * std::sin(a), z);
  }
  path_.back() = hover;
  path_index_ = 0;
  phase_ = Phase::kSpiral;
}

WaypointCommand Planner::Command(const Eigen::Vector3d& from, const std::vector<Eigen::Vector3d>& path, size_t i,
                                 double speed, FlightMode mode) const {
  WaypointCommand c;
  c.past = i == 0 ? from : path[i - 1];
  c.current = path[i];
  c.next = i + 1 < path.size() ? path[i + 1] : path[i];
  c.v_cruise1 = c.v_cruise2 = static_cast<float>(speed);
  // Vertical speed that keeps the leg a straight 3-D line at the cruise speed.
  const double run = (c.current - c.past).head<2>().norm(), rise = std::abs(c.current.z() - c.past.z());
  const double needed = run > 1 ? speed * rise / run : speed * 0.25;
  c.v_vert = static_cast<float>(std::min(o_.max_vertical_speed_mps, std::max({0.5, speed * 0.25, needed})));
  c.yaw_rate = static_cast<float>(o_.yaw_rate_rps);
  c.mode = mode;
  return c;
}

std::pair<double, double> Planner::AltitudeBounds(bool landing) const {
  double lo = (landing ? 0.0 : o_.min_agl_m) + ground_z_;
  // Landing: down to the final descent's aim, below the map's ground at the site.
  if (landing && site_) lo = std::min(lo, site_->ground_z_m - o_.landing_overshoot_m);
  return {lo, o_.max_agl_m + ground_z_};
}

WaypointCommand Planner::ApplyEnvelope(WaypointCommand c) const {
  const bool landing = phase_ == Phase::kDescent || phase_ == Phase::kFinalDescent || phase_ == Phase::kLanded;
  const auto bounds = AltitudeBounds(landing);  // (not a structured binding: clang 14 cannot capture one)
  const double lo = bounds.first, hi = bounds.second;
  auto clamp_point = [&](Eigen::Vector3d p) {
    Eigen::Vector2d d = p.head<2>() - centre_.head<2>();
    const double r = d.norm(), lim = o_.geofence_radius_m;
    if (r > lim) p.head<2>() = centre_.head<2>() + d * (lim / r);
    p.z() = std::clamp(p.z(), lo, hi);
    return p;
  };
  c.past = clamp_point(c.past);
  c.current = clamp_point(c.current);
  c.next = clamp_point(c.next);
  c.v_cruise1 = std::clamp(c.v_cruise1, 0.0f, static_cast<float>(o_.max_speed_mps));
  c.v_cruise2 = std::clamp(c.v_cruise2, 0.0f, static_cast<float>(o_.max_speed_mps));
  c.v_vert = std::clamp(c.v_vert, 0.0f, static_cast<float>(o_.max_vertical_speed_mps));
  c.yaw_rate = std::clamp(c.yaw_rate, 0.0f, static_cast<float>(o_.max_yaw_rate_rps));
  return c;
}

bool Planner::InEnvelope(const WaypointCommand& c) const {
  const auto [lo, hi] = AltitudeBounds(c.mode == FlightMode::kLanding);
  for (const Eigen::Vector3d& p : {c.past, c.current, c.next}) {
    if (!p.allFinite()) return false;
    if ((p.head<2>() - centre_.head<2>()).norm() > o_.geofence_radius_m + 1e-6) return false;
    if (p.z() < lo - 1e-6 || p.z() > hi + 1e-6) return false;
  }
  return c.v_cruise1 >= 0 && c.v_cruise1 <= o_.max_speed_mps && c.v_cruise2 >= 0 && c.v_cruise2 <= o_.max_speed_mps &&
         c.v_vert >= 0 && c.v_vert <= o_.max_vertical_speed_mps && c.yaw_rate >= 0 && c.yaw_rate <= o_.max_yaw_rate_rps;
}

std::optional<WaypointCommand> Planner::Step(double now, const std::optional<VehicleFix>& fix, const CandidateSource& cands) {
  if (phase_ == Phase::kDisabled) return std::nullopt;
  auto hold_here = [&](FlightMode mode) {
    WaypointCommand c;
    c.past = c.current = c.next = hold_point_;
    c.v_cruise1 = c.v_cruise2 = 0;
    c.v_vert = static_cast<float>(std::min(1.0, o_.max_vertical_speed_mps));
    c.yaw_rate = static_cast<float>(std::min(o_.yaw_rate_rps, o_.max_yaw_rate_rps));
    c.mode = mode;
    return ApplyEnvelope(c);
  };
  // Loss of vehicle state: hold after a short gap, abort after a long one.
  const bool fresh = fix && fix->enu.allFinite() && now - fix->t_s <= o_.state_hold_timeout_s;
  if (phase_ != Phase::kAbort && phase_ != Phase::kLanded) {
    const double age = fix ? now - fix->t_s : 1e300;
    if (age > o_.state_abort_timeout_s) {
      hold_point_ = last_position_;
      phase_ = Phase::kAbort;
    } else if (!fresh) {
      if (phase_ != Phase::kStateLossHold) {
        before_loss_ = phase_;
        hold_point_ = last_position_;
        phase_ = Phase::kStateLossHold;
      }
      return hold_here(FlightMode::kHold);
    } else if (phase_ == Phase::kStateLossHold) {
      phase_ = before_loss_;
    }
  }
  if (fresh) last_position_ = fix->enu;
  const Eigen::Vector3d at = last_position_;
  // Envelope breach: the vehicle itself outside the geofence.
  if (phase_ != Phase::kAbort && (at.head<2>() - centre_.head<2>()).norm() > o_.geofence_radius_m) {
    hold_point_ = at;
    phase_ = Phase::kAbort;
  }
  auto reached = [&](const Eigen::Vector3d& p) { return (p - at).norm() <= o_.waypoint_reached_m; };
  // Vision may reject the site while we approach it.
  if ((phase_ == Phase::kSpiral || phase_ == Phase::kHoldForApproval) && site_) {
    const auto list = cands.Candidates();
    const auto it = std::find_if(list.begin(), list.end(), [&](const Candidate& c) { return c.id == site_->id; });
    if (it == list.end() || it->score > o_.reject_score_factor * std::max(site_score_at_choice_, 1e-9)) RejectSite();
    else {
      site_resolved_ = site_->resolved = it->resolved;
      site_->obstacle_resolved_m = it->obstacle_resolved_m;
      site_->obstacle_kernel_m = it->obstacle_kernel_m;
      site_->obstacle_unresolved_fraction = it->obstacle_unresolved_fraction;
    }
  }
  switch (phase_) {
    case Phase::kBoxSearch: {
      if (PickCandidate(cands, at)) return Step(now, fix, cands);
      // Reached the vertex — or already at the one after it (the flight computer carried on to NextWP).
      auto near = [&](size_t k) { return (box_[k % box_.size()] - at.head<2>()).norm() <= o_.waypoint_reached_m; };
      if (box_index_ < box_.size() && near(box_index_ + 1)) {
        ++box_index_;
        ++box_reached_;
      }
      if (box_index_ < box_.size() && near(box_index_)) {
        ++box_index_;
        ++box_reached_;
      }
      if (box_index_ >= box_.size()) box_index_ = 0;  // start the pattern over
      std::vector<Eigen::Vector3d> path;
      for (const auto& v : box_) path.emplace_back(v.x(), v.y(), altitude_);
      return ApplyEnvelope(Command(at, path, box_index_, o_.cruise_speed_mps, FlightMode::kBoxSearch));
    }
    case Phase::kSpiral: {
      while (path_index_ + 1 < path_.size() && (reached(path_[path_index_]) || reached(path_[path_index_ + 1]))) ++path_index_;
      if (path_index_ + 1 == path_.size() && reached(path_.back())) {
        phase_ = Phase::kHoldForApproval;
        hold_point_ = path_.back();
        hold_since_s_ = now;
        return hold_here(FlightMode::kHold);
      }
      return ApplyEnvelope(Command(at, path_, path_index_, o_.spiral_speed_mps, FlightMode::kSpiralSearch));
    }
    case Phase::kHoldForApproval: {
      const bool unresolved = o_.require_resolved && !site_resolved_;
      if (unresolved && now - hold_since_s_ > o_.resolve_timeout_s) {
        RejectSite();  // the closer look did not resolve it: the next candidate
        return Step(now, fix, cands);
      }
      if (!approved_ || unresolved) return hold_here(FlightMode::kHold);
      phase_ = Phase::kDescent;
      path_ = {Eigen::Vector3d(site_->en.x(), site_->en.y(), site_->ground_z_m + o_.slow_descent_agl_m),
               Eigen::Vector3d(site_->en.x(), site_->en.y(), site_->ground_z_m - o_.landing_overshoot_m)};
      path_index_ = 0;
      return Step(now, fix, cands);
    }
    case Phase::kDescent:
    case Phase::kFinalDescent: {
      if (phase_ == Phase::kDescent && reached(path_[0])) {
        phase_ = Phase::kFinalDescent;
        contact_z_ = at.z();
        contact_t_ = now;
      }
      if (phase_ == Phase::kFinalDescent) {
        // Contact: the height stops falling (the ground, wherever it really is
        // within the map's error), not a height the map promised.
        if (at.z() < contact_z_ - 0.05) {
          contact_z_ = at.z();
          contact_t_ = now;
        }
        if (now - contact_t_ >= o_.contact_settle_s && at.z() <= site_->ground_z_m + o_.contact_band_m) {
          phase_ = Phase::kLanded;
          hold_point_ = path_[1];
          return hold_here(FlightMode::kLanding);
        }
      }
      const size_t i = phase_ == Phase::kDescent ? 0 : 1;
      WaypointCommand c = Command(hold_point_, path_, i, 0.0, FlightMode::kLanding);
      c.past = Eigen::Vector3d(site_->en.x(), site_->en.y(), at.z());  // approach straight down
      c.v_vert = static_cast<float>(phase_ == Phase::kDescent ? o_.descent_speed_mps : o_.final_descent_speed_mps);
      return ApplyEnvelope(c);
    }
    case Phase::kLanded:
      return hold_here(FlightMode::kLanding);
    case Phase::kAbort:
      return hold_here(FlightMode::kAbort);
    case Phase::kStateLossHold:
    case Phase::kDisabled:
      break;
  }
  return hold_here(FlightMode::kHold);
}

}  // namespace touchdown::planner
