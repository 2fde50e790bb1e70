# A short leg with a surfacing point: the quick mission the tests and the campaign benchmark fly.
name: short_leg
description: 6 m north at 1 m depth, then up to the surface for a GPS fix
duration_s: 30.0             # s
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
  - {north_m: 6.0, east_m: 0.0, depth_m: 0.0, hold_s: 5.0}   # surfacing point
criteria:
  all_reached_by_s: 25.0     # s
  max_cross_track_m: 1.5     # m
  max_final_error_m: 2.0     # m
  no_failsafe: true
