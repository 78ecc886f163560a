#include "sim/flight_sim.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace touchdown::sim {
namespace {

constexpr double kG = 9.81;

double WrapPi(double a) { return std::remainder(a, 2 * M_PI); }

Eigen::Vector2d ClampNorm(const Eigen::Vector2d& v, double max) {
  const double n = v.norm();
  return n > max && n > 0 ? Eigen::Vector2d(v * (max / n)) : v;
}

}  // namespace

Status FlightModelOptions::Validate() const {
  auto pos = [](double v) { return v > 0 && std::isfinite(v); };
  if (!pos(max_accel_mps2)) return Status::Error("flightsim.max_accel_mps2 must be > 0" + Got(max_accel_mps2));
  if (!(max_bank_deg > 0 && max_bank_deg < 60)) return Status::Error("flightsim.max_bank_deg must be in (0, 60)" + Got(max_bank_deg));
  if (!pos(corner_pass_m)) return Status::Error("flightsim.corner_pass_m must be > 0" + Got(corner_pass_m));
  if (!pos(hover_speed_mps)) return Status::Error("flightsim.hover_speed_mps must be > 0" + Got(hover_speed_mps));
  if (!pos(position_gain)) return Status::Error("flightsim.position_gain must be > 0" + Got(position_gain));
  if (!pos(max_speed_mps)) return Status::Error("flightsim.max_speed_mps must be > 0" + Got(max_speed_mps));
  if (!pos(max_vertical_speed_mps)) return Status::Error("flightsim.max_vertical_speed_mps must be > 0" + Got(max_vertical_speed_mps));
  if (!(attitude_time_constant_s >= 0 && attitude_time_constant_s <= 5)) {
    return Status::Error("flightsim.attitude_time_constant_s must be in [0, 5]" + Got(attitude_time_constant_s));
  }
  if (!(max_yaw_rate_dps > 0 && max_yaw_rate_dps <= 360)) return Status::Error("flightsim.max_yaw_rate_dps must be in (0, 360]" + Got(max_yaw_rate_dps));
  return Status::Ok();
}

FlightModel::FlightModel(const FlightModelOptions& options, const Eigen::Vector3d& start_enu, double start_yaw_rad,
                         double ground_z)
    : o_(options), p_(start_enu), yaw_(start_yaw_rad), ground_z_(ground_z), hold_point_(start_enu) {
  p_.z() = std::max(p_.z(), ground_z_);
  cmd_.mode = link::FlightMode::kHold;
  cmd_.past = cmd_.current = cmd_.next = p_;
}

void FlightModel::SetCommand(const FlightCommand& c) {
  // A new leg starts when CurrentWP changes; ABORT freezes the point where it was received.
  if ((c.current - cmd_.current).norm() > 1e-3 || c.mode != cmd_.mode) {
    on_next_leg_ = false;
    closest_to_current_ = std::numeric_limits<double>::infinity();
  }
  if (c.mode == link::FlightMode::kAbort && cmd_.mode != link::FlightMode::kAbort) hold_point_ = p_;
  cmd_ = c;
}

void FlightModel::HoldHere() {
  FlightCommand c;
  c.mode = link::FlightMode::kHold;
  c.past = c.current = c.next = p_;
  c.v_vert = 1.0;
  c.yaw_rate = cmd_.yaw_rate;
  cmd_ = c;
  on_next_leg_ = false;
  closest_to_current_ = std::numeric_limits<double>::infinity();
}

void FlightModel::Step(double dt) {
  if (!(dt > 0) || !std::isfinite(dt)) return;
  const int n = std::max(1, static_cast<int>(std::ceil(dt / 0.02)));
  for (int i = 0; i < n; ++i) SubStep(dt / n);
}

void FlightModel::SubStep(double h) {
  if (landed_) {
    vh_.setZero();
    vz_ = roll_ = pitch_ = yaw_rate_ = 0;
    return;
  }
  const double a = o_.max_accel_mps2;
  const double tan_bank = std::tan(o_.max_bank_deg * M_PI / 180);
  const double yaw_cap = cmd_.yaw_rate > 0 ? static_cast<double>(cmd_.yaw_rate) : 10.0;
  const Eigen::Vector2d p2 = p_.head<2>();
  const double sp = vh_.norm();
  double target_z = cmd_.current.z();
  double turn_rate = 0;
  Eigen::Vector2d vh_new = vh_;

  // Position hold: fly to `target` and stop there.
  auto servo = [&](const Eigen::Vector2d& target, double speed_limit) {
    const Eigen::Vector2d e = target - p2;
    const double d = e.norm();
    const double want = std::min({speed_limit, o_.position_gain * d, std::sqrt(2 * 0.7 * a * d)});
    const Eigen::Vector2d v_des = d > 1e-9 ? Eigen::Vector2d(e * (want / d)) : Eigen::Vector2d::Zero();
    vh_new = vh_ + ClampNorm(v_des - vh_, a * h);
  };

  using link::FlightMode;
  switch (cmd_.mode) {
    case FlightMode::kAbort:
      servo(hold_point_.head<2>(), o_.hover_speed_mps);
      target_z = hold_point_.z();
      break;
    case FlightMode::kHold:
    case FlightMode::kLanding:
      servo(cmd_.current.head<2>(), std::clamp(static_cast<double>(cmd_.v_cruise1), o_.hover_speed_mps, o_.max_speed_mps));
      break;
    case FlightMode::kBoxSearch:
    case FlightMode::kSpiralSearch: {
      const bool has_next = (cmd_.next - cmd_.current).head<2>().norm() > 0.5;
      Eigen::Vector2d A = (on_next_leg_ ? cmd_.current : cmd_.past).head<2>();
      Eigen::Vector2d B = (on_next_leg_ ? cmd_.next : cmd_.current).head<2>();
      double v_seg = std::min(static_cast<double>(on_next_leg_ ? cmd_.v_cruise2 : cmd_.v_cruise1), o_.max_speed_mps);
      Eigen::Vector2d seg = B - A;
      closest_to_current_ = std::min(closest_to_current_, (p2 - cmd_.current.head<2>()).norm());
      // Passed CurrentWP closely (a wide miss turns back to it instead).
      const bool passed_close = closest_to_current_ <= std::max(4.0, 3 * o_.corner_pass_m);
      if (!on_next_leg_ && has_next && passed_close && seg.norm() > 0.5 && (p2 - A).dot(seg) >= seg.squaredNorm()) {
        on_next_leg_ = true;  // passed CurrentWP with no new packet: carry on towards NextWP
        A = cmd_.current.head<2>();
        B = cmd_.next.head<2>();
        v_seg = std::min(static_cast<double>(cmd_.v_cruise2), o_.max_speed_mps);
        seg = B - A;
      }
      target_z = on_next_leg_ ? cmd_.next.z() : cmd_.current.z();
      const double len = seg.norm(), d_end = (B - p2).norm();
      // Speed at the vertex: the turn onto the next leg must pass within corner_pass_m.
      double v_corner = 0;
      if (!on_next_leg_ && has_next && len > 0.5) {
        const Eigen::Vector2d u1 = seg / len, u2 = (cmd_.next - cmd_.current).head<2>().normalized();
        const double theta = std::acos(std::clamp(u1.dot(u2), -1.0, 1.0));
        const double c = std::max(std::cos(theta / 2), 1e-3);
        const double r = theta < 1e-3 ? 1e9 : o_.corner_pass_m / (1 / c - 1);
        v_corner = std::min({v_seg, yaw_cap * r, std::sqrt(kG * tan_bank * r)});
      }
      if (len < 0.5 || (v_corner == 0 && d_end < 1.0)) {
        servo(B, std::max(v_seg, o_.hover_speed_mps));  // end of the path: stop on it
        break;
      }
      const Eigen::Vector2d u = seg / len;
      const double s = (p2 - A).dot(u);
      const double look = std::max(3.0, 1.0 * sp);
      const Eigen::Vector2d carrot = A + u * std::clamp(s + look, 0.0, len);
      const Eigen::Vector2d to = carrot - p2;
      const double psi_des = to.norm() > 1e-6 ? std::atan2(to.y(), to.x()) : std::atan2(u.y(), u.x());
      // Fly the leg as a 3-D line: no faster horizontally than the vertical channel can follow.
      const double rise = std::abs((on_next_leg_ ? cmd_.next.z() - cmd_.current.z() : cmd_.current.z() - cmd_.past.z()));
      const double vz_cap = cmd_.v_vert > 0 ? std::min(static_cast<double>(cmd_.v_vert), o_.max_vertical_speed_mps) : 0.5;
      if (rise > 0.1 && len > 0.5) v_seg = std::min(v_seg, std::max(0.5, vz_cap * len / rise));
      double sp_des = std::min(v_seg, std::sqrt(v_corner * v_corner + 2 * 0.7 * a * d_end));
      // Pointing the wrong way (after a vertex, or off the track): slow down to turn tightly rather than swing wide.
      const double psi_now = sp > 1e-6 ? std::atan2(vh_.y(), vh_.x()) : psi_des;
      const double c_err = std::cos(std::min(std::abs(WrapPi(psi_des - psi_now)), M_PI / 2));
      sp_des = std::min(sp_des, std::max(0.8, v_seg * c_err * c_err));
      const double sp_new = std::max(0.0, sp + std::clamp(sp_des - sp, -a * h, a * h));
      double psi = sp > 1e-6 ? std::atan2(vh_.y(), vh_.x()) : psi_des;
      double psi_new = psi_des;
      if (sp >= 1.0) {  // bank to turn; below 1 m/s a helicopter just translates the new way
        const double omega = std::min(yaw_cap, kG * tan_bank / sp);
        psi_new = psi + std::clamp(WrapPi(psi_des - psi), -omega * h, omega * h);
        turn_rate = WrapPi(psi_new - psi) / h;
      }
      vh_new = sp_new * Eigen::Vector2d(std::cos(psi_new), std::sin(psi_new));
      // Below 1 m/s the new way is taken at once, but the velocity still
      // changes at no more than the airframe's acceleration (a step would
      // read on the sim camera's IMU as hundreds of m/s^2).
      if (sp < 1.0) vh_new = vh_ + ClampNorm(vh_new - vh_, a * h);
      break;
    }
  }

  // Vertical channel.
  const double vz_max = cmd_.v_vert > 0 ? std::min(static_cast<double>(cmd_.v_vert), o_.max_vertical_speed_mps) : 0.5;
  double vz_des = std::clamp(0.8 * (target_z - p_.z()), -vz_max, vz_max);
  const double ground = GroundZ();
  if (cmd_.mode == link::FlightMode::kLanding && target_z <= ground + 0.2) vz_des = -vz_max;  // down to contact
  const double vz_new = vz_ + std::clamp(vz_des - vz_, -a * h, a * h);

  const Eigen::Vector2d accel = (vh_new - vh_) / h;
  vh_ = ClampNorm(vh_new, o_.max_speed_mps);
  vz_ = vz_new;
  p_ += Eigen::Vector3d(vh_.x(), vh_.y(), vz_) * h;
  if (p_.z() <= ground) {
    p_.z() = ground;
    vz_ = std::max(vz_, 0.0);
    if (cmd_.mode == link::FlightMode::kLanding) {
      landed_ = true;
      vh_.setZero();
    }
  }
  // Attitude: heading follows the velocity in forward flight (yaw-rate limited), held in a hover.
  const double speed = vh_.norm();
  double r = 0;
  if (speed > 1.0) {
    const double yaw_des = M_PI / 2 - std::atan2(vh_.y(), vh_.x());
    const double heading_cap = std::min(yaw_cap, o_.max_yaw_rate_dps * M_PI / 180);  // the path may turn faster: the airframe crabs
    r = std::clamp(WrapPi(yaw_des - yaw_) / h, -heading_cap, heading_cap);
    yaw_ = WrapPi(yaw_ + r * h);
  }
  yaw_rate_ = r;
  const double roll_des = std::atan(-speed * turn_rate / kG);  // ENU turn left (+) = roll left (-) in FRD
  const double a_fwd = speed > 1e-6 ? accel.dot(vh_) / speed : 0;
  const double pitch_des = -std::atan(a_fwd / kG);
  const double follow = o_.attitude_time_constant_s > 0 ? 1 - std::exp(-h / o_.attitude_time_constant_s) : 1.0;
  roll_ += follow * (roll_des - roll_);
  pitch_ += follow * (pitch_des - pitch_);
}

Status FlightSimOptions::Validate() const {
  TD_RETURN_IF_ERROR(ValidateGeodetic(start, "flightsim start"));
  TD_RETURN_IF_ERROR(model.Validate());
  if (!std::isfinite(ground_height_m) || ground_height_m > start.height_m) {
    return Status::Error("flightsim: ground height " + std::to_string(ground_height_m) + " m must be finite and below the start height " +
                         std::to_string(start.height_m) + " m");
  }
  if (!std::isfinite(start_yaw_deg)) return Status::Error("flightsim.start_yaw_deg must be finite" + Got(start_yaw_deg));
  if (!(state_rate_hz > 0 && state_rate_hz <= 200)) return Status::Error("flightsim.state_rate_hz must be in (0, 200]" + Got(state_rate_hz));
  if (!(heartbeat_rate_hz > 0 && heartbeat_rate_hz <= 50)) return Status::Error("flightsim.heartbeat_rate_hz must be in (0, 50]" + Got(heartbeat_rate_hz));
  if (!(link_loss_hold_s > 0)) return Status::Error("flightsim.link_loss_hold_s must be > 0" + Got(link_loss_hold_s));
  for (const auto& [name, v] : {std::pair<const char*, double>{"position_sigma_m", position_sigma_m},
                                 {"velocity_sigma_mps", velocity_sigma_mps}, {"attitude_sigma_rad", attitude_sigma_rad}}) {
    if (!(v >= 0)) return Status::Error(std::string("flightsim.") + name + " must be >= 0" + Got(v));
  }
  return Status::Ok();
}

FlightComputerSim::FlightComputerSim(const FlightSimOptions& options, const link::SerialOptions& serial, Clock* clock)
    : o_(options), serial_options_(serial), clock_(clock), frame_(options.start), rng_(options.seed) {}

FlightComputerSim::~FlightComputerSim() { Stop(); }

Status FlightComputerSim::Start() {
  TD_RETURN_IF_ERROR(o_.Validate());
  TD_RETURN_IF_ERROR(o_.protocol == link::Protocol::kMavlink ? o_.mavlink.Validate() : serial_options_.Validate());
  if (running_) return Status::Ok();
  model_ = std::make_unique<FlightModel>(o_.model, Eigen::Vector3d::Zero(), o_.start_yaw_deg * M_PI / 180,
                                         o_.ground_height_m - o_.start.height_m);
  if (o_.ground_z_fn) model_->SetGround(o_.ground_z_fn);
  running_ = true;
  thread_ = std::thread([this] { Loop(); });
  return Status::Ok();
}

void FlightComputerSim::Stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
}

void FlightComputerSim::RelayOperator(link::OperatorCommand command) {
  std::lock_guard<std::mutex> lock(mutex_);
  relays_.push_back(command);
}

FlightComputerSim::Snapshot FlightComputerSim::snapshot() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return snapshot_;
}

std::vector<FlightComputerSim::Motion> FlightComputerSim::History(double t0_s) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = std::upper_bound(history_.begin(), history_.end(), t0_s, [](double t, const Motion& m) { return t < m.t_s; });
  if (it != history_.begin()) --it;
  return std::vector<Motion>(it, history_.end());
}

void FlightComputerSim::SetStateOffset(const Eigen::Vector3d& offset_enu_m) {
  std::lock_guard<std::mutex> lock(mutex_);
  state_offset_ = offset_enu_m;
}

link::StateMsg FlightComputerSim::MakeState(double t) {
  std::normal_distribution<double> n01(0, 1);
  auto noise = [&](double s) { return s > 0 ? s * n01(rng_) : 0.0; };
  Eigen::Vector3d offset;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    offset = state_offset_;
  }
  const Eigen::Vector3d p = model_->position() + offset +
                            Eigen::Vector3d(noise(o_.position_sigma_m), noise(o_.position_sigma_m), noise(o_.position_sigma_m));
  const link::GeoPoint g = link::ToGeoPoint(frame_.ToGeodetic(p));
  const Eigen::Vector3d v = model_->velocity();
  link::StateMsg s;
  s.gps_time = t;
  s.lat_rad = g.lat_rad;
  s.lon_rad = g.lon_rad;
  s.height_m = g.height_m;
  s.vel_n = static_cast<float>(v.y() + noise(o_.velocity_sigma_mps));
  s.vel_e = static_cast<float>(v.x() + noise(o_.velocity_sigma_mps));
  s.vel_d = static_cast<float>(-v.z() + noise(o_.velocity_sigma_mps));
  s.roll = static_cast<float>(model_->roll() + noise(o_.attitude_sigma_rad));
  s.pitch = static_cast<float>(model_->pitch() + noise(o_.attitude_sigma_rad));
  s.yaw = static_cast<float>(std::remainder(model_->yaw() + noise(o_.attitude_sigma_rad), 2 * M_PI));
  s.r = static_cast<float>(model_->yaw_rate());
  s.status = 0x3;  // autopilot engaged, GPS valid
  return s;
}

void FlightComputerSim::Loop() {
  std::unique_ptr<link::VehicleLink> wire;
  if (o_.protocol == link::Protocol::kMavlink) {
    link::mavlink::AutopilotSimOptions a = o_.autopilot;
    a.geoid_separation_m = o_.mavlink.geoid_separation_m;
    wire = std::make_unique<link::mavlink::AutopilotSim>(o_.mavlink, a, clock_);
  } else {
    wire = std::make_unique<link::SerialLink>(serial_options_);
  }
  link::VehicleLink& link = *wire;
  (void)link.Open();  // a missing device is retried by Poll
  double t_prev = clock_->Now().seconds();
  double next_state = t_prev, next_heartbeat = t_prev, last_waypoint = -std::numeric_limits<double>::infinity();
  bool link_lost = true;
  uint64_t waypoints = 0, rejected = 0, states = 0;
  while (running_) {
    for (const link::Message& m : link.Poll(0.002)) {
      const auto* w = std::get_if<link::WaypointMsg>(&m);
      if (!w) continue;  // heartbeats and anything else from vision: nothing to do
      const FlightCommand c = link::FromWaypointMsg(*w, frame_);
      // The flight computer's own sanity limit: no waypoint more than 50 km away.
      if (c.past.norm() > 5e4 || c.current.norm() > 5e4 || c.next.norm() > 5e4) {
        ++rejected;
        continue;
      }
      model_->SetCommand(c);
      last_waypoint = clock_->Now().seconds();
      link_lost = false;
      ++waypoints;
      if (on_waypoint_) on_waypoint_(c);
    }
    const double now = clock_->Now().seconds();
    model_->Step(std::min(now - t_prev, 0.5));
    t_prev = now;
    if (!link_lost && now - last_waypoint > o_.link_loss_hold_s) {
      model_->HoldHere();
      link_lost = true;
    }
    if (now >= next_state) {
      if (state_output_ && link.Send(MakeState(now)).ok()) ++states;
      next_state = std::max(next_state + 1 / o_.state_rate_hz, now - 1 / o_.state_rate_hz);
    }
    if (now >= next_heartbeat) {
      if (heartbeat_output_) (void)link.Send(link::HeartbeatMsg{now, 1, 0});
      next_heartbeat = std::max(next_heartbeat + 1 / o_.heartbeat_rate_hz, now);
    }
    std::deque<link::OperatorCommand> relays;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      relays.swap(relays_);
    }
    for (link::OperatorCommand c : relays) (void)link.Send(link::OperatorMsg{c, ++operator_sequence_});
    std::lock_guard<std::mutex> lock(mutex_);
    snapshot_.t_s = now;
    snapshot_.enu = model_->position();
    snapshot_.velocity = model_->velocity();
    snapshot_.roll_rad = model_->roll();
    snapshot_.pitch_rad = model_->pitch();
    snapshot_.yaw_rad = model_->yaw();
    snapshot_.mode = model_->command().mode;
    snapshot_.landed = model_->landed();
    snapshot_.link_lost = link_lost;
    snapshot_.waypoints = waypoints;
    snapshot_.waypoints_rejected = rejected;
    snapshot_.states_sent = states;
    if (const auto* ap = dynamic_cast<const link::mavlink::AutopilotSim*>(&link)) snapshot_.autopilot_mode = ap->custom_mode();
    if (history_.empty() || now > history_.back().t_s) {
      history_.push_back({now, snapshot_.enu, snapshot_.velocity, snapshot_.roll_rad, snapshot_.pitch_rad, snapshot_.yaw_rad});
    } else {
      history_.back() = {now, snapshot_.enu, snapshot_.velocity, snapshot_.roll_rad, snapshot_.pitch_rad, snapshot_.yaw_rad};
    }
    while (history_.size() > 2 && history_.front().t_s < now - kHistoryS) history_.pop_front();
  }
}

}  // namespace touchdown::sim
