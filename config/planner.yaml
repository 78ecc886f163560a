# Planner and vehicle-link sections (README "Planner and link config").
# Every value here is the default; `touchdown planner --config` and touchdownd read them.
planner:
  leg_spacing_m: 80            # box-search leg increment (about the camera footprint width)
  cruise_speed_mps: 8          # box search
  spiral_speed_mps: 4          # descending spiral
  spiral_radius_m: 60          # first turn's radius around the candidate
  spiral_turns: 2
  spiral_points_per_turn: 12
  hover_height_m: 25           # hover point above the candidate's ground (hold for approval)
  slow_descent_agl_m: 5        # constant-speed descent to here, then slower to the ground
  descent_speed_mps: 1.0
  final_descent_speed_mps: 0.3
  landing_overshoot_m: 1.5     # the final descent aims this far below the map's ground, on to contact
  contact_band_m: 1.0          # landed: the descent stalled no higher than this above the map's ground ...
  contact_settle_s: 2.0        # ... for this long (under 5 cm lost)
  yaw_rate_rps: 0.35
  max_candidate_distance_m: 400
  reject_score_factor: 1.5     # vision rejects a site whose score worsens past this x its score when chosen
  waypoint_reached_m: 4
  state_hold_timeout_s: 0.5    # no STATE for this long: HOLD
  state_abort_timeout_s: 15    # ... for this long: ABORT
  step_hz: 10                  # planner steps = WAYPOINT packets per second
  max_plausible_speed_mps: 60  # a STATE implying a faster move is a GPS jump: rejected ...
  jump_accept_count: 10        # ... unless this many consecutive fixes agree on the new position
  # ground_height_m: 0         # WGS84 ground under the enable point (default: --candidate's, else 0)
  # Safety envelope, checked for every packet.
  geofence_radius_m: 1500      # around the enable point
  min_agl_m: 10                # except when descending to land
  max_agl_m: 500
  max_speed_mps: 12
  max_vertical_speed_mps: 3
  max_yaw_rate_rps: 1.0
link:
  device: /dev/ttyS1           # RS-232 to the flight computer (--serial overrides)
  baud: 115200                 # 8N1, no flow control
  reopen_interval_s: 0.5       # retry period while the device is gone
  write_timeout_s: 0.5
  heartbeat_hz: 1
