#pragma once
// The MAVLink vehicle adapters (issue 24). `link.protocol: mavlink` puts a
// VehicleAdapter where the seed's SerialLink was: the planner stage still
// reads STATE / HEARTBEAT and sends WAYPOINT / HEARTBEAT, and the adapter
// speaks MAVLink 2 to a PX4 or ArduPilot autopilot.
//
// In (autopilot -> companion):
//   HEARTBEAT            -> HEARTBEAT (health from system_status); its age
//                           gates STATE: none for heartbeat_timeout_s and
//                           STATE stops, so the planner's state-loss HOLD
//                           (0.5 s) and ABORT (15 s) follow, as today.
//   GLOBAL_POSITION_INT  -> STATE (lat/lon, AMSL alt + geoid separation =
//   + ATTITUDE[_QUATERNION]  WGS84 height, NED velocity, attitude, rates);
//                           time_boot_ms is its GPS time (the live feed
//                           estimates the host offset from it as from the seed's).
//   HIGHRES_IMU          -> IMU samples (TakeImu) for the window stamper:
//                           time_usec on the same boot clock as STATE's
//                           time_boot_ms, gyro and specific force in FRD
//                           body axes as the autopilot reports them; one
//                           without both the gyro and accelerometer fields
//                           updated, or out of time order, is refused and counted.
//   LOCAL_POSITION_NED, HOME_POSITION, EXTENDED_SYS_STATE, SYS_STATUS,
//   COMMAND_ACK: kept (status(), counters).
// Out (companion -> autopilot):
//   HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) for every seed HEARTBEAT the
//   stage sends (1 Hz from the start, before the autopilot is heard).
//   WAYPOINT in BOX_SEARCH / SPIRAL / HOLD -> SET_POSITION_TARGET_GLOBAL_INT
//     at CurrentWP with a velocity feed-forward of Vcruise1 towards it,
//     streamed at setpoint_hz (>= 5 Hz) whether or not the planner sends
//     anew; once it has streamed 1 s, MAV_CMD_DO_SET_MODE to PX4 OFFBOARD or
//     ArduPilot GUIDED (request_mode), at most once a second. If the pilot
//     takes the vehicle out of that mode, the adapter never asks again.
//   WAYPOINT in LANDING -> MAV_CMD_NAV_LAND at CurrentWP, and LANDING_TARGET
//     (the site in the autopilot's local NED frame) at setpoint_hz.
//   WAYPOINT in ABORT -> PX4: DO_SET_MODE AUTO.LOITER; ArduPilot:
//     MAV_CMD_NAV_LOITER_UNLIM (LOITER). Commands are retried at 1 Hz until
//     acknowledged, at most 5 times.
//   Closing the adapter after it engaged OFFBOARD/GUIDED leaves to HOLD/LOITER.
//
// AutopilotSim is the other end for `touchdown flightsim --protocol mavlink`
// and the closed-loop tests: a PX4 in offboard closely enough for the sim
// mission to land through it.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "modules/common/clock.h"
#include "modules/common/geodesy.h"
#include "modules/link/mavlink/connection.h"
#include "modules/link/mavlink/mavlink.h"
#include "modules/link/serial_port.h"
#include "modules/link/vehicle_link.h"

namespace touchdown::link {

namespace mavlink {

enum class Autopilot { kPx4, kArduPilot };

struct MavlinkOptions {
  std::string url;  // udpin://HOST:PORT, udpout://HOST:PORT, serial:///dev/ttyS1:921600
  Autopilot autopilot = Autopilot::kPx4;
  int system_id = 1;                           // the companion's: the autopilot's system, by convention
  int component_id = kMavCompIdOnboardComputer;
  int target_system = 1, target_component = kMavCompIdAutopilot1;
  double setpoint_hz = 10;                     // PX4 leaves offboard below 2 Hz; at least 5
  double heartbeat_timeout_s = 3;              // three missed 1 Hz heartbeats: the state is not trusted
  bool request_mode = true;                    // ask for OFFBOARD / GUIDED when the planner commands
  double geoid_separation_m = 0;               // WGS84 height - AMSL height at the operating area
  std::string signing_key;                     // 64 hex digits: sign every frame, refuse unsigned ones
  bool accept_unsigned = false;                // with a key: take unsigned frames too
  int signing_link_id = 0;
  double reopen_interval_s = 0.5;
  // `need_url` false: everything but the URL (the settings of a link not in use are still checked).
  Status Validate(bool need_url = true) const;
};

// PX4 custom modes as HEARTBEAT.custom_mode carries them (main << 16 | sub << 24).
constexpr uint32_t Px4Mode(uint32_t main, uint32_t sub = 0) { return main << 16 | sub << 24; }
constexpr uint32_t kPx4Offboard = Px4Mode(6), kPx4Hold = Px4Mode(4, 3), kPx4Land = Px4Mode(4, 6), kPx4Position = Px4Mode(3);
// ArduCopter's mode numbers.
constexpr uint32_t kApGuided = 4, kApLoiter = 5, kApLand = 9;

// Where a position setpoint goes on the seed's track PastWP a -> CurrentWP
// b -> NextWP c (local ENU, the vehicle at the origin): a lookahead of
// max(4 m, 1.5 s of cruise) past the vehicle's projection on a -> b at the
// leg's speed; within the lookahead of b the setpoint is b and the speed
// tapers (the vehicle slows for the vertex); within 1.5 m of b it moves onto
// b -> c at NextWP's speed (if the planner has not moved on already).
struct Carrot {
  Eigen::Vector3d position = Eigen::Vector3d::Zero(), velocity = Eigen::Vector3d::Zero();
};
Carrot TrackCarrot(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, double v1, double v2);

struct VehicleStatus {
  bool heard = false;               // a HEARTBEAT from the target
  double heartbeat_age_s = INFINITY;
  uint8_t autopilot = 0, system_status = 0, base_mode = 0, landed_state = 0;
  uint32_t custom_mode = 0;
  bool armed = false, in_companion_mode = false, pilot_override = false;
  std::optional<Eigen::Vector3d> local_ned;  // LOCAL_POSITION_NED, the autopilot's frame
  std::optional<Geodetic> home;
};

class VehicleAdapter final : public VehicleLink {
 public:
  struct Counters {
    uint64_t heartbeats_in = 0, states_out = 0, states_gated = 0, positions_in = 0, attitudes_in = 0;
    uint64_t setpoints_sent = 0, mode_requests = 0, commands_sent = 0, commands_acked = 0, commands_refused = 0;
    uint64_t commands_unanswered = 0, landing_targets_sent = 0, send_failures = 0, foreign_frames = 0;
    uint64_t imu_in = 0, imu_refused = 0;  // HIGHRES_IMU taken as IMU samples / refused (fields not updated, out of order)
    double max_setpoint_gap_s = 0;  // the longest wait between two streamed setpoints (an autopilot leaves offboard at ~1 s)
  };
  VehicleAdapter(MavlinkOptions options, Clock* clock);
  void SetLogger(std::function<void(const std::string&)> log) override { log_ = std::move(log); }
  ~VehicleAdapter() override;  // leaves OFFBOARD/GUIDED for HOLD if it had engaged it

  Status Open() override;
  std::vector<link::Message> Poll(double timeout_s) override;
  Status Send(const link::Message& m) override;
  link::Decoder::Counters decoder_counters() const override;
  std::vector<ImuSample> TakeImu() override;
  bool is_open() const override { return transport_ && transport_->is_open(); }
  uint64_t opens() const override { return transport_ ? transport_->counters().opens : 0; }

  const Counters& counters() const { return counters_; }
  const mavlink::Decoder::Counters& mavlink_counters() const { return decoder_.counters(); }
  const VehicleStatus& status() const { return status_; }
  const Transport& transport() const { return *transport_; }

 private:
  void Handle(const Packet& p, double now, std::vector<link::Message>* out);
  void Tick(double now);
  void Write(const mavlink::Message& m);
  void Command(uint16_t command, std::array<float, 7> params, double now);
  bool InCompanionMode(uint32_t custom_mode) const;

  MavlinkOptions o_;
  Clock* clock_;
  std::unique_ptr<Transport> transport_;
  mavlink::Decoder decoder_;
  Encoder encoder_;
  double start_s_;
  double last_heartbeat_ = -INFINITY;
  std::optional<Attitude> attitude_;
  double attitude_t_ = -INFINITY;
  std::optional<Geodetic> state_geo_;  // the vehicle, as of the last GLOBAL_POSITION_INT
  std::vector<ImuSample> imu_;         // HIGHRES_IMU since the last TakeImu (bounded)
  double last_imu_t_ = -INFINITY;
  // The setpoint being streamed, and since when.
  std::optional<WaypointMsg> waypoint_;
  double stream_since_ = INFINITY, next_setpoint_ = 0, next_mode_request_ = 0;
  FlightMode commanded_ = FlightMode::kHold;
  bool engaged_once_ = false;
  struct Pending {
    CommandLong cmd;
    double next_s;
    int tries;
  };
  std::optional<Pending> pending_;
  VehicleStatus status_;
  Counters counters_;
  std::vector<uint8_t> scratch_;
  double last_setpoint_ = -INFINITY;
  bool heartbeat_lost_logged_ = false;
  std::function<void(const std::string&)> log_;
  void Log(const std::string& s) const {
    if (log_) log_("MAVLink: " + s);
  }
};

struct AutopilotSimOptions {
  Autopilot autopilot = Autopilot::kPx4;
  double offboard_loss_s = 1.0;     // PX4 COM_OF_LOSS_T: no setpoint this long in OFFBOARD -> HOLD
  double land_speed_mps = 0.7;      // PX4 MPC_LAND_SPEED
  double default_speed_mps = 5.0;   // a position setpoint without a velocity feed-forward
  double max_yaw_rate_rps = 0.35;   // PX4 MPC_YAWRAUTO_MAX, set to 20 deg/s for mapping (README): the heading turns no faster
  double geoid_separation_m = 0;
};

// The autopilot end, for the flight-computer simulator: STATE / HEARTBEAT in
// the seed's terms go out as MAVLink telemetry; setpoints and commands come
// back as WAYPOINTs the flight model flies (a position setpoint: HOLD at it,
// at the feed-forward speed; NAV_LAND: LANDING there at the land speed).
class AutopilotSim final : public VehicleLink {
 public:
  struct Counters {
    uint64_t setpoints = 0, setpoints_ignored = 0, commands = 0, commands_refused = 0, offboard_losses = 0;
    uint64_t companion_heartbeats = 0;
  };
  AutopilotSim(MavlinkOptions link, AutopilotSimOptions sim, Clock* clock);
  Status Open() override;
  std::vector<link::Message> Poll(double timeout_s) override;
  Status Send(const link::Message& m) override;
  link::Decoder::Counters decoder_counters() const override;
  bool is_open() const override { return transport_->is_open(); }
  uint64_t opens() const override { return transport_->counters().opens; }
  uint32_t custom_mode() const { return mode_; }
  // The pilot's mode switch (RC): the companion must notice and not fight it.
  void PilotSetMode(uint32_t mode) { mode_ = mode; auto_target_.reset(); }
  const Counters& counters() const { return counters_; }

 private:
  void Handle(const Packet& p, double now, std::vector<link::Message>* out);
  void Ack(uint16_t command, uint8_t result, const Packet& to);
  WaypointMsg At(const Geodetic& g, FlightMode mode, float speed_mps, float vertical_mps) const;

  MavlinkOptions o_;
  AutopilotSimOptions sim_;
  Clock* clock_;
  std::unique_ptr<Transport> transport_;
  mavlink::Decoder decoder_;
  Encoder encoder_;
  double start_s_;
  uint32_t mode_;
  double last_setpoint_ = -INFINITY, next_auto_ = 0, next_slow_ = 0;
  std::optional<StateMsg> state_;
  std::optional<Geodetic> home_;
  std::optional<WaypointMsg> auto_target_;  // LAND / LOITER: the autopilot flies it itself
  Counters counters_;
  std::vector<uint8_t> scratch_;
};

}  // namespace mavlink

// `link.protocol`: the seed's RS-232 protocol or MAVLink 2.
enum class Protocol { kTouchdown, kMavlink };
const char* ProtocolName(Protocol p);

// Builds the companion's link from the stage's options.
std::unique_ptr<VehicleLink> MakeVehicleLink(Protocol protocol, const SerialOptions& serial,
                                             const mavlink::MavlinkOptions& mavlink, Clock* clock);

}  // namespace touchdown::link
