#pragma once
// Flight-computer simulator (issue 7, DESIGN §4/§10). FlightModel is the
// pure kinematics of a small helicopter following three-point waypoints;
// FlightComputerSim wraps it as the flight computer: it speaks the vehicle
// link protocol over a serial device (a pty in tests and `touchdownd sim`),
// takes WAYPOINT packets, and reports 10 Hz STATE from the true trajectory
// through a GPS/INS noise model, 1 Hz HEARTBEAT, and relays the ground
// station's OPERATOR commands.
//
// Flight-computer behaviour by mode:
//   BOX_SEARCH / SPIRAL_SEARCH  fly the track PastWP -> CurrentWP at Vcruise1,
//       then on towards NextWP at Vcruise2 if no new packet has arrived;
//       bank-to-turn (turn rate <= min(yaw_rate, g tan(max_bank) / v)) and
//       slowing before a vertex so the turn passes within `corner_pass_m`;
//       climb/descend towards CurrentWP's height at <= Vvert.
//   HOLD      hover at CurrentWP (translating there at <= max(Vcruise1, hover speed)).
//   LANDING   as HOLD horizontally, descend at Vvert; touching the ground lands.
//   ABORT     stop and hover where the abort was received (the flight computer's own policy).
// No WAYPOINT for `link_loss_hold_s`: hover in place until packets return.

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "modules/common/clock.h"
#include "modules/common/geodesy.h"
#include "modules/common/status.h"
#include "modules/link/mavlink/vehicle.h"
#include "modules/link/protocol.h"
#include "modules/link/serial_port.h"

namespace touchdown::sim {

struct FlightModelOptions {
  double max_accel_mps2 = 2.0;
  double max_bank_deg = 25;
  double corner_pass_m = 1.5;    // slow before a vertex so the turn passes this close to it
  double hover_speed_mps = 1.0;  // horizontal speed limit when hovering at a point
  double position_gain = 0.8;    // [1/s] position-hold loop
  double max_speed_mps = 20;     // airframe limits, whatever the packet says
  double max_vertical_speed_mps = 4;
  // The airframe's attitude follows what the flight path calls for (the
  // turn's bank, the acceleration's pitch, the heading of the velocity)
  // through its attitude loop: bank and pitch with a first-order lag of
  // this time constant, the heading at most max_yaw_rate_dps. An attitude
  // that stepped would read on the sim camera's IMU as an impossible rate
  // (a 25-degree bank in one 20-ms step is 22 rad/s).
  double attitude_time_constant_s = 0.3;
  double max_yaw_rate_dps = 60;
  Status Validate() const;
};

// One WAYPOINT in the local ENU frame.
// What the flight computer flies: the WAYPOINT in its local ENU frame.
using FlightCommand = link::EnuWaypoint;

class FlightModel {
 public:
  FlightModel(const FlightModelOptions& options, const Eigen::Vector3d& start_enu, double start_yaw_rad, double ground_z);

  // Replaces the command (no command yet: hover at the start point).
  void SetCommand(const FlightCommand& c);
  // Hover where the vehicle is now (link lost).
  void HoldHere();
  // Advances by dt seconds (internally in steps of at most 20 ms).
  void Step(double dt);

  const Eigen::Vector3d& position() const { return p_; }  // [m] ENU
  Eigen::Vector3d velocity() const { return Eigen::Vector3d(vh_.x(), vh_.y(), vz_); }
  double yaw() const { return yaw_; }  // [rad] NED heading (0 north, + east)
  double roll() const { return roll_; }
  double pitch() const { return pitch_; }
  double yaw_rate() const { return yaw_rate_; }
  bool landed() const { return landed_; }
  // Terrain under the vehicle (ENU z at east, north) instead of the flat ground_z.
  void SetGround(std::function<double(double, double)> ground_z) { ground_fn_ = std::move(ground_z); }
  const FlightCommand& command() const { return cmd_; }

 private:
  void SubStep(double h);
  double GroundZ() const { return ground_fn_ ? ground_fn_(p_.x(), p_.y()) : ground_z_; }
  std::function<double(double, double)> ground_fn_;
  FlightModelOptions o_;
  FlightCommand cmd_;
  Eigen::Vector3d p_;
  Eigen::Vector2d vh_ = Eigen::Vector2d::Zero();
  double vz_ = 0, yaw_, roll_ = 0, pitch_ = 0, yaw_rate_ = 0, ground_z_;
  bool landed_ = false, on_next_leg_ = false;
  double closest_to_current_ = 1e300;  // [m] closest approach to CurrentWP on this leg
  Eigen::Vector3d hold_point_;
};

struct FlightSimOptions {
  Geodetic start{0.33, 6.73, 120};  // vehicle start (WGS84); also the origin of its local frame
  double ground_height_m = 0;       // flat ground at this WGS84 height
  // Optional terrain: ENU z (in this sim's frame) of the ground at (east, north); overrides ground_height_m.
  std::function<double(double, double)> ground_z_fn;
  double start_yaw_deg = 0;
  FlightModelOptions model;
  double state_rate_hz = 10, heartbeat_rate_hz = 1;
  double link_loss_hold_s = 2.0;
  // STATE noise (the flight computer's blended GPS/INS solution): white, per axis.
  double position_sigma_m = 0.3, velocity_sigma_mps = 0.05, attitude_sigma_rad = 0.002;
  uint64_t seed = 1;
  // The wire: the seed's protocol on the serial device, or MAVLink 2 as a
  // PX4 (or ArduPilot) in offboard would speak it (issue 24) on mavlink.url.
  link::Protocol protocol = link::Protocol::kTouchdown;
  link::mavlink::MavlinkOptions mavlink;
  link::mavlink::AutopilotSimOptions autopilot;
  Status Validate() const;
};

class FlightComputerSim {
 public:
  struct Snapshot {
    double t_s = 0;
    Eigen::Vector3d enu = Eigen::Vector3d::Zero();  // true position in the sim's frame
    Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
    double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;  // true attitude (NED)
    link::FlightMode mode = link::FlightMode::kHold;  // of the last accepted WAYPOINT
    bool landed = false, link_lost = true;
    uint64_t waypoints = 0, waypoints_rejected = 0, states_sent = 0;
    uint32_t autopilot_mode = 0;  // MAVLink: the custom mode its HEARTBEAT reports (PX4 or ArduPilot numbering)
  };

  FlightComputerSim(const FlightSimOptions& options, const link::SerialOptions& serial, Clock* clock);
  ~FlightComputerSim();

  // Validates the options, opens the port (retried in the background if the
  // device is not there yet) and starts the thread.
  Status Start();
  void Stop();

  // Ground station -> vision, relayed over the link with the next sequence number.
  void RelayOperator(link::OperatorCommand command);
  // Fault injection: stop / resume STATE output; offset the position STATE
  // reports (a GPS jump; zero: none).
  void SetStateOutput(bool on) { state_output_ = on; }
  // Stop / resume HEARTBEAT output (with SetStateOutput(false): a silent flight computer).
  void SetHeartbeatOutput(bool on) { heartbeat_output_ = on; }
  void SetStateOffset(const Eigen::Vector3d& offset_enu_m);

  Snapshot snapshot() const;
  // The true motion at each step of the flight model over the last
  // kHistoryS seconds, oldest first: the entries from the last one at or
  // before t0_s on (all kept, when none is that old). For the sensors the
  // sim camera samples between its frames (GPS/INS, IMU) and the frame's
  // own pose at its exact time.
  struct Motion {
    double t_s = 0;
    Eigen::Vector3d enu = Eigen::Vector3d::Zero(), velocity = Eigen::Vector3d::Zero();
    double roll_rad = 0, pitch_rad = 0, yaw_rad = 0;
  };
  static constexpr double kHistoryS = 30;
  std::vector<Motion> History(double t0_s) const;
  const LocalFrame& frame() const { return frame_; }
  // Optional: called (on the sim thread) for every accepted WAYPOINT.
  void SetWaypointCallback(std::function<void(const FlightCommand&)> cb) { on_waypoint_ = std::move(cb); }

 private:
  void Loop();
  link::StateMsg MakeState(double t);

  FlightSimOptions o_;
  link::SerialOptions serial_options_;
  Clock* clock_;
  LocalFrame frame_;
  std::unique_ptr<FlightModel> model_;
  std::mt19937_64 rng_;
  std::thread thread_;
  std::atomic<bool> running_{false}, state_output_{true}, heartbeat_output_{true};
  mutable std::mutex mutex_;  // guards snapshot_, relays_, state_offset_
  Snapshot snapshot_;
  std::deque<Motion> history_;
  Eigen::Vector3d state_offset_ = Eigen::Vector3d::Zero();
  std::deque<link::OperatorCommand> relays_;
  uint32_t operator_sequence_ = 0;
  std::function<void(const FlightCommand&)> on_waypoint_;
};

}  // namespace touchdown::sim
