# Fault scenario: the left horizontal thruster (HL) dies mid-leg. With HR alone the vehicle can
# only turn to port while it pushes: it cannot follow the leg, so the mission is expected to fail.
name: thruster_loss
description: HL fails at 5 s on a 6 m leg
duration_s: 30.0
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
events:
  - {at_s: 5.0, kind: thruster_fail, thruster: HL}
criteria:
  all_reached_by_s: 25.0
  max_cross_track_m: 1.5
  max_final_error_m: 2.0
  no_failsafe: true
  expect: fail
