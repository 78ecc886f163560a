# touchdownd --config config/flight.yaml
# Flight mode: a live camera into the pipeline, the vehicle link on a serial
# port, the planner flying the vehicle. Shipped set up for Aravis's fake GigE
# Vision camera on loopback, so the flight path runs on any machine:
#   arv-fake-gv-camera-0.8 -i 127.0.0.1 &
#   touchdown pty-bridge /tmp/fc /tmp/vision &            # a null-modem cable
#   touchdown flightsim --serial /tmp/fc &                # the flight computer
#   touchdownd --config config/flight.yaml --serial /tmp/vision
# On the vehicle: camera aravis:<device id or IP> (or dc1394:<GUID>),
# capture.intrinsics from `touchdown calib`, link.device the RS-232 port.
# Every key is documented in README "touchdownd config".
mode: flight
camera: aravis:127.0.0.1           # aravis:ID (device id or IP; empty = first found) | dc1394:GUID
capture:
  intrinsics: fake-camera.yaml     # camera.yaml (sequence format), relative to this file; its size must be the camera's
  pixel_format: Mono8              # Mono8 | Mono16
  frame_rate_hz: 5                 # 0: the camera's setting
  exposure_us: 0                   # 0: the camera's setting
  packet_size: 0                   # GigE Vision packet size (bytes); 0: negotiated
  buffers: 8
  grab_timeout_s: 0.5
  reconnect_after_s: 2             # no frame this long: close and re-open the camera
  reconnect_interval_s: 0.5
  latency_s: 0                     # exposure to host arrival
  # origin: {lat_deg: 0.33, lon_deg: 6.73, height_m: 0}   # default: the first valid STATE
state:
  dir: touchdown-state             # map snapshots (map.tdmap); a restart continues this map
  snapshot_interval_s: 30
  on_corrupt: quarantine           # a snapshot that cannot be loaded at start: quarantine (rename, start empty) | refuse
output:
  dir: touchdown-out               # report.json, map.tif, map.png, candidates.json, poses.tum at the end
  record_dir: ""                   # raw frames + GPS/INS as a sequence directory (or --record DIR)
monitor:
  bind: 127.0.0.1
  port: 8080
  token: change-me                 # operator actions: Authorization: Bearer <token>
  max_commands_per_s: 1
pipeline:
  poses: window                    # gpsins | iekf | analytic | window (no truth in flight)
  window:
    # Set your unit's white noise per sample (README "touchdownd config"; the defaults are the seed's unit).
    gps_position_sigma_m: 3.0
    gps_attitude_sigma_rad: 0.02
    # The camera's clock against the GPS/INS clock is never exactly known: estimate it (README
    # "eval motion", "The camera clock"); an estimate beyond max_time_offset_s is held at the prior and flagged.
    estimate_time_offset: true
    time_offset_prior_s: 0.0
    time_offset_sigma_s: 0.03
    # A receiver whose error wanders (Gauss-Markov): its steady-state sigma per axis; gps_position_sigma_m
    # is then the white part. 0 = white only.
    gps_bias_sigma_m: 0.0
    # A GPS/INS whose velocities are biased: the bias as a state, its prior sigma per axis [m/s]
    # (README "eval motion", "The GPS/INS velocity bias"). 0 = off.
    gps_velocity_bias_sigma_mps: 0.05
    # An INS whose attitude drifts: the drift as a state, a random walk of this density per axis
    # [rad/sqrt(s)] (0.6 deg/sqrt(h) = 1.75e-4; README "eval motion", "The INS attitude drift"). 0 = off.
    gps_attitude_walk_rad_per_sqrt_s: 1.75e-4
    # An IMU (imu.csv in a recording, HIGHRES_IMU over MAVLink) is fused when it is there; set your
    # unit's noise (README "Motion stamping with an IMU"; the defaults are a tactical MEMS unit's).
    imu:
      enabled: true
planner:
  leg_spacing_m: 80
  cruise_speed_mps: 8
link:
  device: /dev/ttyS0               # the flight computer's RS-232 port (or --serial DEVICE)
  baud: 115200
