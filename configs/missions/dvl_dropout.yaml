# Fault scenario: the DVL is silent for 8 s mid-leg. The EKF dead-reckons on the IMU (its surge
# state and the accelerometer) through the gap: the leg is still flown within the criteria.
name: dvl_dropout
description: DVL silent from 10 s to 18 s on a 6 m leg
duration_s: 60.0
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
events:
  - {at_s: 10.0, kind: dvl_dropout, duration_s: 8.0}
criteria:
  all_reached_by_s: 55.0
  max_cross_track_m: 1.5
  max_final_error_m: 2.0
  no_failsafe: true
  expect: pass
