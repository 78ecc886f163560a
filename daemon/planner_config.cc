#include "daemon/planner_config.h"

namespace touchdown {

void ReadPlannerStageConfig(ConfigNode& root, PlannerStageOptions* o) {
  {
    ConfigNode p = root.Child("planner");
    planner::PlannerOptions& q = o->planner;
    p.Get("leg_spacing_m", &q.leg_spacing_m);
    p.Get("cruise_speed_mps", &q.cruise_speed_mps);
    p.Get("spiral_speed_mps", &q.spiral_speed_mps);
    p.Get("spiral_radius_m", &q.spiral_radius_m);
    p.Get("spiral_turns", &q.spiral_turns);
    p.Get("spiral_points_per_turn", &q.spiral_points_per_turn);
    p.Get("hover_height_m", &q.hover_height_m);
    p.Get("slow_descent_agl_m", &q.slow_descent_agl_m);
    p.Get("descent_speed_mps", &q.descent_speed_mps);
    p.Get("final_descent_speed_mps", &q.final_descent_speed_mps);
    p.Get("yaw_rate_rps", &q.yaw_rate_rps);
    p.Get("max_candidate_distance_m", &q.max_candidate_distance_m);
    p.Get("reject_score_factor", &q.reject_score_factor);
    p.Get("waypoint_reached_m", &q.waypoint_reached_m);
    p.Get("state_hold_timeout_s", &q.state_hold_timeout_s);
    p.Get("state_abort_timeout_s", &q.state_abort_timeout_s);
    p.Get("geofence_radius_m", &q.geofence_radius_m);
    p.Get("min_agl_m", &q.min_agl_m);
    p.Get("max_agl_m", &q.max_agl_m);
    p.Get("max_speed_mps", &q.max_speed_mps);
    p.Get("max_vertical_speed_mps", &q.max_vertical_speed_mps);
    p.Get("max_yaw_rate_rps", &q.max_yaw_rate_rps);
    p.Get("step_hz", &o->step_hz);
    p.Get("max_plausible_speed_mps", &o->max_plausible_speed_mps);
    p.Get("jump_accept_count", &o->jump_accept_count);
    if (p.Has("ground_height_m")) {
      double h = 0;
      p.Get("ground_height_m", &h);
      o->enable_ground_height_m = h;
    }
    p.RejectUnknownKeys();
  }
  {
    ConfigNode l = root.Child("link");
    l.Get("device", &o->serial.device);
    int baud = static_cast<int>(o->serial.baud);
    l.Get("baud", &baud);
    o->serial.baud = baud > 0 ? static_cast<unsigned>(baud) : 0;
    l.Get("reopen_interval_s", &o->serial.reopen_interval_s);
    l.Get("write_timeout_s", &o->serial.write_timeout_s);
    l.Get("heartbeat_hz", &o->heartbeat_hz);
    l.RejectUnknownKeys();
  }
}

StatusOr<PlannerStageOptions> LoadPlannerStageConfig(const std::string& path) {
  auto doc = LoadYamlMap(path);
  if (!doc.ok()) return doc.status();
  ConfigNode root = ConfigNode::Root(*doc, path);
  PlannerStageOptions o;
  ReadPlannerStageConfig(root, &o);
  TD_RETURN_IF_ERROR(root.status().WithContext(path));
  return o;
}

}  // namespace touchdown
