#include "daemon/pipeline_config.h"

namespace touchdown {

void ReadPipelineConfig(ConfigNode& root, PipelineOptions* o) {
  if (!root.Has("pipeline")) return;
  ConfigNode p = root.Child("pipeline");
  p.Get("poses", &o->poses);
  p.Get("detect_every", &o->detect_every);
  p.Get("frame_queue", &o->frame_queue);
  p.Get("stage_queue", &o->stage_queue);
  if (p.Has("tracker")) {
    ConfigNode t = p.Child("tracker");
    t.Get("max_features", &o->tracker.max_features);
    t.Get("window_px", &o->tracker.window_px);
    t.Get("pyramid_levels", &o->tracker.pyramid_levels);
    t.Get("max_fb_error_px", &o->tracker.max_fb_error_px);
    t.Get("derotate_min_deg", &o->tracker.derotate_min_deg);
    t.Get("anchor_templates", &o->tracker.anchor_templates);
    t.RejectUnknownKeys();
  }
  if (p.Has("window")) {
    ConfigNode w = p.Child("window");
    w.Get("window_frames", &o->window.window_frames);
    w.Get("max_iterations", &o->window.max_iterations);
    w.Get("max_landmarks", &o->window.max_landmarks);
    w.Get("gps_window_s", &o->window.gps_window_s);
    w.Get("gps_velocity_sigma_mps", &o->window.gps_velocity_sigma_mps);
    w.RejectUnknownKeys();
  }
  if (p.Has("iekf")) {
    ConfigNode i = p.Child("iekf");
    i.Get("max_features", &o->iekf.max_features);
    i.Get("iterations", &o->iekf.iterations);
    i.Get("pixel_sigma", &o->iekf.pixel_sigma);
    i.Get("accel_sigma", &o->iekf.accel_sigma);
    i.Get("angular_accel_sigma", &o->iekf.angular_accel_sigma);
    i.Get("gps_position_sigma_m", &o->iekf.gps_position_sigma_m);
    i.Get("gps_attitude_sigma_rad", &o->iekf.gps_attitude_sigma_rad);
    i.Get("reference_walk_sigma_m", &o->iekf.reference_walk_sigma_m);
    i.Get("reference_walk_sigma_rad", &o->iekf.reference_walk_sigma_rad);
    i.RejectUnknownKeys();
  }
  if (p.Has("depth")) {
    ConfigNode d = p.Child("depth");
    d.Get("frames_per_reference", &o->depth.max_frames_per_reference);
    d.Get("reference_stride", &o->depth.reference_stride);
    d.Get("min_overlap", &o->depth.min_overlap);
    d.Get("max_active", &o->depth.max_active);
    d.Get("max_rel_sigma", &o->depth.filter.max_rel_sigma);
    d.Get("initial_search_px", &o->depth.parallax.initial_search_px);
    d.RejectUnknownKeys();
  }
  if (p.Has("map")) {
    ConfigNode m = p.Child("map");
    m.Get("block_size_m", &o->map.block_size_m);
    m.Get("max_blocks", &o->map.max_blocks);
    m.Get("stale_after_s", &o->map.stale_after_s);
    m.RejectUnknownKeys();
  }
  if (p.Has("landing")) {
    ConfigNode l = p.Child("landing");
    l.Get("max_slope_deg", &o->landing.max_slope_deg);
    l.Get("max_rms_m", &o->landing.max_rms_m);
    l.Get("max_obstacle_m", &o->landing.max_obstacle_m);
    l.Get("max_unknown_fraction", &o->landing.max_unknown_fraction);
    l.Get("slope_margin_sigmas", &o->landing.slope_margin_sigmas);
    l.Get("error_correlation_m", &o->landing.error_correlation_m);
    l.Get("min_fine_known_fraction", &o->landing.min_fine_known_fraction);
    l.RejectUnknownKeys();
  }
  p.RejectUnknownKeys();
}

StatusOr<PipelineOptions> LoadPipelineConfig(const std::string& path, const PipelineOptions& defaults) {
  auto node = LoadYamlMap(path);
  if (!node.ok()) return node.status();
  ConfigNode root = ConfigNode::Root(*node, path);
  PipelineOptions o = defaults;
  ReadPipelineConfig(root, &o);
  TD_RETURN_IF_ERROR(root.status());
  return o;
}

}  // namespace touchdown
