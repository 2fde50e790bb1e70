# `cuv-hil demo`: the shipped run config (default.yaml) with these changes, applied with
# cuv_hil.config.with_overrides (dotted names, validated like every config).
# The demo mission: a 10 m square flown in AUTO by the EKF, LOS guidance and PI/P control,
# at the surface like the paper's 2-D runs (GPS bounds the estimate: docs/missions.md).
duration_s: 150.0                       # s simulated; *assumed*: 40 m of legs at ~0.5 m/s plus turns
autopilot.initial_mode: DISARMED
autopilot.mode_schedule:
  - {at_s: 0.1, mode: AUTO}             # s; into AUTO once the first sensor ticks are in (as paper_fig7.yaml)
autopilot.manual.profile: []            # no open-loop profile
autopilot.reference:
  kind: waypoints
  waypoints:                            # m, NED about the origin (Lyttelton Harbour)
    - {north_m: 10.0, east_m: 0.0, depth_m: 0.0}
    - {north_m: 10.0, east_m: 10.0, depth_m: 0.0}
    - {north_m: 0.0, east_m: 10.0, depth_m: 0.0}
    - {north_m: 0.0, east_m: 0.0, depth_m: 0.0}
