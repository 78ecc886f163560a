#include "daemon/world_config.h"

#include <filesystem>

#include "daemon/config_node.h"

namespace touchdown {
namespace fs = std::filesystem;

StatusOr<sim::RenderJob> LoadRenderJob(const std::string& path) {
  auto doc_or = LoadYamlMap(path);
  if (!doc_or.ok()) return doc_or.status();
  const YAML::Node doc = *doc_or;
  sim::RenderJob job;
  sim::WorldOptions& w = job.world;
  ConfigNode root = ConfigNode::Root(doc, path);
  {
    ConfigNode o = root.Child("origin");
    o.Get("lat_deg", &w.origin.lat_deg);
    o.Get("lon_deg", &w.origin.lon_deg);
    o.Get("height_m", &w.origin.height_m);
    o.RejectUnknownKeys();
  }
  root.Get("seed", &w.seed);
  root.Get("threads", &w.threads);
  {
    ConfigNode t = root.Child("terrain");
    double size[2] = {w.size_east_m, w.size_north_m};
    t.GetList("size_m", 2, size);
    w.size_east_m = size[0];
    w.size_north_m = size[1];
    t.Get("resolution_m", &w.resolution_m);
    t.Get("dem", &w.dem_path);
    t.Get("micro_relief_m", &w.micro_relief_m);
    t.Get("micro_relief_wavelength_m", &w.micro_relief_wavelength_m);
    ConfigNode p = t.Child("procedural");
    auto& pr = w.procedural;
    p.Get("relief_m", &pr.relief_m);
    p.Get("hill_wavelength_m", &pr.hill_wavelength_m);
    p.Get("ridge_height_m", &pr.ridge_height_m);
    p.Get("ridge_wavelength_m", &pr.ridge_wavelength_m);
    p.Get("roughness_m", &pr.roughness_m);
    p.Get("roughness_wavelength_m", &pr.roughness_wavelength_m);
    p.Get("plateaus", &pr.plateaus);
    double pradius[2] = {pr.plateau_radius_min_m, pr.plateau_radius_max_m};
    p.GetList("plateau_radius_m", 2, pradius);
    pr.plateau_radius_min_m = pradius[0];
    pr.plateau_radius_max_m = pradius[1];
    p.Get("ramps", &pr.ramps);
    p.Get("ramp_size_m", &pr.ramp_size_m);
    p.Get("coarse_spacing_m", &pr.coarse_spacing_m);
    p.RejectUnknownKeys();
    t.RejectUnknownKeys();
  }
  {
    ConfigNode o = root.Child("obstacles");
    o.Get("buildings", &w.obstacles.buildings);
    o.Get("trees", &w.obstacles.trees);
    o.Get("rocks", &w.obstacles.rocks);
    o.Get("rocks_per_rough_plateau", &w.obstacles.rocks_per_rough_plateau);
    o.Get("target_clear_radius_m", &w.obstacles.target_clear_radius_m);
    o.RejectUnknownKeys();
  }
  {
    ConfigNode a = root.Child("appearance");
    a.Get("ortho", &w.appearance.ortho_path);
    a.Get("roads", &w.appearance.roads);
    a.Get("field_size_m", &w.appearance.field_size_m);
    a.Get("detail_contrast", &w.appearance.detail_contrast);
    a.Get("sun_azimuth_deg", &w.appearance.sun_azimuth_deg);
    a.Get("sun_elevation_deg", &w.appearance.sun_elevation_deg);
    a.RejectUnknownKeys();
  }
  {
    ConfigNode t = root.Child("target");
    t.Get("enabled", &w.target.enabled);
    t.Get("east_m", &w.target.east_m);
    t.Get("north_m", &w.target.north_m);
    int sq[2] = {w.target.squares_x, w.target.squares_y};
    t.GetList("squares", 2, sq);
    w.target.squares_x = sq[0];
    w.target.squares_y = sq[1];
    t.Get("square_m", &w.target.square_m);
    t.Get("yaw_deg", &w.target.yaw_deg);
    t.RejectUnknownKeys();
  }
  {
    ConfigNode c = root.Child("camera");
    int width = job.camera.width(), height = job.camera.height();
    double hfov = 60;
    double dist[5] = {0, 0, 0, 0, 0};
    c.Get("width", &width);
    c.Get("height", &height);
    c.Get("hfov_deg", &hfov);
    c.GetList("distortion", 5, dist);
    c.GetList("cam_from_body_t", 3, job.cam_from_body_t.data());
    c.RejectUnknownKeys();
    if (!(hfov > 1 && hfov < 170)) return Status::Error(path + ": camera.hfov_deg must be in (1, 170), got " + std::to_string(hfov));
    job.camera = PinholeCamera::FromHorizontalFov(width, height, hfov, Distortion{dist[0], dist[1], dist[2], dist[3], dist[4]});
  }
  {
    ConfigNode f = root.Child("flight");
    std::string pattern = sim::PatternName(job.flight.pattern);
    f.Get("pattern", &pattern);
    auto p = sim::ParsePattern(pattern);
    if (!p.ok()) return p.status().WithContext(path);
    job.flight.pattern = *p;
    f.Get("altitude_agl_m", &job.flight.altitude_agl_m);
    f.Get("speed_mps", &job.flight.speed_mps);
    f.Get("frame_rate_hz", &job.frame_rate_hz);
    f.Get("frames", &job.frames);
    double start[2] = {job.flight.start_east_m, job.flight.start_north_m};
    f.GetList("start_m", 2, start);
    job.flight.start_east_m = start[0];
    job.flight.start_north_m = start[1];
    f.Get("heading_deg", &job.flight.heading_deg);
    f.Get("leg_m", &job.flight.leg_m);
    f.Get("spacing_m", &job.flight.spacing_m);
    f.Get("radius_m", &job.flight.radius_m);
    f.Get("climb_rate_mps", &job.flight.climb_rate_mps);
    f.Get("turn_radius_m", &job.flight.turn_radius_m);
    f.Get("camera_tilt_deg", &job.flight.camera_tilt_deg);
    f.Get("attitude_wobble_deg", &job.flight.attitude_wobble_deg);
    f.Get("start_time_s", &job.start_time_s);
    f.RejectUnknownKeys();
  }
  {
    ConfigNode g = root.Child("gpsins");
    auto& o = job.gpsins;
    g.Get("rate_hz", &o.rate_hz);
    g.Get("position_sigma_m", &o.position_sigma_m);
    g.Get("attitude_quat_sigma", &o.attitude_quat_sigma);
    g.GetList("position_bias_m", 3, o.position_bias_m.data());
    Eigen::Vector3d bias_deg = o.attitude_bias_rad * 180.0 / M_PI;
    g.GetList("attitude_bias_deg", 3, bias_deg.data());
    o.attitude_bias_rad = bias_deg * M_PI / 180.0;
    g.Get("velocity_sigma_mps", &o.velocity_sigma_mps);
    g.Get("latency_s", &o.latency_s);
    g.Get("jitter_s", &o.jitter_s);
    g.Get("dropout_rate_hz", &o.dropout_rate_hz);
    g.Get("dropout_duration_s", &o.dropout_duration_s);
    g.RejectUnknownKeys();
  }
  {
    ConfigNode i = root.Child("image");
    i.Get("noise_sigma", &job.image.noise_sigma);
    i.Get("exposure_drift", &job.image.exposure_drift);
    i.Get("exposure_period_s", &job.image.exposure_period_s);
    i.Get("vignetting", &job.image.vignetting);
    i.Get("gain", &job.image.gain);
    i.Get("blur_px", &job.image.blur_px);
    i.Get("bit_depth", &job.image.bit_depth);
    i.Get("threads", &job.image.threads);
    i.RejectUnknownKeys();
  }
  {
    ConfigNode m = root.Child("safe_mask");
    m.Get("site_radius_m", &job.safe_mask.site_radius_m);
    m.Get("max_slope_deg", &job.safe_mask.max_slope_deg);
    m.Get("max_rms_m", &job.safe_mask.max_rms_m);
    m.Get("max_obstacle_m", &job.safe_mask.max_obstacle_m);
    m.Get("resolution_m", &job.safe_mask.resolution_m);
    m.RejectUnknownKeys();
  }
  {
    ConfigNode t = root.Child("truth");
    t.Get("depth", &job.write_depth);
    t.Get("rasters", &job.write_truth_rasters);
    t.RejectUnknownKeys();
  }
  root.RejectUnknownKeys();
  TD_RETURN_IF_ERROR(root.status().WithContext(path));
  // Relative file paths are relative to the YAML file.
  const fs::path base = fs::path(path).parent_path();
  auto resolve = [&](std::string* p) {
    if (!p->empty() && fs::path(*p).is_relative()) *p = (base / *p).lexically_normal().string();
  };
  resolve(&w.dem_path);
  resolve(&w.appearance.ortho_path);
  return job;
}

std::string RenderJobToYaml(const sim::RenderJob& job) {
  const sim::WorldOptions& w = job.world;
  YAML::Emitter e;
  e.SetDoublePrecision(12);
  auto list = [&](std::initializer_list<double> v) {
    e << YAML::Flow << YAML::BeginSeq;
    for (double x : v) e << x;
    e << YAML::EndSeq;
  };
  e << YAML::BeginMap;
  e << YAML::Key << "origin" << YAML::Value << YAML::Flow << YAML::BeginMap << YAML::Key << "lat_deg" << YAML::Value
    << w.origin.lat_deg << YAML::Key << "lon_deg" << YAML::Value << w.origin.lon_deg << YAML::Key << "height_m"
    << YAML::Value << w.origin.height_m << YAML::EndMap;
  e << YAML::Key << "seed" << YAML::Value << w.seed;
  e << YAML::Key << "terrain" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "size_m" << YAML::Value; list({w.size_east_m, w.size_north_m});
  e << YAML::Key << "resolution_m" << YAML::Value << w.resolution_m;
  e << YAML::Key << "dem" << YAML::Value << w.dem_path;
  e << YAML::Key << "micro_relief_m" << YAML::Value << w.micro_relief_m;
  e << YAML::Key << "micro_relief_wavelength_m" << YAML::Value << w.micro_relief_wavelength_m;
  const auto& p = w.procedural;
  e << YAML::Key << "procedural" << YAML::Value << YAML::BeginMap << YAML::Key << "relief_m" << YAML::Value << p.relief_m
    << YAML::Key << "hill_wavelength_m" << YAML::Value << p.hill_wavelength_m << YAML::Key << "ridge_height_m"
    << YAML::Value << p.ridge_height_m << YAML::Key << "ridge_wavelength_m" << YAML::Value << p.ridge_wavelength_m
    << YAML::Key << "roughness_m" << YAML::Value << p.roughness_m << YAML::Key << "roughness_wavelength_m"
    << YAML::Value << p.roughness_wavelength_m << YAML::Key << "plateaus" << YAML::Value << p.plateaus
    << YAML::Key << "plateau_radius_m" << YAML::Value;
  list({p.plateau_radius_min_m, p.plateau_radius_max_m});
  e << YAML::Key << "ramps" << YAML::Value << p.ramps << YAML::Key << "ramp_size_m" << YAML::Value << p.ramp_size_m
    << YAML::Key << "coarse_spacing_m" << YAML::Value << p.coarse_spacing_m << YAML::EndMap;
  e << YAML::EndMap;
  const auto& o = w.obstacles;
  e << YAML::Key << "obstacles" << YAML::Value << YAML::BeginMap << YAML::Key << "buildings" << YAML::Value << o.buildings
    << YAML::Key << "trees" << YAML::Value << o.trees << YAML::Key << "rocks" << YAML::Value << o.rocks << YAML::Key
    << "rocks_per_rough_plateau" << YAML::Value << o.rocks_per_rough_plateau << YAML::Key << "target_clear_radius_m"
    << YAML::Value << o.target_clear_radius_m << YAML::EndMap;
  const auto& a = w.appearance;
  e << YAML::Key << "appearance" << YAML::Value << YAML::BeginMap << YAML::Key << "ortho" << YAML::Value << a.ortho_path
    << YAML::Key << "roads" << YAML::Value << a.roads << YAML::Key << "field_size_m" << YAML::Value << a.field_size_m
    << YAML::Key << "detail_contrast" << YAML::Value << a.detail_contrast << YAML::Key << "sun_azimuth_deg"
    << YAML::Value << a.sun_azimuth_deg << YAML::Key << "sun_elevation_deg" << YAML::Value << a.sun_elevation_deg
    << YAML::EndMap;
  const auto& t = w.target;
  e << YAML::Key << "target" << YAML::Value << YAML::BeginMap << YAML::Key << "enabled" << YAML::Value << t.enabled
    << YAML::Key << "east_m" << YAML::Value << t.east_m << YAML::Key << "north_m" << YAML::Value << t.north_m
    << YAML::Key << "squares" << YAML::Value;
  list({static_cast<double>(t.squares_x), static_cast<double>(t.squares_y)});
  e << YAML::Key << "square_m" << YAML::Value << t.square_m << YAML::Key << "yaw_deg" << YAML::Value << t.yaw_deg
    << YAML::EndMap;
  const Distortion& d = job.camera.distortion();
  e << YAML::Key << "camera" << YAML::Value << YAML::BeginMap << YAML::Key << "width" << YAML::Value
    << job.camera.width() << YAML::Key << "height" << YAML::Value << job.camera.height() << YAML::Key << "hfov_deg"
    << YAML::Value << 2 * std::atan(0.5 * job.camera.width() / job.camera.fx()) * 180 / M_PI << YAML::Key
    << "distortion" << YAML::Value;
  list({d.k1, d.k2, d.p1, d.p2, d.k3});
  e << YAML::Key << "cam_from_body_t" << YAML::Value;
  list({job.cam_from_body_t.x(), job.cam_from_body_t.y(), job.cam_from_body_t.z()});
  e << YAML::EndMap;
  const auto& f = job.flight;
  e << YAML::Key << "flight" << YAML::Value << YAML::BeginMap << YAML::Key << "pattern" << YAML::Value
    << sim::PatternName(f.pattern) << YAML::Key << "altitude_agl_m" << YAML::Value << f.altitude_agl_m << YAML::Key
    << "speed_mps" << YAML::Value << f.speed_mps << YAML::Key << "frame_rate_hz" << YAML::Value << job.frame_rate_hz
    << YAML::Key << "frames" << YAML::Value << job.frames << YAML::Key << "start_m" << YAML::Value;
  list({f.start_east_m, f.start_north_m});
  e << YAML::Key << "heading_deg" << YAML::Value << f.heading_deg << YAML::Key << "leg_m" << YAML::Value << f.leg_m
    << YAML::Key << "spacing_m" << YAML::Value << f.spacing_m << YAML::Key << "radius_m" << YAML::Value << f.radius_m
    << YAML::Key << "climb_rate_mps" << YAML::Value << f.climb_rate_mps << YAML::Key << "turn_radius_m" << YAML::Value
    << f.turn_radius_m << YAML::Key << "camera_tilt_deg" << YAML::Value << f.camera_tilt_deg << YAML::Key
    << "attitude_wobble_deg" << YAML::Value << f.attitude_wobble_deg << YAML::Key << "start_time_s" << YAML::Value
    << job.start_time_s << YAML::EndMap;
  const auto& g = job.gpsins;
  e << YAML::Key << "gpsins" << YAML::Value << YAML::BeginMap << YAML::Key << "rate_hz" << YAML::Value << g.rate_hz
    << YAML::Key << "position_sigma_m" << YAML::Value << g.position_sigma_m << YAML::Key << "attitude_quat_sigma"
    << YAML::Value << g.attitude_quat_sigma << YAML::Key << "position_bias_m" << YAML::Value;
  list({g.position_bias_m.x(), g.position_bias_m.y(), g.position_bias_m.z()});
  const Eigen::Vector3d bd = g.attitude_bias_rad * 180 / M_PI;
  e << YAML::Key << "attitude_bias_deg" << YAML::Value;
  list({bd.x(), bd.y(), bd.z()});
  e << YAML::Key << "velocity_sigma_mps" << YAML::Value << g.velocity_sigma_mps << YAML::Key << "latency_s"
    << YAML::Value << g.latency_s << YAML::Key << "jitter_s" << YAML::Value << g.jitter_s << YAML::Key
    << "dropout_rate_hz" << YAML::Value << g.dropout_rate_hz << YAML::Key << "dropout_duration_s" << YAML::Value
    << g.dropout_duration_s << YAML::EndMap;
  const auto& i = job.image;
  e << YAML::Key << "image" << YAML::Value << YAML::BeginMap << YAML::Key << "noise_sigma" << YAML::Value
    << i.noise_sigma << YAML::Key << "exposure_drift" << YAML::Value << i.exposure_drift << YAML::Key
    << "exposure_period_s" << YAML::Value << i.exposure_period_s << YAML::Key << "vignetting" << YAML::Value
    << i.vignetting << YAML::Key << "gain" << YAML::Value << i.gain << YAML::Key << "blur_px" << YAML::Value
    << i.blur_px << YAML::Key << "bit_depth" << YAML::Value
    << i.bit_depth << YAML::Key << "threads" << YAML::Value << i.threads << YAML::EndMap;
  const auto& m = job.safe_mask;
  e << YAML::Key << "safe_mask" << YAML::Value << YAML::BeginMap << YAML::Key << "site_radius_m" << YAML::Value
    << m.site_radius_m << YAML::Key << "max_slope_deg" << YAML::Value << m.max_slope_deg << YAML::Key << "max_rms_m"
    << YAML::Value << m.max_rms_m << YAML::Key << "max_obstacle_m" << YAML::Value << m.max_obstacle_m << YAML::Key
    << "resolution_m" << YAML::Value << m.resolution_m << YAML::EndMap;
  e << YAML::Key << "truth" << YAML::Value << YAML::BeginMap << YAML::Key << "depth" << YAML::Value << job.write_depth
    << YAML::Key << "rasters" << YAML::Value << job.write_truth_rasters << YAML::EndMap;
  e << YAML::Key << "threads" << YAML::Value << w.threads;
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace touchdown
