# A world built from a real DEM: pass it with --dem PATH, e.g.
#   touchdown render --world config/worlds/dem-example.yaml \
#     --dem ../shared/data/dem/n00_e006_3arc_v2.dt1 --out /tmp/saotome
# The default origin is over São Tomé's land (moderate relief); move it
# with --lat/--lon. DEM heights are taken as ellipsoid heights (DESIGN §3).
origin: {lat_deg: 0.3767, lon_deg: 6.6808, height_m: 0.0}
seed: 3
terrain:
  size_m: [1200, 1200]
  resolution_m: 0.25
  dem: ""
  micro_relief_m: 0.3          # a 90 m DEM is smooth: add metre-scale relief
  micro_relief_wavelength_m: 40
obstacles: {buildings: 6, trees: 300, rocks: 200}
appearance: {roads: 2, field_size_m: 70}
target: {enabled: false}
camera: {width: 640, height: 480, hfov_deg: 60}
flight: {pattern: line, altitude_agl_m: 250, speed_mps: 10, frame_rate_hz: 2.5, frames: 40, start_m: [0, -150], heading_deg: 0}
gpsins: {rate_hz: 33.3, position_sigma_m: 3.0, attitude_quat_sigma: 0.01}
image: {noise_sigma: 1.0}
