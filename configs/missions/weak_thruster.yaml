# Fault scenario: the right horizontal thruster (HR) loses 40 % of its thrust (a fouled propeller)
# at 3 s. The yaw loop trims the asymmetry and the surge PI makes up the rest: expected to pass.
name: weak_thruster
description: HR at 60 % thrust from 3 s on a 6 m leg
duration_s: 30.0
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
events:
  - {at_s: 3.0, kind: thruster_weaken, thruster: HR, thrust_scale: 0.6}
criteria:
  all_reached_by_s: 28.0
  max_cross_track_m: 1.5
  max_final_error_m: 2.0
  no_failsafe: true
  expect: pass
