#include "daemon/options/pipeline_config.h"

namespace touchdown {

void BindPipelineKeys(KeyTable& t, PipelineOptions* o) {
  t.Add("pipeline.poses", &o->poses).Add("pipeline.detect_every", &o->detect_every);
  t.Add("pipeline.frame_queue", &o->frame_queue).Add("pipeline.stage_queue", &o->stage_queue);
  t.Add("pipeline.max_waiting_frames", &o->max_waiting_frames);
  auto& fg = o->frame_gate;
  t.Add("pipeline.frame_gate.enabled", &fg.enabled).Add("pipeline.frame_gate.max_dark_fraction", &fg.max_dark_fraction);
  t.Add("pipeline.frame_gate.max_saturated_fraction", &fg.max_saturated_fraction);
  t.Add("pipeline.frame_gate.min_contrast_grey", &fg.min_contrast_grey);
  auto& tr = o->tracker;
  t.Add("pipeline.tracker.max_features", &tr.max_features).Add("pipeline.tracker.window_px", &tr.window_px);
  t.Add("pipeline.tracker.pyramid_levels", &tr.pyramid_levels).Add("pipeline.tracker.max_fb_error_px", &tr.max_fb_error_px);
  t.Add("pipeline.tracker.derotate_min_deg", &tr.derotate_min_deg).Add("pipeline.tracker.anchor_templates", &tr.anchor_templates);
  auto& w = o->window;
  t.Add("pipeline.window.window_frames", &w.window_frames).Add("pipeline.window.max_iterations", &w.max_iterations);
  t.Add("pipeline.window.max_landmarks", &w.max_landmarks).Add("pipeline.window.gps_window_s", &w.gps_window_s);
  t.Add("pipeline.window.gps_velocity_sigma_mps", &w.gps_velocity_sigma_mps);
  t.Add("pipeline.window.gps_position_sigma_m", &w.gps_position_sigma_m).Add("pipeline.window.gps_attitude_sigma_rad", &w.gps_attitude_sigma_rad);
  t.Add("pipeline.window.estimate_time_offset", &w.estimate_time_offset).Add("pipeline.window.time_offset_prior_s", &w.time_offset_prior_s);
  t.Add("pipeline.window.time_offset_sigma_s", &w.time_offset_sigma_s).Add("pipeline.window.max_time_offset_s", &w.max_time_offset_s);
  t.Add("pipeline.window.gps_bias_sigma_m", &w.gps_bias_sigma_m).Add("pipeline.window.gps_bias_tau_s", &w.gps_bias_tau_s);
  t.Add("pipeline.window.gps_velocity_bias_sigma_mps", &w.gps_velocity_bias_sigma_mps);
  t.Add("pipeline.window.gps_attitude_walk_rad_per_sqrt_s", &w.gps_attitude_walk_rad_per_sqrt_s)
      .Add("pipeline.window.gps_attitude_bias_sigma_rad", &w.gps_attitude_bias_sigma_rad);
  auto& ch = w.chain;
  t.Add("pipeline.window.chain.enabled", &ch.enabled).Add("pipeline.window.chain.frames", &ch.frames);
  t.Add("pipeline.window.chain.pairs", &ch.pairs).Add("pipeline.window.chain.pixel_sigma", &ch.pixel_sigma);
  t.Add("pipeline.window.chain.follow_s", &ch.follow_s).Add("pipeline.window.chain.step_rotation_deg", &ch.step_rotation_deg);
  t.Add("pipeline.window.chain.min_baseline_m", &ch.min_baseline_m).Add("pipeline.window.chain.min_tracks", &ch.min_tracks);
  t.Add("pipeline.window.chain.max_correction_deg", &ch.max_correction_deg);
  t.Add("pipeline.window.chain.hold_gauge", &ch.hold_gauge);
  auto& imu = w.imu;
  t.Add("pipeline.window.imu.enabled", &imu.enabled).Add("pipeline.window.imu.gyro_noise_density", &imu.noise.gyro_noise_density);
  t.Add("pipeline.window.imu.accel_noise_density", &imu.noise.accel_noise_density);
  t.Add("pipeline.window.imu.gyro_bias_walk", &imu.gyro_bias_walk).Add("pipeline.window.imu.accel_bias_walk", &imu.accel_bias_walk);
  t.Add("pipeline.window.imu.gyro_bias_sigma", &imu.gyro_bias_sigma).Add("pipeline.window.imu.accel_bias_sigma", &imu.accel_bias_sigma);
  t.Add("pipeline.window.imu.max_gap_s", &imu.max_gap_s).Add("pipeline.window.imu.max_disagreement_sigmas", &imu.max_disagreement_sigmas);
  auto& i = o->iekf;
  t.Add("pipeline.iekf.max_features", &i.max_features).Add("pipeline.iekf.iterations", &i.iterations);
  t.Add("pipeline.iekf.pixel_sigma", &i.pixel_sigma).Add("pipeline.iekf.accel_sigma", &i.accel_sigma);
  t.Add("pipeline.iekf.angular_accel_sigma", &i.angular_accel_sigma);
  t.Add("pipeline.iekf.gps_position_sigma_m", &i.gps_position_sigma_m).Add("pipeline.iekf.gps_attitude_sigma_rad", &i.gps_attitude_sigma_rad);
  t.Add("pipeline.iekf.reference_walk_sigma_m", &i.reference_walk_sigma_m);
  t.Add("pipeline.iekf.reference_walk_sigma_rad", &i.reference_walk_sigma_rad);
  auto& d = o->depth;
  t.Add("pipeline.depth.frames_per_reference", &d.max_frames_per_reference).Add("pipeline.depth.reference_stride", &d.reference_stride);
  t.Add("pipeline.depth.min_overlap", &d.min_overlap).Add("pipeline.depth.max_active", &d.max_active);
  t.Add("pipeline.depth.max_refused_streak", &d.max_refused_streak);
  t.Add("pipeline.depth.max_rel_sigma", &d.filter.max_rel_sigma).Add("pipeline.depth.initial_search_px", &d.parallax.initial_search_px);
  t.Add("pipeline.depth.residual_variance_factor", &d.parallax.residual_variance_factor);
  t.Add("pipeline.depth.fine_window_radius", &d.parallax.fine_window_radius);
  t.Add("pipeline.depth.psf_sigma_px", &d.parallax.psf_sigma_px);
  auto& rf = d.parallax.refine;
  t.Add("pipeline.depth.refine.enabled", &rf.enabled).Add("pipeline.depth.refine.levels", &rf.levels);
  t.Add("pipeline.depth.refine.points", &rf.points).Add("pipeline.depth.refine.max_iterations", &rf.max_iterations);
  t.Add("pipeline.depth.refine.prior_rotation_deg", &rf.prior_rotation_deg);
  t.Add("pipeline.depth.refine.prior_translation_m", &rf.prior_translation_m);
  t.Add("pipeline.depth.refine.max_correction_sigmas", &rf.max_correction_sigmas);
  t.Add("pipeline.depth.refine.min_frames", &rf.min_frames).Add("pipeline.depth.refine.hold_along_baseline", &rf.hold_along_baseline);
  auto& m = o->map;
  t.Add("pipeline.map.block_size_m", &m.block_size_m).Add("pipeline.map.max_blocks", &m.max_blocks);
  t.Add("pipeline.map.stale_after_s", &m.stale_after_s);
  auto& al = o->align;
  t.Add("pipeline.align.enabled", &al.enabled).Add("pipeline.align.min_cells", &al.min_cells);
  t.Add("pipeline.align.max_offset_m", &al.max_offset_m).Add("pipeline.align.max_tilt_deg", &al.max_tilt_deg);
  t.Add("pipeline.align.prior_offset_sigma_m", &al.prior_offset_sigma_m).Add("pipeline.align.prior_tilt_sigma_deg", &al.prior_tilt_sigma_deg);
  t.Add("pipeline.align.share", &al.share).Add("pipeline.align.fit_tilt", &al.fit_tilt);
  t.Add("pipeline.align.tilt_sigma_prior_deg", &al.tilt_sigma_prior_deg);
  auto& l = o->landing;
  t.Add("pipeline.landing.max_slope_deg", &l.max_slope_deg).Add("pipeline.landing.max_rms_m", &l.max_rms_m);
  t.Add("pipeline.landing.max_obstacle_m", &l.max_obstacle_m).Add("pipeline.landing.max_unknown_fraction", &l.max_unknown_fraction);
  t.Add("pipeline.landing.obstacle_margin_sigmas", &l.obstacle_margin_sigmas);
  t.Add("pipeline.landing.obstacle_min_radius_m", &l.obstacle_min_radius_m);
  t.Add("pipeline.landing.slope_margin_sigmas", &l.slope_margin_sigmas).Add("pipeline.landing.error_correlation_m", &l.error_correlation_m);
  t.Add("pipeline.landing.min_fine_known_fraction", &l.min_fine_known_fraction);
}

StatusOr<PipelineOptions> LoadPipelineConfig(const std::string& path, const PipelineOptions& defaults) {
  auto node = LoadYamlMap(path);
  if (!node.ok()) return node.status();
  ConfigNode root = ConfigNode::Root(*node, path);
  PipelineOptions o = defaults;
  KeyTable t;
  BindPipelineKeys(t, &o);
  t.Read(root, /*whole_file=*/false);
  TD_RETURN_IF_ERROR(root.status());
  return o;
}

}  // namespace touchdown
