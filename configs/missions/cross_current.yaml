# Fault scenario: a 0.1 m/s cross current sets in at 5 s on the short leg, 1 m deep (no GPS).
# The paper's EKF has no sway state (eq. 25: position from surge along the heading), so the set
# to the east is not in the estimate: the vehicle flies to where it believes the point is and ends
# ~3 m east of it. Expected to fail its criteria (measured: cross-track 2.6 m, final error 3.3 m).
name: cross_current
description: 0.1 m/s current towards the east from 5 s on a 6 m leg
duration_s: 30.0
seed: 1
config:                                         # the run's water must have a current for the model's terms
  environment.current.sigma_ned_mps: [0.005, 0.005, 0.0]   # m/s; *assumed*: a small harbour variation
events:
  - {at_s: 5.0, kind: current, mean_ned_mps: [0.0, 0.1, 0.0]}   # m/s; *assumed*: a gentle tidal set
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
criteria:
  all_reached_by_s: 28.0
  max_cross_track_m: 1.5
  max_final_error_m: 2.0
  no_failsafe: true
  expect: fail
