# touchdownd --config config/sim-mavlink.yaml   (DEMO_CONFIG=config/sim-mavlink.yaml make demo)
# make demo's mission through MAVLink 2 (issue 24): the flight-computer
# simulator behaves as a PX4 in offboard mode on the pseudo-terminal, and the
# daemon's VehicleAdapter streams position setpoints to it, engages OFFBOARD,
# lands with MAV_CMD_NAV_LAND. The operator's approval is the monitor's action
# (sim.auto_approve_s injects it there): MAVLink carries no OPERATOR. This file
# differs from config/sim.yaml in link.protocol, link.mavlink and
# pipeline.poses: truth. The daemon's own stamps (poses: window) do not yet
# map this flight well enough to certify a site: the offboard flight (a
# setpoint carrot along each leg, PX4's yaw) breaks them down where the seed
# flight computer's does not (README, issue 21). Set poses: window to see it.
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
  poses: truth                     # the simulator's exact poses (window: the daemon's own stamps, see above)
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
  protocol: mavlink
  device: ""                       # unused with mavlink
  mavlink:
    url: ""                        # the sim's pty (serial://STATE/sim-vision); on the vehicle e.g. udpin://0.0.0.0:14540
    autopilot: px4                 # px4 (OFFBOARD) or ardupilot (GUIDED)
    setpoint_hz: 10
