# touchdownd --config config/sim.yaml   (make demo)
# The closed-loop landing mission on the procedural world: the flight-computer
# simulator on a pseudo-terminal, the planner on the daemon's real serial code,
# frames rendered from the simulated vehicle's true pose. Every key is
# documented in README "touchdownd config".
mode: sim
camera: sim
sim:
  world: worlds/procedural.yaml    # relative to this file
  enable_agl_m: 120                # the vehicle starts hovering here above flight.start_m
  clock_rate: 4                    # simulated seconds per real second
  auto_approve_s: 5                # the demo's operator approves 5 s into the hold (-1: wait)
  max_mission_s: 1200
state:
  dir: touchdown-state
  snapshot_interval_s: 30
output:
  dir: mission
monitor:
  bind: 127.0.0.1                  # http://127.0.0.1:8080/ while the mission flies
  port: 8080
  token: demo-token                # operator actions: Authorization: Bearer demo-token
  max_commands_per_s: 1
pipeline:
  poses: window                    # the daemon's own stamps, as on the vehicle (truth: the simulator's exact poses)
  detect_every: 5
planner:
  leg_spacing_m: 80
  cruise_speed_mps: 8
  spiral_speed_mps: 4
  spiral_radius_m: 40
  spiral_turns: 1
  spiral_points_per_turn: 12
  hover_height_m: 25
  # The demo's own stamps do not yet resolve a site from the hover (issue 21:
  # the batches from the low, slow frames are tilted 2-5 deg against the map
  # and the batch alignment refuses them), so approval alone starts the
  # descent here and the log names the unresolved site. A vehicle keeps the
  # default, true (config/flight.yaml).
  require_resolved: false
  descent_speed_mps: 1.5
  final_descent_speed_mps: 0.5
link:
  protocol: touchdown              # mavlink: the same mission through MAVLink 2 to a simulated PX4 (config/sim-mavlink.yaml)
  device: ""                       # the sim's pty (created in state.dir)
