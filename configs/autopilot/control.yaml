# §4.3: PI on the position error -> surge, P on the yaw error -> yaw
# cuv_hil.autopilot.params.ControlParams. Every number: unit, source (paper / *assumed*: reason).

surge:                               # error: distance to the target projected on the heading (m) -> X (N)
  kp: 20.0                           # N/m; *assumed*: full thrust beyond ~4 m; with 150.3 kg and X_u = 60 kg/s
                                     # (Table 2) the closed loop has w_n = 0.36 rad/s, damping ratio 0.55
  ki: 0.5                            # N/(m·s); *assumed*: integral time 40 s, slow beside w_n
  kd: 0.0                            # N/(m/s); §4.3 (PI)
  integral_limit: 20.0               # N; *assumed*: a quarter of the full surge force
  output_limit: 85.1                 # N; two thrusters of 42.55 N (§2.8 fit at 100 %)
yaw:                                 # error: wrapped psi_d - psi (rad) -> N (N·m)
  kp: 30.0                           # N·m/rad; *assumed*: with I_z - N_r_dot = 98.04 and N_r = 40.2 (Table 2):
                                     # w_n = 0.55 rad/s, damping ratio 0.37 before the quadratic drag
  ki: 0.0                            # §4.3 (P)
  kd: 0.0                            # §4.3 (P)
  integral_limit: 0.0
  output_limit: 34.04                # N·m; 2 · 42.55 N · 0.4 m (PAPER_NOTES)
depth:                               # error: target depth - depth (m) -> heave force Z (N, positive down)
  kp: 60.0                           # N/m; *assumed*: ~200 kg heave mass and Z_w ~100 kg/s (a vehicle like ours)
                                     # give w_n = 0.55 rad/s, damping ratio 0.45
  ki: 5.0                            # N/(m·s); *assumed*: Routh margin Z_w·kp / (m·ki) = 6
  kd: 0.0                            # PI (the brief); the estimated depth rate is logged, not fed back
  integral_limit: 20.0               # N; *assumed*: four times the buoyancy the feed-forward should cancel
  output_limit: 170.2                # N; four vertical thrusters of 42.55 N
speed_limit:                         # a commanded speed limit (DO_CHANGE_SPEED) caps |X| at D(limit) + kp·(limit - u)
  kp_n_per_mps: 10.0                 # N/(m/s); *assumed*: small, the EKF's u follows a 1 m/s-sigma DVL (eq. 27):
                                     # its ~0.3 m/s of error moves the cap 3 N, the speed ~0.02 m/s
  drag_linear_kg_s: 60.0             # kg/s, X_u; Table 2 (the autopilot's own copy, as vehicle/canterbury.yaml)
  drag_quadratic_kg_m: 173.4         # kg/m, X_u|u|; Table 2 (with erratum 1)
net_buoyancy_n: 5.0                  # N, B - W; *assumed*: "slightly positive buoyancy" (§1), a few newtons
                                     # (the same assumption the vehicle config states; measured on a real vehicle)
surface_vertical_thrust_n: -10.0     # N per vertical thruster (negative = up); *assumed*: ~4x the buoyancy in
                                     # total, a brisk ascent; 0 would leave it to the buoyancy alone
