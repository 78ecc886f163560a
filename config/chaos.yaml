# make chaos (scripts/chaos; README "Fault campaign"): the sim mission with
# faults injected on its clock. This is the first of three runs: the faults
# below, each judged as it plays out (OUT/faults.md), ending in the correct
# ABORT of a 20 s STATE loss. scripts/chaos then restarts touchdownd on the
# same state dir and SIGKILLs it mid-search, and restarts it once more to
# land from the snapshot the kill left. Keys as in README "touchdownd config".
mode: sim
camera: sim
sim:
  world: worlds/procedural.yaml
  enable_agl_m: 120
  clock_rate: 4
  pace_to_pipeline: true           # the same mission on a loaded machine: the clock waits for the pipeline
  auto_approve_s: -1               # nobody approves in the first run: each held site is rejected
  auto_reject_s: 8                 # 8 s into its hold, so the faults play out in search, spiral and hold
  max_mission_s: 600
  resume: true                     # runs 2 and 3 continue the map the run before left
  faults:
    - {kind: camera_stall, at_s: 30, duration_s: 3}
    - {kind: corrupt_frames, at_s: 50, count: 3}        # black, noise, half size
    - {kind: gpsins_gap, at_s: 70, duration_s: 5}
    - {kind: gps_jump, at_s: 95, duration_s: 0.3, offset_m: 50}
    - {kind: state_loss, at_s: 115, duration_s: 2}
    - {kind: link_garbage, at_s: 135, count: 3000}      # and 20 bad-CRC STATE frames
    - {kind: monitor_flood, at_s: 155, duration_s: 8, count: 200}
    - {kind: state_loss, at_s: 180, duration_s: 20}     # past state_abort_timeout_s: ABORT
state:
  dir: chaos-out/state
  snapshot_interval_s: 10
output:
  dir: chaos-out/run1
monitor:
  bind: 127.0.0.1
  port: 0                          # any free port (logged)
  token: chaos-token
pipeline:
  poses: truth
  detect_every: 5
planner:
  leg_spacing_m: 80
  cruise_speed_mps: 8
  spiral_speed_mps: 4
  spiral_radius_m: 40
  spiral_turns: 1
  spiral_points_per_turn: 12
  hover_height_m: 25
  descent_speed_mps: 1.5
  final_descent_speed_mps: 0.5
link:
  device: ""
