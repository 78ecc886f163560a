# touchdownd --config config/replay.yaml --camera replay:SEQDIR
# A recorded sequence (DESIGN §4 layout) through the whole pipeline. Every key
# is documented in README "touchdownd config"; absent keys take the defaults
# shown here.
mode: replay
camera: replay:demo-out/sequence   # replay:SEQDIR (override with --camera)
state:
  dir: touchdown-state             # map snapshots: STATE/map.tdmap, loaded at start when present
  snapshot_interval_s: 30
  on_corrupt: quarantine           # a snapshot that cannot be loaded at start: quarantine (rename, empty map) | refuse
output:
  dir: touchdown-out               # map.tif, map.png, map.tdmap, candidates.json, poses.tum, report.json
pipeline:
  poses: window                    # truth | gpsins | iekf | analytic | window
  detect_every: 5                  # frames between landing-target detector runs (0 = off)
  frame_queue: 8
  stage_queue: 16
  max_waiting_frames: 64           # frames waiting for GPS/INS; older ones dropped beyond this
  frame_gate:                      # before tracking: skip (and count) black, blown-out, uniform frames
    enabled: true
    max_dark_fraction: 0.9
    max_saturated_fraction: 0.5
    min_contrast_grey: 3
  depth:
    frames_per_reference: 40
    reference_stride: 20
    max_rel_sigma: 0.001           # emit only points with sigma_z / z below this
    initial_search_px: 12          # first-frame parallax search off the reference plane [px] (0 = off)
