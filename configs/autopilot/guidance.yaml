# §4.3: waypoint line-of-sight (Healey and Lienard 1993)
# cuv_hil.autopilot.params.GuidanceParams. Every number: unit, source (paper / *assumed*: reason).

acceptance_radius_m: 1.0             # m; *assumed*: about the vehicle's length (1 m box)
hold_radius_m: 0.5                   # m; *assumed*: at the last point the line of sight is re-aimed only outside
hold_release_radius_m: 1.5           # m;   this ring, so heading noise near the target cannot spin the vehicle
speed_limit_mps: 0.0                 # m/s; 0 = no limit (the surge PI alone sets the speed, ~0.55 m/s at full
                                     # thrust); a DO_CHANGE_SPEED command or mission item sets one, -2 returns here
ellipse:                             # Fig. 5; *assumed* sizes (the paper gives none): a lap of ~41 m in 120 s is
  centre_north_m: 0.0                # m      ~0.35 m/s, 70 % of the 0.5 m/s cruise, so the vehicle can catch up
  centre_east_m: 0.0                 # m      with the moving target after starting at the centre
  semi_axis_north_m: 8.0             # m
  semi_axis_east_m: 5.0              # m
  period_s: 120.0                    # s per lap
  laps: 5                            # Fig. 5: "follow an ellipse five times"
