#pragma once
// High-level planner (seed §2.6, §6.3.2; DESIGN §9): outward box search
// from the enable point, a descending spiral to a hover point above a
// landing candidate (re-examined all the way), hold for the operator's
// approval, constant-speed vertical descent then a slower final descent.
// Abort at any time; loss of vehicle state holds, then aborts. Every command
// passes the safety envelope before it is returned. Pure logic: the vehicle
// link turns commands into WAYPOINT packets.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "modules/common/status.h"
#include "modules/link/protocol.h"

namespace touchdown::planner {

// The wire's enums and waypoint (DESIGN §10), shared with the link so no
// conversion can drift: the planner's commands are the link's EnuWaypoint.
using FlightMode = link::FlightMode;
using OperatorCommand = link::OperatorCommand;
using WaypointCommand = link::EnuWaypoint;

enum class Phase { kDisabled, kBoxSearch, kSpiral, kHoldForApproval, kDescent, kFinalDescent, kLanded, kStateLossHold, kAbort };
std::string PhaseName(Phase p);

struct PlannerOptions {
  double leg_spacing_m = 80;           // box-search leg increment (about the camera footprint width)
  double cruise_speed_mps = 8;
  double spiral_speed_mps = 4;
  double spiral_radius_m = 60;         // first turn's radius around the candidate
  int spiral_turns = 2;
  int spiral_points_per_turn = 12;     // finer waypoints than the box search
  double hover_height_m = 25;          // hover point above the candidate's ground
  double slow_descent_agl_m = 5;       // constant-speed descent to here, then slower to the ground
  double descent_speed_mps = 1.0;
  double final_descent_speed_mps = 0.3;
  // Touchdown. The map's ground under the site is an estimate (tenths of a
  // metre off on the vehicle's own stamps), so the final descent aims
  // `landing_overshoot_m` below it and goes on down to contact at the final
  // descent speed; the flight computer stops on the ground. Landed: the
  // descent has stalled for `contact_settle_s` (under 5 cm of height lost)
  // no higher than `contact_band_m` above the map's ground.
  double landing_overshoot_m = 1.5;
  double contact_band_m = 1.0;
  double contact_settle_s = 2.0;
  double yaw_rate_rps = 0.35;
  double max_candidate_distance_m = 400;
  double reject_score_factor = 1.5;    // vision rejects a site whose score worsens past this x its score when chosen
  // At the hover, a site the map has not resolved (Candidate::resolved: its
  // cells too coarse to find the obstacles the landing test must) is held
  // over this long for the spiral's last references to reach the map, then
  // rejected. Approval never starts a descent onto an unresolved site.
  // require_resolved false: approval alone starts the descent, resolved or
  // not (a simulation whose own stamps cannot resolve sites yet; the log
  // says so at every such descent). Never on a vehicle.
  bool require_resolved = true;
  double resolve_timeout_s = 30;
  double waypoint_reached_m = 4;
  double state_hold_timeout_s = 0.5;   // no STATE for this long: HOLD
  double state_abort_timeout_s = 15;   // ... for this long: ABORT
  // Safety envelope.
  double geofence_radius_m = 1500;     // around the enable point
  double min_agl_m = 10;               // except descending to land
  double max_agl_m = 500;
  double max_speed_mps = 12;
  double max_vertical_speed_mps = 3;
  double max_yaw_rate_rps = 1.0;
  Status Validate() const;
};

struct Candidate {
  uint64_t id = 0;
  Eigen::Vector2d en = Eigen::Vector2d::Zero();  // [m] world east, north
  double ground_z_m = 0;
  double score = 0;  // lower is better
  // The map resolves the obstacles its landing test must find here
  // (map::SiteQuality::resolved). An unresolved candidate is a place to
  // look at closer (the spiral down to the hover), never to descend onto.
  bool resolved = true;
  // For the log: the map's resolved obstacle bound and kernel there
  // (map::SiteQuality::obstacle_resolved_m, obstacle_kernel_m).
  double obstacle_resolved_m = 0, obstacle_kernel_m = 0, obstacle_unresolved_fraction = 0;
};

// The map's candidate queue, best first (map::LandingScorer through an adapter).
class CandidateSource {
 public:
  virtual ~CandidateSource() = default;
  virtual std::vector<Candidate> Candidates() const = 0;
};

struct VehicleFix {
  double t_s = 0;
  Eigen::Vector3d enu = Eigen::Vector3d::Zero();
};


// RFC 1982 serial-number order for 32-bit sequence numbers: a comes after
// b when it is less than 2^31 ahead of it (modulo 2^32).
inline bool SequenceAfter(uint32_t a, uint32_t b) { return a != b && static_cast<uint32_t>(a - b) < 0x80000000u; }

class Planner {
 public:
  explicit Planner(const PlannerOptions& options);

  // Enables at the vehicle's position and altitude; `ground_z_m` is the
  // ground height there (AGL bounds are taken from it).
  Status Enable(const VehicleFix& fix, double ground_z_m);
  // Operator commands. Each source (the flight computer's link, the
  // monitor) numbers its commands in its own sequence space; a duplicate or
  // out-of-order number from a source is ignored (kDuplicate). Numbers
  // compare in serial-number arithmetic (RFC 1982), so a source's counter
  // may wrap past 0xFFFFFFFF. kNotNow: new, but the phase does not accept
  // the command (approve outside hold-for-approval, reject with no site,
  // resume when disabled or landed); nothing changed.
  enum class OperatorSource { kLink = 0, kMonitor = 1 };
  enum class OperatorOutcome { kTaken, kDuplicate, kNotNow };
  OperatorOutcome OnOperator(OperatorCommand command, uint32_t sequence, OperatorSource source = OperatorSource::kLink);
  // One planning step with the latest vehicle fix (nullopt: none yet).
  std::optional<WaypointCommand> Step(double now_s, const std::optional<VehicleFix>& latest, const CandidateSource& candidates);

  Phase phase() const { return phase_; }
  std::optional<Candidate> site() const { return site_; }
  // The chosen site as the map last judged it: resolved (Candidate::resolved).
  bool site_resolved() const { return site_resolved_; }
  const std::vector<Eigen::Vector2d>& box_vertices() const { return box_; }
  // Box-search vertices reached since Enable (keeps counting when the pattern starts over).
  size_t box_vertices_reached() const { return box_reached_; }
  // True when `cmd` satisfies the envelope (used by tests and the link).
  bool InEnvelope(const WaypointCommand& cmd) const;

 private:
  void EnterSpiral(const Candidate& c, const Eigen::Vector3d& from);
  bool PickCandidate(const CandidateSource& candidates, const Eigen::Vector3d& at);
  void RejectSite();
  WaypointCommand Command(const Eigen::Vector3d& from, const std::vector<Eigen::Vector3d>& path, size_t index,
                          double speed, FlightMode mode) const;
  WaypointCommand ApplyEnvelope(WaypointCommand cmd) const;
  // Allowed world-z range for a command: [min AGL, max AGL] over the enable
  // point's ground, down to the site's ground when landing.
  std::pair<double, double> AltitudeBounds(bool landing) const;

  PlannerOptions o_;
  Phase phase_ = Phase::kDisabled, before_loss_ = Phase::kDisabled;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  double ground_z_ = 0, altitude_ = 0;
  double contact_z_ = 0, contact_t_ = 0;  // the final descent's lowest height so far, and when it was reached
  bool site_resolved_ = false;
  double hold_since_s_ = 0;  // when the hover over the site began
  std::vector<Eigen::Vector2d> box_;
  size_t box_index_ = 0, box_reached_ = 0;
  std::vector<Eigen::Vector3d> path_;  // spiral, hover, descents
  size_t path_index_ = 0;
  std::optional<Candidate> site_;
  double site_score_at_choice_ = 0;
  std::vector<uint64_t> rejected_;
  std::optional<uint32_t> last_sequence_[2];  // per OperatorSource
  bool approved_ = false;
  Eigen::Vector3d last_position_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d hold_point_ = Eigen::Vector3d::Zero();
};

}  // namespace touchdown::planner
