# Fault scenario: the DVL is silent for 8 s mid-leg. The paper's EKF (§3) then has only the
# accelerometer for surge: its position error grows fast (PAPER_NOTES, Fig. 4b), the vehicle
# stops short of where it thinks it is, and the mission is expected to fail its criteria.
name: dvl_dropout
description: DVL silent from 5 s to 13 s on a 6 m leg
duration_s: 30.0
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
events:
  - {at_s: 5.0, kind: dvl_dropout, duration_s: 8.0}
criteria:
  all_reached_by_s: 28.0
  max_cross_track_m: 1.5
  max_final_error_m: 2.0
  no_failsafe: true
  expect: fail
