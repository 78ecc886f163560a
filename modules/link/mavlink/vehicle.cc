#include "modules/link/mavlink/vehicle.h"

#include <cmath>
#include <sstream>

namespace touchdown::link {
namespace mavlink {
namespace {

constexpr double kDeg = M_PI / 180;
constexpr uint16_t kIgnoreAccelYaw = 0x1C0 | 0x400 | 0x800;  // POSITION_TARGET_TYPEMASK: afx..afz, yaw, yaw_rate ignored

int32_t DegE7(double rad) { return static_cast<int32_t>(std::lround(rad / kDeg * 1e7)); }
double RadFromE7(int32_t e7) { return e7 * 1e-7 * kDeg; }

Attitude FromQuaternion(const AttitudeQuaternion& q) {
  const double w = q.q1, x = q.q2, y = q.q3, z = q.q4;
  Attitude a;
  a.time_boot_ms = q.time_boot_ms;
  a.roll = static_cast<float>(std::atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)));
  a.pitch = static_cast<float>(std::asin(std::clamp(2 * (w * y - z * x), -1.0, 1.0)));
  a.yaw = static_cast<float>(std::atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)));
  a.rollspeed = q.rollspeed;
  a.pitchspeed = q.pitchspeed;
  a.yawspeed = q.yawspeed;
  return a;
}

}  // namespace

constexpr double kCornerPassM = 1.5;  // as the seed's flight computer (sim/flight_sim.h corner_pass_m)

// The vehicle at the origin (ENU), the track a -> b -> c.
Carrot TrackCarrot(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, double v1, double v2) {
  Carrot k;
  const double lookahead = std::max(4.0, 1.5 * std::max(v1, v2));
  // No track (PastWP on CurrentWP): the track starts at the vehicle.
  const Eigen::Vector3d from = (b - a).head<2>().norm() > 1e-6 ? a : Eigen::Vector3d(0, 0, b.z());
  const Eigen::Vector3d ab = b - from;
  const double len1 = ab.head<2>().norm();
  Eigen::Vector3d proj = b;
  if (len1 > 1e-6) {
    const double t = std::clamp(-from.head<2>().dot(ab.head<2>()) / (len1 * len1), 0.0, 1.0);
    proj = from + t * ab;
  }
  const double remaining = (b - proj).head<2>().norm();
  if (remaining > lookahead) {
    const Eigen::Vector3d u = (b - proj) / remaining;  // horizontal unit, with the leg's climb
    k.position = proj + lookahead * u;
    k.velocity = v1 * Eigen::Vector3d(u.x(), u.y(), 0).normalized();
    return k;
  }
  const Eigen::Vector3d bc = c - b;
  const double len2 = bc.head<2>().norm();
  if (remaining > kCornerPassM || len2 < 0.5) {
    // Closing on CurrentWP: the setpoint on it, the feed-forward tapering to
    // zero, so the vehicle slows and passes it within the planner's reach
    // (as the seed's flight computer slows before a vertex).
    k.position = b;
    if (remaining > 1e-6) {
      const Eigen::Vector2d u = (b - proj).head<2>() / remaining;
      k.velocity = v1 * remaining / lookahead * Eigen::Vector3d(u.x(), u.y(), 0);
    }
    return k;
  }
  const double along = std::min(lookahead - remaining, len2);
  k.position = b + along / len2 * bc;
  k.velocity = v2 * Eigen::Vector3d(bc.x(), bc.y(), 0) / len2;
  return k;
}

namespace {

Status Range(const char* key, double v, double lo, double hi) {
  if (v >= lo && v <= hi) return Status::Ok();
  std::ostringstream os;
  os << "link.mavlink." << key << " must be in [" << lo << ", " << hi << "], got " << v;
  return Status::Error(os.str());
}

}  // namespace

Status MavlinkOptions::Validate(bool need_url) const {
  if (need_url && url.empty()) return Status::Error("link.mavlink.url must name the connection (e.g. udpin://0.0.0.0:14540)");
  if (!url.empty())
    if (auto u = ParseConnectionUrl(url); !u.ok()) return u.status();
  TD_RETURN_IF_ERROR(Range("system_id", system_id, 1, 255));
  TD_RETURN_IF_ERROR(Range("component_id", component_id, 1, 255));
  TD_RETURN_IF_ERROR(Range("target_system", target_system, 1, 255));
  TD_RETURN_IF_ERROR(Range("target_component", target_component, 1, 255));
  TD_RETURN_IF_ERROR(Range("setpoint_hz", setpoint_hz, 5, 50));
  TD_RETURN_IF_ERROR(Range("heartbeat_timeout_s", heartbeat_timeout_s, 0.5, 60));
  TD_RETURN_IF_ERROR(Range("geoid_separation_m", geoid_separation_m, -120, 120));
  TD_RETURN_IF_ERROR(Range("signing_link_id", signing_link_id, 0, 255));
  TD_RETURN_IF_ERROR(Range("reopen_interval_s", reopen_interval_s, 0.01, 60));
  if (!signing_key.empty() && !KeyFromHex(signing_key)) {
    return Status::Error("link.mavlink.signing_key must be 64 hex digits (a 32-byte secret), got " +
                         std::to_string(signing_key.size()) + " characters");
  }
  return Status::Ok();
}

namespace {
DecoderOptions DecoderFor(const MavlinkOptions& o) {
  DecoderOptions d;
  if (!o.signing_key.empty()) d.key = KeyFromHex(o.signing_key);
  d.accept_unsigned = o.accept_unsigned;
  return d;
}
Encoder EncoderFor(const MavlinkOptions& o, bool companion) {
  Encoder e(static_cast<uint8_t>(companion ? o.system_id : o.target_system),
            static_cast<uint8_t>(companion ? o.component_id : o.target_component));
  if (!o.signing_key.empty()) e.EnableSigning(*KeyFromHex(o.signing_key), static_cast<uint8_t>(o.signing_link_id));
  return e;
}
std::unique_ptr<Transport> TransportFor(const MavlinkOptions& o) {
  auto u = ParseConnectionUrl(o.url);
  return u.ok() ? MakeTransport(u.value(), o.reopen_interval_s) : nullptr;
}
// The seed decoder's classes, from MAVLink's.
link::Decoder::Counters Mapped(const mavlink::Decoder::Counters& c) {
  link::Decoder::Counters d;
  d.bytes = c.bytes;
  d.frames_ok = c.frames_ok;
  d.garbage_bytes = c.garbage_bytes;
  d.unknown_id = c.unknown_id;
  d.bad_length = c.bad_length + c.bad_incompat;
  d.bad_crc = c.bad_crc;
  d.bad_checksum = c.bad_signature + c.replayed + c.signed_no_key + c.unsigned_refused;
  d.bad_value = c.bad_value;
  return d;
}
double UnixNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}
}  // namespace

// ---------------------------------------------------------------- companion

VehicleAdapter::VehicleAdapter(MavlinkOptions options, Clock* clock)
    : o_(std::move(options)), clock_(clock), transport_(TransportFor(o_)), decoder_(DecoderFor(o_)),
      encoder_(EncoderFor(o_, true)), start_s_(clock->Now().seconds()) {}

VehicleAdapter::~VehicleAdapter() {
  // Leaving: hand the vehicle back to the autopilot's own hold.
  if (engaged_once_ && status_.in_companion_mode && transport_) {
    const double now = clock_->Now().seconds();
    if (o_.autopilot == Autopilot::kPx4) {
      Command(kMavCmdDoSetMode, {kModeFlagCustomModeEnabled, 4, 3, 0, 0, 0, 0}, now);
    } else {
      Command(kMavCmdDoSetMode, {kModeFlagCustomModeEnabled, static_cast<float>(kApLoiter), 0, 0, 0, 0, 0}, now);
    }
  }
}

Status VehicleAdapter::Open() {
  TD_RETURN_IF_ERROR(o_.Validate());
  return transport_->Open();
}

bool VehicleAdapter::InCompanionMode(uint32_t m) const {
  return o_.autopilot == Autopilot::kPx4 ? (m & 0x00FF0000u) == kPx4Offboard : m == kApGuided;
}

link::Decoder::Counters VehicleAdapter::decoder_counters() const { return Mapped(decoder_.counters()); }

std::vector<link::Message> VehicleAdapter::Poll(double timeout_s) {
  scratch_.clear();
  std::vector<link::Message> out;
  if (!transport_) return out;
  const uint64_t opens_before = transport_->counters().opens;
  transport_->Read(&scratch_, timeout_s);
  if (transport_->counters().opens != opens_before) decoder_.Reset();  // a reconnect: old bytes are meaningless
  decoder_.Feed(scratch_.data(), scratch_.size());
  const double now = clock_->Now().seconds();
  while (auto p = decoder_.Next()) Handle(*p, now, &out);
  status_.heartbeat_age_s = now - last_heartbeat_;
  if (status_.heard && !heartbeat_lost_logged_ && status_.heartbeat_age_s > o_.heartbeat_timeout_s) {
    heartbeat_lost_logged_ = true;
    Log("no autopilot heartbeat for " + std::to_string(o_.heartbeat_timeout_s) + " s: its state is not taken");
  }
  Tick(now);
  return out;
}

void VehicleAdapter::Handle(const Packet& p, double now, std::vector<link::Message>* out) {
  const bool from_target = p.system_id == o_.target_system && p.component_id == o_.target_component;
  if (const auto* ack = std::get_if<CommandAck>(&p.message)) {
    if (p.system_id != o_.target_system) return;
    if (pending_ && ack->command == pending_->cmd.command) {
      if (ack->result == kMavResultInProgress) return;
      ++(ack->result == kMavResultAccepted ? counters_.commands_acked : counters_.commands_refused);
      if (ack->result != kMavResultAccepted) {
        Log("command " + std::to_string(ack->command) + " refused by the autopilot (MAV_RESULT " + std::to_string(ack->result) + ")");
      }
      pending_.reset();
    }
    return;
  }
  if (!from_target) {
    ++counters_.foreign_frames;  // a GCS, a camera, another companion: not the vehicle's state
    return;
  }
  std::visit(
      [&](const auto& m) {
        using T = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<T, Heartbeat>) {
          if (m.type == kMavTypeGcs || m.type == kMavTypeOnboardController || m.autopilot == kMavAutopilotInvalid) return;
          ++counters_.heartbeats_in;
          if (!status_.heard) {
            std::ostringstream os;
            os << "heard the autopilot (system " << int{p.system_id} << ", component " << int{p.component_id} << ", "
               << (m.autopilot == kMavAutopilotPx4 ? "PX4" : m.autopilot == kMavAutopilotArdupilotmega ? "ArduPilot" : "autopilot type " + std::to_string(m.autopilot))
               << ", vehicle type " << int{m.type} << ")";
            Log(os.str());
          } else if (heartbeat_lost_logged_) {
            Log("the autopilot's heartbeat is back");
          }
          heartbeat_lost_logged_ = false;
          last_heartbeat_ = now;
          const bool was = status_.in_companion_mode;
          status_.heard = true;
          status_.autopilot = m.autopilot;
          status_.system_status = m.system_status;
          status_.base_mode = m.base_mode;
          status_.custom_mode = m.custom_mode;
          status_.armed = (m.base_mode & kModeFlagSafetyArmed) != 0;
          status_.in_companion_mode = InCompanionMode(m.custom_mode);
          if (status_.in_companion_mode) engaged_once_ = true;
          if (!was && status_.in_companion_mode) Log(o_.autopilot == Autopilot::kPx4 ? "the autopilot is in OFFBOARD" : "the autopilot is in GUIDED");
          // Out of our mode, not at our asking: the pilot (or a failsafe) took over. Never ask again.
          if (was && !status_.in_companion_mode && commanded_ != FlightMode::kAbort && commanded_ != FlightMode::kLanding &&
              !status_.pilot_override) {
            status_.pilot_override = true;
            std::ostringstream os;
            os << "the autopilot left " << (o_.autopilot == Autopilot::kPx4 ? "OFFBOARD" : "GUIDED") << " for custom mode 0x"
               << std::hex << m.custom_mode << std::dec << " (the pilot or a failsafe; longest setpoint gap so far "
               << counters_.max_setpoint_gap_s << " s): not asking for it again";
            Log(os.str());
          }
          out->push_back(HeartbeatMsg{now, 1, static_cast<uint8_t>(m.system_status >= kMavStateCritical ? 1 : 0)});
        } else if constexpr (std::is_same_v<T, Attitude>) {
          attitude_ = m;
          attitude_t_ = now;
          ++counters_.attitudes_in;
        } else if constexpr (std::is_same_v<T, AttitudeQuaternion>) {
          attitude_ = FromQuaternion(m);
          attitude_t_ = now;
          ++counters_.attitudes_in;
        } else if constexpr (std::is_same_v<T, HighresImu>) {
          // Bits 0-2 the accelerometer, 3-5 the gyro (MAVLink HIGHRES_IMU_UPDATED_*).
          constexpr uint16_t kAccelGyro = 0x3F;
          const double t = m.time_usec * 1e-6;
          if ((m.fields_updated & kAccelGyro) != kAccelGyro || !(t > last_imu_t_)) {
            ++counters_.imu_refused;
            return;
          }
          ImuSample s;
          s.timestamp = Timestamp::FromSeconds(t);
          s.gyro_radps = Eigen::Vector3d(m.xgyro, m.ygyro, m.zgyro);
          s.accel_mps2 = Eigen::Vector3d(m.xacc, m.yacc, m.zacc);
          last_imu_t_ = t;
          ++counters_.imu_in;
          if (imu_.size() >= 8192) imu_.erase(imu_.begin(), imu_.begin() + 4096);  // nobody takes them: keep the newest
          imu_.push_back(s);
        } else if constexpr (std::is_same_v<T, LocalPositionNed>) {
          status_.local_ned = Eigen::Vector3d(m.x, m.y, m.z);
        } else if constexpr (std::is_same_v<T, HomePosition>) {
          status_.home = Geodetic{m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3 + o_.geoid_separation_m};
        } else if constexpr (std::is_same_v<T, ExtendedSysState>) {
          status_.landed_state = m.landed_state;
        } else if constexpr (std::is_same_v<T, GlobalPositionInt>) {
          ++counters_.positions_in;
          StateMsg s;
          s.gps_time = m.time_boot_ms * 1e-3;
          s.lat_rad = RadFromE7(m.lat);
          s.lon_rad = RadFromE7(m.lon);
          s.height_m = m.alt * 1e-3 + o_.geoid_separation_m;
          state_geo_ = Geodetic{m.lat * 1e-7, m.lon * 1e-7, s.height_m};
          s.vel_n = m.vx * 0.01f;
          s.vel_e = m.vy * 0.01f;
          s.vel_d = m.vz * 0.01f;
          const bool attitude_fresh = attitude_ && now - attitude_t_ <= 1.0;
          if (attitude_fresh) {
            s.roll = attitude_->roll;
            s.pitch = attitude_->pitch;
            s.yaw = attitude_->yaw;
            s.p = attitude_->rollspeed;
            s.q = attitude_->pitchspeed;
            s.r = attitude_->yawspeed;
          } else if (m.hdg != UINT16_MAX) {
            s.yaw = static_cast<float>(m.hdg * 0.01 * kDeg);
          }
          const bool heartbeat_fresh = now - last_heartbeat_ <= o_.heartbeat_timeout_s;
          s.status = static_cast<uint16_t>((status_.armed && status_.in_companion_mode ? 0x1 : 0) |
                                           (heartbeat_fresh && attitude_fresh ? 0x2 : 0));
          if (!(s.status & 0x2)) ++counters_.states_gated;
          if (!link::Valid(s)) return;
          ++counters_.states_out;
          out->push_back(s);
        }
      },
      p.message);
}

std::vector<ImuSample> VehicleAdapter::TakeImu() {
  std::vector<ImuSample> out;
  out.swap(imu_);
  return out;
}

void VehicleAdapter::Command(uint16_t command, std::array<float, 7> params, double now) {
  CommandLong c;
  c.param1 = params[0], c.param2 = params[1], c.param3 = params[2], c.param4 = params[3];
  c.param5 = params[4], c.param6 = params[5], c.param7 = params[6];
  c.command = command;
  c.target_system = static_cast<uint8_t>(o_.target_system);
  c.target_component = static_cast<uint8_t>(o_.target_component);
  if (pending_ && pending_->cmd.command != command) ++counters_.commands_unanswered;  // superseded
  pending_ = Pending{c, now + 1.0, 1};
  Write(c);
  ++counters_.commands_sent;
}

void VehicleAdapter::Write(const mavlink::Message& m) {
  if (!transport_->Write(encoder_.Encode(m, UnixNow())).ok()) ++counters_.send_failures;
}

Status VehicleAdapter::Send(const link::Message& m) {
  const double now = clock_->Now().seconds();
  if (std::holds_alternative<HeartbeatMsg>(m)) {
    Heartbeat hb;
    hb.type = kMavTypeOnboardController;
    hb.autopilot = kMavAutopilotInvalid;
    hb.system_status = kMavStateActive;
    const Status s = transport_->Write(encoder_.Encode(hb, UnixNow()));
    return transport_->has_peer() ? s : Status::Ok();  // udpin before the autopilot is heard: nobody to tell yet
  }
  const auto* w = std::get_if<WaypointMsg>(&m);
  if (!w) return Status::Ok();  // nothing else goes to an autopilot
  const FlightMode was = commanded_;
  commanded_ = w->mode;
  const bool streaming = w->mode == FlightMode::kBoxSearch || w->mode == FlightMode::kSpiralSearch || w->mode == FlightMode::kHold;
  if (streaming) {
    if (!waypoint_ || !std::isfinite(stream_since_)) stream_since_ = now;
    waypoint_ = *w;
    next_setpoint_ = now;  // send this one now
  } else if (w->mode == FlightMode::kLanding) {
    waypoint_ = *w;
    if (was != FlightMode::kLanding) {
      const Geodetic g = ToGeodetic(w->current);
      Command(kMavCmdNavLand, {0, 0, 0, NAN, static_cast<float>(g.lat_deg), static_cast<float>(g.lon_deg),
                               static_cast<float>(g.height_m - o_.geoid_separation_m)}, now);
    }
    next_setpoint_ = now;
  } else if (w->mode == FlightMode::kAbort && was != FlightMode::kAbort) {
    waypoint_.reset();
    stream_since_ = INFINITY;
    if (o_.autopilot == Autopilot::kPx4) {
      Command(kMavCmdDoSetMode, {kModeFlagCustomModeEnabled, 4, 3, 0, 0, 0, 0}, now);  // AUTO.LOITER
    } else {
      Command(kMavCmdNavLoiterUnlim, {0, 0, 0, NAN, NAN, NAN, NAN}, now);  // loiter here
    }
  }
  Tick(now);
  return Status::Ok();
}

void VehicleAdapter::Tick(double now) {
  if (pending_ && now >= pending_->next_s) {
    if (pending_->tries >= 5) {
      ++counters_.commands_unanswered;
      Log("command " + std::to_string(pending_->cmd.command) + " unanswered after 5 tries");
      pending_.reset();
    } else {
      ++pending_->tries;
      pending_->cmd.confirmation = static_cast<uint8_t>(pending_->tries - 1);
      pending_->next_s = now + 1.0;
      Write(pending_->cmd);
      ++counters_.commands_sent;
    }
  }
  if (!waypoint_ || now < next_setpoint_) return;
  next_setpoint_ = std::max(next_setpoint_ + 1 / o_.setpoint_hz, now);
  const Geodetic target = ToGeodetic(waypoint_->current);
  const uint32_t boot_ms = static_cast<uint32_t>((now - start_s_) * 1000);
  if (waypoint_->mode == FlightMode::kLanding) {
    if (!status_.local_ned || !state_geo_) return;
    // The site in the autopilot's local NED frame: its offset from the vehicle, added to the vehicle's NED.
    const Eigen::Vector3d d = LocalFrame(*state_geo_).ToEnu(target);
    LandingTarget lt;
    lt.time_usec = static_cast<uint64_t>(boot_ms) * 1000;
    lt.frame = kMavFrameLocalNed;
    lt.x = static_cast<float>(status_.local_ned->x() + d.y());
    lt.y = static_cast<float>(status_.local_ned->y() + d.x());
    lt.z = static_cast<float>(status_.local_ned->z() - d.z());
    lt.distance = static_cast<float>(d.norm());
    lt.position_valid = 1;
    Write(lt);
    ++counters_.landing_targets_sent;
    return;
  }
  SetPositionTargetGlobalInt sp;
  sp.time_boot_ms = boot_ms;
  sp.lat_int = DegE7(waypoint_->current.lat_rad);
  sp.lon_int = DegE7(waypoint_->current.lon_rad);
  sp.alt = static_cast<float>(target.height_m - o_.geoid_separation_m);
  sp.coordinate_frame = kMavFrameGlobalInt;
  sp.type_mask = kIgnoreAccelYaw;
  sp.target_system = static_cast<uint8_t>(o_.target_system);
  sp.target_component = static_cast<uint8_t>(o_.target_component);
  if (state_geo_ && waypoint_->mode != FlightMode::kHold) {
    // The seed's three-point waypoint flown as offboard position control: a
    // carrot a lookahead ahead of the vehicle's projection on the track
    // PastWP -> CurrentWP, rounding CurrentWP onto the way to NextWP, with the
    // leg's cruise speed along the track as the velocity feed-forward. (A
    // setpoint at CurrentWP alone would stop the vehicle at every vertex.)
    const LocalFrame here(*state_geo_);
    const Eigen::Vector3d a = here.ToEnu(ToGeodetic(waypoint_->past)), b = here.ToEnu(target),
                          c = here.ToEnu(ToGeodetic(waypoint_->next));
    const Carrot k = TrackCarrot(a, b, c, waypoint_->v_cruise1, waypoint_->v_cruise2);
    const Geodetic g = here.ToGeodetic(k.position);
    sp.lat_int = static_cast<int32_t>(std::lround(g.lat_deg * 1e7));
    sp.lon_int = static_cast<int32_t>(std::lround(g.lon_deg * 1e7));
    sp.alt = static_cast<float>(g.height_m - o_.geoid_separation_m);
    sp.vx = static_cast<float>(k.velocity.y());  // north
    sp.vy = static_cast<float>(k.velocity.x());  // east
    if (k.velocity.head<2>().norm() > 0.5) {  // face along the track (the seed's heading), at the autopilot's yaw rate
      sp.yaw = static_cast<float>(std::atan2(k.velocity.x(), k.velocity.y()));
      sp.type_mask = static_cast<uint16_t>(sp.type_mask & ~0x400);
    }
  }
  Write(sp);
  ++counters_.setpoints_sent;
  if (std::isfinite(last_setpoint_) && now - stream_since_ > 0) counters_.max_setpoint_gap_s = std::max(counters_.max_setpoint_gap_s, now - last_setpoint_);
  last_setpoint_ = now;
  // Offboard needs a setpoint stream first: ask once it has run a second.
  if (o_.request_mode && !status_.in_companion_mode && !status_.pilot_override && status_.heard &&
      now - stream_since_ >= 1.0 && now >= next_mode_request_ && !pending_) {
    next_mode_request_ = now + 1.0;
    ++counters_.mode_requests;
    if (o_.autopilot == Autopilot::kPx4) {
      Command(kMavCmdDoSetMode, {kModeFlagCustomModeEnabled, 6, 0, 0, 0, 0, 0}, now);
    } else {
      Command(kMavCmdDoSetMode, {kModeFlagCustomModeEnabled, static_cast<float>(kApGuided), 0, 0, 0, 0, 0}, now);
    }
  }
}

// ---------------------------------------------------------------- autopilot (sim)

AutopilotSim::AutopilotSim(MavlinkOptions link, AutopilotSimOptions sim, Clock* clock)
    : o_(std::move(link)), sim_(sim), clock_(clock), transport_(TransportFor(o_)), decoder_(DecoderFor(o_)),
      encoder_(EncoderFor(o_, false)), start_s_(clock->Now().seconds()),
      mode_(sim.autopilot == Autopilot::kPx4 ? kPx4Position : kApLoiter) {}

Status AutopilotSim::Open() {
  TD_RETURN_IF_ERROR(o_.Validate());
  return transport_->Open();
}

link::Decoder::Counters AutopilotSim::decoder_counters() const { return Mapped(decoder_.counters()); }

WaypointMsg AutopilotSim::At(const Geodetic& g, FlightMode mode, float speed_mps, float vertical_mps) const {
  WaypointMsg w;
  w.gps_time = clock_->Now().seconds();
  w.past = w.current = w.next = ToGeoPoint(g);
  w.v_cruise1 = w.v_cruise2 = speed_mps;
  w.v_vert = vertical_mps;
  w.yaw_rate = static_cast<float>(sim_.max_yaw_rate_rps);
  w.mode = mode;
  return w;
}

void AutopilotSim::Ack(uint16_t command, uint8_t result, const Packet& to) {
  CommandAck a;
  a.command = command;
  a.result = result;
  a.target_system = to.system_id;
  a.target_component = to.component_id;
  (void)transport_->Write(encoder_.Encode(a, UnixNow()));
}

std::vector<link::Message> AutopilotSim::Poll(double timeout_s) {
  scratch_.clear();
  std::vector<link::Message> out;
  transport_->Read(&scratch_, timeout_s);
  decoder_.Feed(scratch_.data(), scratch_.size());
  const double now = clock_->Now().seconds();
  while (auto p = decoder_.Next()) Handle(*p, now, &out);
  const bool px4 = sim_.autopilot == Autopilot::kPx4;
  const bool offboard = px4 ? (mode_ & 0x00FF0000u) == kPx4Offboard : mode_ == kApGuided;
  if (offboard && now - last_setpoint_ > sim_.offboard_loss_s && state_) {
    // PX4's offboard loss failsafe: hold where it is.
    ++counters_.offboard_losses;
    mode_ = px4 ? kPx4Hold : kApLoiter;
    auto_target_ = At(ToGeodetic(GeoPoint{state_->lat_rad, state_->lon_rad, state_->height_m}), FlightMode::kHold, 0, 1);
  }
  // An autonomous mode flies its own target: the flight model hears it at 5 Hz.
  if (auto_target_ && now >= next_auto_) {
    next_auto_ = now + 0.2;
    out.push_back(*auto_target_);
  }
  return out;
}

void AutopilotSim::Handle(const Packet& p, double now, std::vector<link::Message>* out) {
  const bool px4 = sim_.autopilot == Autopilot::kPx4;
  auto here = [&]() -> std::optional<Geodetic> {
    if (!state_) return std::nullopt;
    return ToGeodetic(GeoPoint{state_->lat_rad, state_->lon_rad, state_->height_m});
  };
  if (const auto* hb = std::get_if<Heartbeat>(&p.message)) {
    if (hb->type == kMavTypeOnboardController) ++counters_.companion_heartbeats;
  } else if (const auto* sp = std::get_if<SetPositionTargetGlobalInt>(&p.message)) {
    ++counters_.setpoints;
    last_setpoint_ = now;
    const bool offboard = px4 ? (mode_ & 0x00FF0000u) == kPx4Offboard : mode_ == kApGuided;
    if (!offboard || sp->coordinate_frame != kMavFrameGlobalInt) {
      ++counters_.setpoints_ignored;  // streamed before the switch, as PX4 wants: not flown yet
      return;
    }
    const Geodetic g{sp->lat_int * 1e-7, sp->lon_int * 1e-7, sp->alt + sim_.geoid_separation_m};
    const float speed = std::hypot(sp->vx, sp->vy);
    auto_target_.reset();
    out->push_back(At(g, FlightMode::kHold, speed > 0.1f ? speed : static_cast<float>(sim_.default_speed_mps), 2.0f));
  } else if (const auto* c = std::get_if<CommandLong>(&p.message)) {
    ++counters_.commands;
    if (c->command == kMavCmdDoSetMode) {
      const uint32_t m = px4 ? Px4Mode(static_cast<uint32_t>(c->param2), static_cast<uint32_t>(c->param3))
                             : static_cast<uint32_t>(c->param2);
      const bool to_offboard = px4 ? (m & 0x00FF0000u) == kPx4Offboard : m == kApGuided;
      if (to_offboard && now - last_setpoint_ > 0.5) {  // PX4 refuses OFFBOARD without a setpoint stream
        ++counters_.commands_refused;
        Ack(c->command, kMavResultTemporarilyRejected, p);
        return;
      }
      mode_ = m;
      if (!to_offboard && here()) auto_target_ = At(*here(), FlightMode::kHold, 0, 1);
      if (to_offboard) auto_target_.reset();
      Ack(c->command, kMavResultAccepted, p);
    } else if (c->command == kMavCmdNavLand) {
      const auto h = here();
      if (!h) {
        Ack(c->command, kMavResultTemporarilyRejected, p);
        return;
      }
      Geodetic g = *h;
      if (std::isfinite(c->param5) && std::isfinite(c->param6)) {
        g.lat_deg = c->param5;
        g.lon_deg = c->param6;
      }
      g.height_m -= 1e4;  // down until the land detector says ground, wherever it is
      mode_ = px4 ? kPx4Land : kApLand;
      auto_target_ = At(g, FlightMode::kLanding, static_cast<float>(sim_.default_speed_mps), static_cast<float>(sim_.land_speed_mps));
      out->push_back(*auto_target_);
      Ack(c->command, kMavResultAccepted, p);
    } else if (c->command == kMavCmdNavLoiterUnlim) {
      const auto h = here();
      if (!h) {
        Ack(c->command, kMavResultTemporarilyRejected, p);
        return;
      }
      mode_ = px4 ? kPx4Hold : kApLoiter;
      auto_target_ = At(*h, FlightMode::kHold, 0, 1);
      Ack(c->command, kMavResultAccepted, p);
    } else {
      ++counters_.commands_refused;
      Ack(c->command, kMavResultUnsupported, p);
    }
  }
}

Status AutopilotSim::Send(const link::Message& m) {
  const double now = clock_->Now().seconds();
  const uint32_t boot_ms = static_cast<uint32_t>((now - start_s_) * 1000);
  const double unix_s = UnixNow();
  auto write = [&](const mavlink::Message& x) { return transport_->Write(encoder_.Encode(x, unix_s)); };
  if (const auto* s = std::get_if<StateMsg>(&m)) {
    state_ = *s;
    const Geodetic g = ToGeodetic(GeoPoint{s->lat_rad, s->lon_rad, s->height_m});
    if (!home_) home_ = g;
    GlobalPositionInt gp;
    gp.time_boot_ms = boot_ms;
    gp.lat = DegE7(s->lat_rad);
    gp.lon = DegE7(s->lon_rad);
    gp.alt = static_cast<int32_t>(std::lround((s->height_m - sim_.geoid_separation_m) * 1000));
    gp.relative_alt = static_cast<int32_t>(std::lround((s->height_m - home_->height_m) * 1000));
    gp.vx = static_cast<int16_t>(std::lround(s->vel_n * 100));
    gp.vy = static_cast<int16_t>(std::lround(s->vel_e * 100));
    gp.vz = static_cast<int16_t>(std::lround(s->vel_d * 100));
    double hdg = std::fmod(s->yaw / kDeg + 360.0, 360.0);
    gp.hdg = static_cast<uint16_t>(std::lround(hdg * 100) % 36000);
    Attitude a{boot_ms, s->roll, s->pitch, s->yaw, s->p, s->q, s->r};
    const Eigen::Vector3d ned_enu = LocalFrame(*home_).ToEnu(g);
    LocalPositionNed lp{boot_ms, static_cast<float>(ned_enu.y()), static_cast<float>(ned_enu.x()),
                        static_cast<float>(-ned_enu.z()), s->vel_n, s->vel_e, s->vel_d};
    Status st = write(a);
    if (st.ok()) st = write(gp);
    if (st.ok()) st = write(lp);
    if (st.ok() && now >= next_slow_) {  // 1 Hz: home and the landed state
      next_slow_ = now + 1.0;
      HomePosition h;
      h.latitude = static_cast<int32_t>(std::lround(home_->lat_deg * 1e7));
      h.longitude = static_cast<int32_t>(std::lround(home_->lon_deg * 1e7));
      h.altitude = static_cast<int32_t>(std::lround((home_->height_m - sim_.geoid_separation_m) * 1000));
      h.time_usec = static_cast<uint64_t>(boot_ms) * 1000;
      ExtendedSysState e;
      const bool moving = std::abs(s->vel_d) > 0.05 || std::hypot(s->vel_n, s->vel_e) > 0.05;
      e.landed_state = moving ? kMavLandedStateInAir : (mode_ == kPx4Land || mode_ == kApLand) ? kMavLandedStateOnGround
                                                                                                : kMavLandedStateInAir;
      (void)write(h);
      st = write(e);
    }
    return st;
  }
  if (std::holds_alternative<HeartbeatMsg>(m)) {
    Heartbeat hb;
    hb.type = kMavTypeHelicopter;
    hb.autopilot = sim_.autopilot == Autopilot::kPx4 ? kMavAutopilotPx4 : kMavAutopilotArdupilotmega;
    hb.base_mode = kModeFlagCustomModeEnabled | kModeFlagSafetyArmed;
    hb.custom_mode = mode_;
    hb.system_status = kMavStateActive;
    const Status s = write(hb);
    return transport_->has_peer() ? s : Status::Ok();
  }
  return Status::Ok();  // OPERATOR relays have no MAVLink form: the monitor is the operator's channel
}

}  // namespace mavlink

const char* ProtocolName(Protocol p) { return p == Protocol::kMavlink ? "mavlink" : "touchdown"; }

std::unique_ptr<VehicleLink> MakeVehicleLink(Protocol protocol, const SerialOptions& serial,
                                             const mavlink::MavlinkOptions& mavlink, Clock* clock) {
  if (protocol == Protocol::kMavlink) return std::make_unique<mavlink::VehicleAdapter>(mavlink, clock);
  return std::make_unique<SerialLink>(serial);
}

}  // namespace touchdown::link
