#include "daemon/pipeline/planner_stage.h"

#include <cmath>
#include <sstream>

namespace touchdown {
namespace {

struct NoCandidates final : planner::CandidateSource {
  std::vector<planner::Candidate> Candidates() const override { return {}; }
};

}  // namespace

Status PlannerStageOptions::Validate() const {
  TD_RETURN_IF_ERROR(planner.Validate());
  TD_RETURN_IF_ERROR(mavlink.Validate(/*need_url=*/protocol == link::Protocol::kMavlink));
  if (protocol == link::Protocol::kTouchdown) TD_RETURN_IF_ERROR(serial.Validate());
  if (!(step_hz > 0 && step_hz <= 100)) return Status::Error("planner.step_hz must be in (0, 100]" + Got(step_hz));
  if (!(heartbeat_hz > 0 && heartbeat_hz <= 10)) return Status::Error("link.heartbeat_hz must be in (0, 10]" + Got(heartbeat_hz));
  if (!(max_plausible_speed_mps > planner.max_speed_mps && max_plausible_speed_mps <= 1000)) {
    return Status::Error("planner.max_plausible_speed_mps must exceed planner.max_speed_mps (" + std::to_string(planner.max_speed_mps) + ") and be at most 1000" +
                         Got(max_plausible_speed_mps));
  }
  if (jump_accept_count < 1 || jump_accept_count > 1000) return Status::Error("planner.jump_accept_count must be in [1, 1000]" + Got(jump_accept_count));
  if (origin) TD_RETURN_IF_ERROR(ValidateGeodetic(*origin, "world origin"));
  if (enable_ground_height_m && !std::isfinite(*enable_ground_height_m)) return Status::Error("planner.ground_height_m must be finite" + Got(*enable_ground_height_m));
  return Status::Ok();
}

PlannerStage::PlannerStage(const PlannerStageOptions& options, Clock* clock, const planner::CandidateSource* candidates)
    : o_(options),
      clock_(clock),
      candidates_(candidates),
      link_(link::MakeVehicleLink(options.protocol, options.serial, options.mavlink, clock)),
      planner_(options.planner) {}

Status PlannerStage::Open() {
  TD_RETURN_IF_ERROR(o_.Validate());
  const Status s = link_->Open();
  const double retry_s = o_.protocol == link::Protocol::kMavlink ? o_.mavlink.reopen_interval_s : o_.serial.reopen_interval_s;
  if (!s.ok()) Log(s.message() + " (retrying every " + std::to_string(retry_s) + " s)");
  return Status::Ok();
}

void PlannerStage::Log(const std::string& s) const {
  if (log_) log_(s);
}

void PlannerStage::Handle(const link::Message& m, double now) {
  if (const auto* s = std::get_if<link::StateMsg>(&m)) {
    if (!(s->status & 0x2)) {  // GPS not valid: not a fix
      ++counters_.states_rejected;
      return;
    }
    const Geodetic g = link::ToGeodetic(link::GeoPoint{s->lat_rad, s->lon_rad, s->height_m});
    if (!frame_) {
      frame_ = std::make_unique<LocalFrame>(o_.origin ? *o_.origin : g);
      const Eigen::Vector3d enu = frame_->ToEnu(g);
      const double ground_h = o_.enable_ground_height_m.value_or(0.0);
      if (!o_.enable_ground_height_m) Log("no ground height configured: assuming 0 m WGS84 under the enable point");
      const double ground_z = frame_->ToEnu(Geodetic{g.lat_deg, g.lon_deg, ground_h}).z();
      const Status st = planner_.Enable(planner::VehicleFix{now, enu}, ground_z);
      if (!st.ok()) {
        Log("cannot enable: " + st.message());
        frame_.reset();
        return;
      }
      std::ostringstream os;
      os.precision(9);
      os << "enabled at lat " << g.lat_deg << " lon " << g.lon_deg << " height " << g.height_m << " m ("
         << (s->height_m - ground_h) << " m AGL); box search with "
         << planner_.box_vertices().size() << " vertices";
      Log(os.str());
    }
    const planner::VehicleFix f{now, frame_->ToEnu(g)};
    auto plausible = [&](const planner::VehicleFix& from) {
      const double dt = std::max(f.t_s - from.t_s, 0.05);  // arrival jitter: never less than half a STATE period
      return (f.enu - from.enu).norm() <= o_.max_plausible_speed_mps * dt + 5.0;
    };
    if (fix_ && !plausible(*fix_)) {
      jump_run_ = jump_ && plausible(*jump_) ? jump_run_ + 1 : 1;
      jump_ = f;
      if (jump_run_ < o_.jump_accept_count) {
        ++counters_.state_jumps_rejected;
        if (jump_run_ == 1) {
          std::ostringstream os;
          os << "STATE jumped " << (f.enu - fix_->enu).norm() << " m: rejected until it is confirmed";
          Log(os.str());
        }
        return;
      }
      ++counters_.state_jumps_accepted;
      Log("STATE jump confirmed by " + std::to_string(jump_run_) + " consecutive fixes: accepted");
    }
    jump_.reset();
    jump_run_ = 0;
    fix_ = f;
    ++counters_.states;  // accepted
    if (state_observer_) state_observer_(*s);
  } else if (const auto* op = std::get_if<link::OperatorMsg>(&m)) {
    ++counters_.operator_commands;
    const auto outcome = planner_.OnOperator(op->command, op->sequence, planner::Planner::OperatorSource::kLink);
    if (outcome == planner::Planner::OperatorOutcome::kDuplicate) ++counters_.operator_ignored;
    Log(std::string("operator command ") + std::to_string(static_cast<int>(op->command)) + " seq " +
        std::to_string(op->sequence) +
        (outcome == planner::Planner::OperatorOutcome::kDuplicate ? " ignored (duplicate or out of order)"
         : outcome == planner::Planner::OperatorOutcome::kNotNow  ? " not applicable in this phase"
                                                                  : ""));
  } else if (std::holds_alternative<link::HeartbeatMsg>(m)) {
    ++counters_.heartbeats_in;
  }
}

std::future<planner::Planner::OperatorOutcome> PlannerStage::InjectOperator(link::OperatorCommand command) {
  std::lock_guard lock(inject_mutex_);
  injected_.emplace_back(command, std::promise<planner::Planner::OperatorOutcome>());
  return injected_.back().second.get_future();
}

PlannerStage::Health PlannerStage::health() const {
  std::lock_guard lock(health_mutex_);
  return health_;
}

void PlannerStage::RunOnce(double poll_s) {
  for (const link::Message& m : link_->Poll(poll_s)) Handle(m, clock_->Now().seconds());
  for (const ImuSample& s : link_->TakeImu())
    if (imu_observer_) imu_observer_(s);
  {
    std::lock_guard lock(health_mutex_);
    health_ = {counters_, link_->decoder_counters()};
  }
  std::vector<std::pair<link::OperatorCommand, std::promise<planner::Planner::OperatorOutcome>>> injected;
  {
    std::lock_guard lock(inject_mutex_);
    injected.swap(injected_);
  }
  for (auto& [c, promise] : injected) {
    // The monitor's own sequence space: its commands never consume the link's numbers.
    const auto outcome = planner_.OnOperator(c, ++monitor_sequence_, planner::Planner::OperatorSource::kMonitor);
    ++counters_.operator_commands;
    Log("monitor: operator command " + std::to_string(static_cast<int>(c)) +
        (outcome == planner::Planner::OperatorOutcome::kTaken ? "" : " not applicable in this phase"));
    promise.set_value(outcome);
  }
  const double now = clock_->Now().seconds();
  if (now >= next_heartbeat_) {
    (void)link_->Send(link::HeartbeatMsg{now, 0, 0});
    next_heartbeat_ = now + 1 / o_.heartbeat_hz;
  }
  if (!frame_ || now < next_step_) return;
  next_step_ = std::max(next_step_ + 1 / o_.step_hz, now);
  static const NoCandidates kNone;
  const auto cmd = planner_.Step(now, fix_, candidates_ ? *candidates_ : kNone);
  if (planner_.phase() != last_phase_) {
    if (last_phase_ == planner::Phase::kHoldForApproval && last_candidate_ && !last_candidate_->resolved) {
      std::ostringstream os;
      os << "site " << last_candidate_->id
         << (planner_.phase() == planner::Phase::kDescent ? " NOT RESOLVED, descending (planner.require_resolved false): "
                                                          : " not resolved at the hover: ")
         << "a narrowest obstacle could stand "
         << last_candidate_->obstacle_resolved_m << " m high where its cells resolve, "
         << 100 * last_candidate_->obstacle_unresolved_fraction << " % of the disc not resolved (kernels up to "
         << last_candidate_->obstacle_kernel_m << " m)";
      Log(os.str());
    }
    std::string extra;
    if (const auto site = planner_.site(); site && (planner_.phase() == planner::Phase::kSpiral)) {
      std::ostringstream os;
      os << " towards candidate " << site->id << " at E " << site->en.x() << " N " << site->en.y() << " m";
      extra = os.str();
    }
    Log("phase " + planner::PhaseName(last_phase_) + " -> " + planner::PhaseName(planner_.phase()) + extra);
    last_phase_ = planner_.phase();
  } else if (const auto site = planner_.site(); site && last_site_ && site->id != *last_site_) {
    // Vision rejected the site on the way (it left the candidate list or its score worsened) and the planner took another.
    std::ostringstream os;
    os << "site " << *last_site_ << " rejected by vision; now towards candidate " << site->id << " at E " << site->en.x() << " N "
       << site->en.y() << " m";
    Log(os.str());
  }
  if (const auto site = planner_.site()) last_site_ = site->id;
  last_candidate_ = planner_.site();
  published_phase_.store(planner_.phase());
  if (!cmd) return;
  if (!planner_.InEnvelope(*cmd)) {  // belt and braces: the planner clamps already
    ++counters_.envelope_blocked;
    return;
  }
  const link::WaypointMsg w = link::ToWaypointMsg(*cmd, *frame_, now);
  if (link_->Send(w).ok()) ++counters_.waypoints_sent;
  else ++counters_.send_failures;
}

void PlannerStage::Run(const std::atomic<bool>& stop) {
  while (!stop) RunOnce();
}

std::vector<planner::Candidate> SiteCandidate::Candidates() const {
  if (!stage_ || !stage_->frame() || stage_->planner().box_vertices_reached() < after_) return {};
  const Eigen::Vector3d w = site_(*stage_->frame());
  planner::Candidate c;
  c.id = id_;
  c.en = w.head<2>();
  c.ground_z_m = w.z();
  c.score = 0;
  return {c};
}

}  // namespace touchdown
