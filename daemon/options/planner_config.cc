#include "daemon/options/planner_config.h"

#include <yaml-cpp/yaml.h>

namespace touchdown {

void BindPlannerStageKeys(KeyTable& t, PlannerStageOptions* o) {
  planner::PlannerOptions& q = o->planner;
  t.Add("planner.leg_spacing_m", &q.leg_spacing_m).Add("planner.cruise_speed_mps", &q.cruise_speed_mps);
  t.Add("planner.spiral_speed_mps", &q.spiral_speed_mps).Add("planner.spiral_radius_m", &q.spiral_radius_m);
  t.Add("planner.spiral_turns", &q.spiral_turns).Add("planner.spiral_points_per_turn", &q.spiral_points_per_turn);
  t.Add("planner.hover_height_m", &q.hover_height_m).Add("planner.slow_descent_agl_m", &q.slow_descent_agl_m);
  t.Add("planner.descent_speed_mps", &q.descent_speed_mps).Add("planner.final_descent_speed_mps", &q.final_descent_speed_mps);
  t.Add("planner.landing_overshoot_m", &q.landing_overshoot_m).Add("planner.contact_band_m", &q.contact_band_m);
  t.Add("planner.contact_settle_s", &q.contact_settle_s);
  t.Add("planner.yaw_rate_rps", &q.yaw_rate_rps).Add("planner.max_candidate_distance_m", &q.max_candidate_distance_m);
  t.Add("planner.reject_score_factor", &q.reject_score_factor).Add("planner.waypoint_reached_m", &q.waypoint_reached_m);
  t.Add("planner.require_resolved", &q.require_resolved).Add("planner.resolve_timeout_s", &q.resolve_timeout_s);
  t.Add("planner.state_hold_timeout_s", &q.state_hold_timeout_s).Add("planner.state_abort_timeout_s", &q.state_abort_timeout_s);
  t.Add("planner.geofence_radius_m", &q.geofence_radius_m).Add("planner.min_agl_m", &q.min_agl_m);
  t.Add("planner.max_agl_m", &q.max_agl_m).Add("planner.max_speed_mps", &q.max_speed_mps);
  t.Add("planner.max_vertical_speed_mps", &q.max_vertical_speed_mps).Add("planner.max_yaw_rate_rps", &q.max_yaw_rate_rps);
  t.Add("planner.step_hz", &o->step_hz).Add("planner.max_plausible_speed_mps", &o->max_plausible_speed_mps);
  t.Add("planner.jump_accept_count", &o->jump_accept_count);
  t.AddCustom(
      "planner.ground_height_m",
      [o](ConfigNode& n, const std::string& key) {
        if (!n.HasValue(key)) return;  // absent or ~: the first STATE's ground
        double h = 0;
        n.Get(key, &h);
        o->enable_ground_height_m = h;
      },
      [o](YAML::Emitter& e) {
        if (o->enable_ground_height_m) e << *o->enable_ground_height_m;
        else e << YAML::Null;
      });
  t.Add("link.device", &o->serial.device);
  t.AddCustom(
      "link.baud",
      [o](ConfigNode& n, const std::string& key) {
        int baud = static_cast<int>(o->serial.baud);
        n.Get(key, &baud);
        o->serial.baud = baud > 0 ? static_cast<unsigned>(baud) : 0;
      },
      [o](YAML::Emitter& e) { e << o->serial.baud; });
  t.Add("link.reopen_interval_s", &o->serial.reopen_interval_s).Add("link.write_timeout_s", &o->serial.write_timeout_s);
  t.Add("link.heartbeat_hz", &o->heartbeat_hz);
  t.AddCustom(
      "link.protocol",
      [o](ConfigNode& n, const std::string& key) {
        std::string p = link::ProtocolName(o->protocol);
        n.Get(key, &p);
        if (p == "touchdown") o->protocol = link::Protocol::kTouchdown;
        else if (p == "mavlink") o->protocol = link::Protocol::kMavlink;
        else n.AddError(key, "must be touchdown or mavlink, got '" + p + "'");
      },
      [o](YAML::Emitter& e) { e << link::ProtocolName(o->protocol); });
  link::mavlink::MavlinkOptions& m = o->mavlink;
  t.Add("link.mavlink.url", &m.url);
  t.AddCustom(
      "link.mavlink.autopilot",
      [&m](ConfigNode& n, const std::string& key) {
        std::string a = m.autopilot == link::mavlink::Autopilot::kPx4 ? "px4" : "ardupilot";
        n.Get(key, &a);
        if (a == "px4") m.autopilot = link::mavlink::Autopilot::kPx4;
        else if (a == "ardupilot") m.autopilot = link::mavlink::Autopilot::kArduPilot;
        else n.AddError(key, "must be px4 or ardupilot, got '" + a + "'");
      },
      [&m](YAML::Emitter& e) { e << (m.autopilot == link::mavlink::Autopilot::kPx4 ? "px4" : "ardupilot"); });
  t.Add("link.mavlink.system_id", &m.system_id).Add("link.mavlink.component_id", &m.component_id);
  t.Add("link.mavlink.target_system", &m.target_system).Add("link.mavlink.target_component", &m.target_component);
  t.Add("link.mavlink.setpoint_hz", &m.setpoint_hz).Add("link.mavlink.heartbeat_timeout_s", &m.heartbeat_timeout_s);
  t.Add("link.mavlink.request_mode", &m.request_mode).Add("link.mavlink.geoid_separation_m", &m.geoid_separation_m);
  t.AddCustom(
      "link.mavlink.signing_key", [&m](ConfigNode& n, const std::string& key) { n.Get(key, &m.signing_key); },
      [&m](YAML::Emitter& e) { e << (m.signing_key.empty() ? "" : "(set, not shown)"); });
  t.Add("link.mavlink.accept_unsigned", &m.accept_unsigned).Add("link.mavlink.signing_link_id", &m.signing_link_id);
  t.Add("link.mavlink.reopen_interval_s", &m.reopen_interval_s);
}

StatusOr<PlannerStageOptions> LoadPlannerStageConfig(const std::string& path) {
  auto doc = LoadYamlMap(path);
  if (!doc.ok()) return doc.status();
  ConfigNode root = ConfigNode::Root(*doc, path);
  PlannerStageOptions o;
  KeyTable t;
  BindPlannerStageKeys(t, &o);
  t.Read(root, /*whole_file=*/false);
  TD_RETURN_IF_ERROR(root.status().WithContext(path));
  return o;
}

}  // namespace touchdown
