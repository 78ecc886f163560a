# Self-contained demo world: procedural terrain with hills, ridges, flat
# plateaus, planar ramps of every grade, buildings, trees, rocks, and a
# checkerboard landing target. Every key is documented in README "World YAML".
origin: {lat_deg: 37.9150, lon_deg: -122.3370, height_m: 0.0}
seed: 7
terrain:
  size_m: [1000, 1000]
  resolution_m: 0.25
  micro_relief_m: 0.03
  micro_relief_wavelength_m: 8
  procedural:
    relief_m: 50
    hill_wavelength_m: 700
    ridge_height_m: 20
    ridge_wavelength_m: 900
    roughness_m: 0.8
    roughness_wavelength_m: 30
    plateaus: 10
    plateau_radius_m: [15, 35]
    ramps: 9
    ramp_size_m: 50
obstacles: {buildings: 10, trees: 120, rocks: 300, rocks_per_rough_plateau: 3, target_clear_radius_m: 15}
appearance: {roads: 4, field_size_m: 90, detail_contrast: 0.18, sun_azimuth_deg: 135, sun_elevation_deg: 50}
target: {enabled: true, east_m: 40, north_m: 60, squares: [6, 6], square_m: 1.0, yaw_deg: 20}
camera: {width: 640, height: 480, hfov_deg: 60, distortion: [0, 0, 0, 0, 0], cam_from_body_t: [0, 0, 0]}
flight:
  pattern: line
  altitude_agl_m: 120
  speed_mps: 8
  frame_rate_hz: 5
  frames: 40
  start_m: [0, -100]
  heading_deg: 0
  camera_tilt_deg: 0
  attitude_wobble_deg: 0.3
gpsins: {rate_hz: 33.3, position_sigma_m: 3.0, attitude_quat_sigma: 0.01}
image: {noise_sigma: 1.0, exposure_drift: 0.0, vignetting: 0.0, bit_depth: 8}
safe_mask: {site_radius_m: 5.0, max_slope_deg: 4.0, max_rms_m: 0.1, max_obstacle_m: 0.3, resolution_m: 1.0}
truth: {depth: true, rasters: true}
