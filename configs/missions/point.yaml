# Fig. 6/7: from the origin to (-30, -30), zero initial yaw (PAPER_NOTES), at the surface: the paper's
# runs are 2-D, and there GPS bounds the position error (1 m deep, dead reckoning drifts ~4.7 m over the 42 m).
name: point
description: the Fig. 6/7 point, (-30, -30) from the origin
duration_s: 120.0            # s; *assumed*: 42 m at the 0.5 m/s cruise after a half turn (reached at 87 s), margin
seed: 1
waypoints:
  - {north_m: -30.0, east_m: -30.0, depth_m: 0.0}
criteria:
  all_reached_by_s: 110.0    # s
  max_cross_track_m: 5.0     # m; the vehicle turns round on the spot first (zero yaw, target behind)
  max_final_error_m: 2.0     # m
  no_failsafe: true
