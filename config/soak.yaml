# make soak: touchdownd's sim mission for two simulated hours at 20x real
# time (about 6 minutes of wall time, every core busy). No site is ever
# approved: each one the planner holds over is rejected after 20 s, so it
# searches, spirals and holds over and over while the pipeline maps, with a
# STATE dropout every 10 minutes; the map
# is capped at 4000 blocks so it reaches its memory bound during the warm-up
# and recycles after. scripts/soak checks the report: the mission lasted,
# resident memory stayed within 10 % after the warm-up, no queue grew past
# its bound. Keys as in README "touchdownd config".
mode: sim
camera: sim
sim:
  world: worlds/procedural.yaml
  enable_agl_m: 120
  clock_rate: 20
  auto_approve_s: -1
  auto_reject_s: 20
  max_mission_s: 7200
  resource_sample_s: 30
  # STATE dropouts every 10 simulated minutes, 2 s and 8 s in turn (short
  # of the 15 s abort): each must HOLD and fly on (td_soak_check fails on a
  # failed row; a shortened soak leaves the later ones not injected).
  faults:
    - {kind: state_loss, at_s: 300, duration_s: 2}
    - {kind: state_loss, at_s: 900, duration_s: 8}
    - {kind: state_loss, at_s: 1500, duration_s: 2}
    - {kind: state_loss, at_s: 2100, duration_s: 8}
    - {kind: state_loss, at_s: 2700, duration_s: 2}
    - {kind: state_loss, at_s: 3300, duration_s: 8}
    - {kind: state_loss, at_s: 3900, duration_s: 2}
    - {kind: state_loss, at_s: 4500, duration_s: 8}
    - {kind: state_loss, at_s: 5100, duration_s: 2}
    - {kind: state_loss, at_s: 5700, duration_s: 8}
    - {kind: state_loss, at_s: 6300, duration_s: 2}
    - {kind: state_loss, at_s: 6900, duration_s: 8}
state:
  dir: soak-out/state
  snapshot_interval_s: 60
output:
  dir: soak-out
monitor:
  bind: 127.0.0.1
  port: 0                          # any free port
  token: soak-token
pipeline:
  poses: truth
  detect_every: 5
  map:
    max_blocks: 4000
planner:
  leg_spacing_m: 80
  cruise_speed_mps: 8
  spiral_speed_mps: 4
  spiral_radius_m: 40
  spiral_turns: 1
  spiral_points_per_turn: 12
  hover_height_m: 25
link:
  device: ""
