#pragma once
// The planner stage (DESIGN §1): the planner thread and the vehicle link in
// one loop. Reads STATE / HEARTBEAT / OPERATOR from the serial link, enables
// the planner at the first valid STATE (GPS valid), steps it at `step_hz`
// and sends every command — already through the safety envelope — as a
// WAYPOINT packet, plus a 1 Hz HEARTBEAT. Each command is checked against
// the envelope once more right before it is encoded; one outside it is not
// sent (counted). The world frame is `origin` if given, else the enable point.

#include <atomic>
#include <future>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "modules/common/clock.h"
#include "modules/common/geodesy.h"
#include "modules/link/mavlink/vehicle.h"
#include "modules/link/serial_port.h"
#include "planner/planner.h"

namespace touchdown {

struct PlannerStageOptions {
  planner::PlannerOptions planner;
  // The vehicle link: the seed's protocol on `serial`, or MAVLink 2 on `mavlink.url` (issue 24).
  link::Protocol protocol = link::Protocol::kTouchdown;
  link::SerialOptions serial;
  link::mavlink::MavlinkOptions mavlink;
  double step_hz = 10;
  double heartbeat_hz = 1;
  // A STATE implying a faster move than this since the last accepted one is
  // a GPS jump: rejected, unless `jump_accept_count` consecutive fixes agree
  // with each other on the new position (the solution re-converged there).
  double max_plausible_speed_mps = 60;
  int jump_accept_count = 10;
  std::optional<Geodetic> origin;     // world frame; default: the enable point
  // WGS84 ground height under the enable point (AGL bounds); unset: 0 m (sea level), logged.
  std::optional<double> enable_ground_height_m;
  Status Validate() const;
};

class PlannerStage {
 public:
  struct Counters {
    // states: accepted fixes; states_rejected: GPS not valid.
    uint64_t states = 0, states_rejected = 0, state_jumps_rejected = 0, state_jumps_accepted = 0, operator_commands = 0, operator_ignored = 0, heartbeats_in = 0;
    uint64_t waypoints_sent = 0, send_failures = 0, envelope_blocked = 0;
  };

  // `candidates` are in the world frame (see frame()); they may be asked for
  // only after enable.
  PlannerStage(const PlannerStageOptions& options, Clock* clock, const planner::CandidateSource* candidates);

  // Validates, opens the port (a missing device is retried).
  Status Open();
  // One iteration: read the link for up to `poll_s`, step and send if due.
  void RunOnce(double poll_s = 0.005);
  // Loops until `stop` becomes true.
  void Run(const std::atomic<bool>& stop);

  planner::Phase phase() const { return planner_.phase(); }
  // An operator command from the monitor, from any thread: handled at the
  // next RunOnce like an OPERATOR packet, numbered in the monitor's own
  // sequence space (the link's is the flight computer's). The future says
  // whether the planner took it or its phase does not accept it.
  std::future<planner::Planner::OperatorOutcome> InjectOperator(link::OperatorCommand command);
  // The phase as of the last step, safe to read from another thread while Run() runs.
  planner::Phase published_phase() const { return published_phase_.load(); }
  const planner::Planner& planner() const { return planner_; }
  bool enabled() const { return frame_ != nullptr; }
  const LocalFrame* frame() const { return frame_.get(); }  // null until enabled
  const Counters& counters() const { return counters_; }
  const link::VehicleLink& link() const { return *link_; }
  // The MAVLink adapter when link.protocol is mavlink (null otherwise).
  const link::mavlink::VehicleAdapter* mavlink() const { return dynamic_cast<const link::mavlink::VehicleAdapter*>(link_.get()); }
  // The STATE and link-decoder counters as of the last RunOnce, safe to read
  // from another thread while Run() runs (the sim mission's fault campaign).
  struct Health {
    Counters counters;
    link::Decoder::Counters decoder;
  };
  Health health() const;
  // Called on the planner's thread with every accepted STATE (GPS valid, not
  // a rejected jump), right after it arrived; set before Run().
  void SetStateObserver(std::function<void(const link::StateMsg&)> f) { state_observer_ = std::move(f); }
  // Called on the stage's thread with the link's IMU samples (VehicleLink::TakeImu).
  void SetImuObserver(std::function<void(const ImuSample&)> f) { imu_observer_ = std::move(f); }
  // Every phase change and notable event, as a log line.
  void SetLogger(std::function<void(const std::string&)> log) {
    log_ = std::move(log);
    link_->SetLogger(log_);
  }

 private:
  void Handle(const link::Message& m, double now);
  void Log(const std::string& s) const;

  PlannerStageOptions o_;
  Clock* clock_;
  const planner::CandidateSource* candidates_;
  std::unique_ptr<link::VehicleLink> link_;
  planner::Planner planner_;
  std::unique_ptr<LocalFrame> frame_;
  std::optional<planner::VehicleFix> fix_;
  std::optional<planner::VehicleFix> jump_;  // last of the consecutive rejected fixes
  int jump_run_ = 0;
  planner::Phase last_phase_ = planner::Phase::kDisabled;
  std::optional<uint64_t> last_site_;
  std::optional<planner::Candidate> last_candidate_;  // the planner's site as the map last judged it (the log)
  std::atomic<planner::Phase> published_phase_{planner::Phase::kDisabled};
  std::mutex inject_mutex_;
  std::vector<std::pair<link::OperatorCommand, std::promise<planner::Planner::OperatorOutcome>>> injected_;
  uint32_t monitor_sequence_ = 0;
  double next_step_ = 0, next_heartbeat_ = 0;
  Counters counters_;
  mutable std::mutex health_mutex_;
  Health health_;
  std::function<void(const std::string&)> log_;
  std::function<void(const link::StateMsg&)> state_observer_;
  std::function<void(const ImuSample&)> imu_observer_;
};

// One known landing site (link checks, closed-loop tests), offered once the
// planner has flown `after_box_vertices` box-search vertices — as the map
// would find a site during the search. `site` maps the stage's world frame
// (known from enable) to the site's world ENU (east, north, ground height).
class SiteCandidate final : public planner::CandidateSource {
 public:
  using Site = std::function<Eigen::Vector3d(const LocalFrame& world)>;
  SiteCandidate(Site site, size_t after_box_vertices = 4, uint64_t id = 1)
      : site_(std::move(site)), after_(after_box_vertices), id_(id) {}
  void Watch(const PlannerStage* stage) { stage_ = stage; }
  std::vector<planner::Candidate> Candidates() const override;

 private:
  Site site_;
  size_t after_;
  uint64_t id_;
  const PlannerStage* stage_ = nullptr;
};

}  // namespace touchdown
