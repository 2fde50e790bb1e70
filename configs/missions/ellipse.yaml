# Fig. 5's ellipse (configs/autopilot/guidance.yaml: semi-axes 8 m north, 5 m east, centre 0, 0)
# as one lap of 12 waypoints, flown clockwise from the north end, starting at the centre with zero
# yaw as in the paper, at the surface: the paper's runs are 2-D, and there GPS bounds the EKF's position error.
name: ellipse
description: one lap of the Fig. 5 ellipse as waypoints, clockwise from the north end
duration_s: 140.0            # s; *assumed*: ~50 m of path at the 0.5 m/s cruise plus the turns (all reached at 109 s), margin
seed: 1
waypoints:                   # 8 cos(k 30 deg), 5 sin(k 30 deg), k = 0..11, then back to the north end
  - {north_m: 8.000, east_m: 0.000, depth_m: 0.0}
  - {north_m: 6.928, east_m: 2.500, depth_m: 0.0}
  - {north_m: 4.000, east_m: 4.330, depth_m: 0.0}
  - {north_m: 0.000, east_m: 5.000, depth_m: 0.0}
  - {north_m: -4.000, east_m: 4.330, depth_m: 0.0}
  - {north_m: -6.928, east_m: 2.500, depth_m: 0.0}
  - {north_m: -8.000, east_m: 0.000, depth_m: 0.0}
  - {north_m: -6.928, east_m: -2.500, depth_m: 0.0}
  - {north_m: -4.000, east_m: -4.330, depth_m: 0.0}
  - {north_m: 0.000, east_m: -5.000, depth_m: 0.0}
  - {north_m: 4.000, east_m: -4.330, depth_m: 0.0}
  - {north_m: 6.928, east_m: -2.500, depth_m: 0.0}
  - {north_m: 8.000, east_m: 0.000, depth_m: 0.0}
criteria:
  all_reached_by_s: 130.0    # s
  max_cross_track_m: 3.0     # m; *assumed*: the 1 m acceptance radius cuts corners of a 12-gon lap
  max_final_error_m: 2.0     # m
  no_failsafe: true
