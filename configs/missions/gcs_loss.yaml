# Fault scenario: the ground station falls silent at 5 s. After gcs.gcs_timeout_s (5 s) without
# its heartbeat the autopilot's GCS-loss failsafe (autopilot.gcs_loss_action: surface) leaves AUTO:
# the no-failsafe criterion fails, as expected.
name: gcs_loss
description: GCS link lost at 5 s on a 6 m leg; the failsafe takes over
duration_s: 15.0
seed: 1
waypoints:
  - {north_m: 6.0, east_m: 0.0, depth_m: 1.0}
events:
  - {at_s: 5.0, kind: gcs_loss}
criteria:
  no_failsafe: true
  expect: fail
