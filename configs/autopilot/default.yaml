# The autopilot's navigation stack: cuv_hil.autopilot.params.NavigationParams.
# Every number: unit, source (paper section / Table 2 / eq. N, or *assumed*: reason).
# The autopilot keeps its own copy of the vehicle facts it needs (thruster fit, lever arms,
# buoyancy): a real autopilot does not read the simulator's files.

ekf:                                   # §3; state x = [psi, psi_dot, x, y, u, u_dot] (rad, rad/s, m, m, m/s, m/s^2)
  initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]        # x̂₀; §3 ("[0, 0, 0, 0, 0, .5]")
  initial_covariance_diag: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # P₀ = I; §3
  process_noise_diag: [1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-5]  # Q, eq. (28), per prediction step
  process_noise_period_s: 0.004        # s; *assumed*: eq. (25)'s Δt is "the sampling period of the sensors": the
                                       # filter predicts at the IMU's 250 Hz, so eq. (28)'s Q is taken per 4 ms step
  channels:                            # R, eq. (27), one diagonal entry per channel (sequential scalar updates)
    heading:        {sigma: 0.0489, gate_chi2: 25.0, reset_after_rejections: 50}   # rad; eq. (27) (3DM-GX1 2.8 deg)
    yaw_rate:       {sigma: 0.0401, gate_chi2: 25.0, reset_after_rejections: 50}   # rad/s; eq. (27) (2.3 deg/s)
    surge_velocity: {sigma: 1.0,    gate_chi2: 25.0, reset_after_rejections: 10}   # m/s; eq. (27) ("1 m/s")
    surge_accel:    {sigma: 0.1,    gate_chi2: 25.0, reset_after_rejections: 50}   # m/s^2; eq. (27)
    position:       {sigma: 1.5,    gate_chi2: 25.0, reset_after_rejections: 5}    # m, floor under a fix's own sigma;
                                       # *assumed*: consumer GNSS. Gates: *assumed*: 5 sigma (chi2 25) -- one false
                                       # rejection in ~1.7e6 scalar updates (~2 h at 250 Hz); resets: *assumed*:
                                       # ~0.2 s of IMU, 1 s of DVL or GPS in a row that disagree re-initialise
  health:
    max_sigma: [0.5, 0.5, 50.0, 50.0, 2.0, 1.0]  # rad, rad/s, m, m, m/s, m/s^2; *assumed*: beyond these the estimate
                                       # is no use for guidance (50 m: the width of a harbour berth)
    max_trace: 5000.0                  # mixed units; *assumed*: twice the two 50 m position variances
    imu_timeout_s: 0.1                 # s; *assumed*: 25 missed IMU samples at 250 Hz

depth_filter:                          # heave channel, apart from the EKF (the paper leaves heave out, §4)
  depth_sigma_m: 0.01                  # m; *assumed*: 0.5 hPa pressure noise is ~5 mm of sea water, doubled for flow
  accel_noise_mps2: 0.2                # m/s^2 per sqrt(Hz); *assumed*: heave accelerations of ~0.2 m/s^2 (the
                                       # vertical thrusters give at most ~0.8 m/s^2 on ~200 kg)
  initial_rate_sigma_mps: 0.5          # m/s; *assumed*: the vehicle's top speed
  gate_chi2: 25.0                      # *assumed*: 5 sigma, as the EKF's channels
  reset_after_rejections: 25           # *assumed*: 0.5 s at the pressure sensor's 50 Hz
  timeout_s: 1.0                       # s; *assumed*: 50 missed readings at 50 Hz

guidance:                              # §4.3: waypoint line-of-sight (Healey and Lienard 1993)
  acceptance_radius_m: 1.0             # m; *assumed*: about the vehicle's length (1 m box)
  hold_radius_m: 0.5                   # m; *assumed*: at the last point the line of sight is re-aimed only outside
  hold_release_radius_m: 1.5           # m;   this ring, so heading noise near the target cannot spin the vehicle
  ellipse:                             # Fig. 5; *assumed* sizes (the paper gives none): a lap of ~41 m in 120 s is
    centre_north_m: 0.0                # m      ~0.35 m/s, 70 % of the 0.5 m/s cruise, so the vehicle can catch up
    centre_east_m: 0.0                 # m      with the moving target after starting at the centre
    semi_axis_north_m: 8.0             # m
    semi_axis_east_m: 5.0              # m
    period_s: 120.0                    # s per lap
    laps: 5                            # Fig. 5: "follow an ellipse five times"

control:                               # §4.3: PI on the position error -> surge, P on the yaw error -> yaw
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
  net_buoyancy_n: 5.0                  # N, B - W; *assumed*: "slightly positive buoyancy" (§1), a few newtons
                                       # (the same assumption the vehicle config states; measured on a real vehicle)
  surface_vertical_thrust_n: -10.0     # N per vertical thruster (negative = up); *assumed*: ~4x the buoyancy in
                                       # total, a brisk ascent; 0 would leave it to the buoyancy alone

allocation:                            # eq. (29): [X, N] = C [F_HL, F_HR], C = [[1, 1], [l_L, -l_R]]
  lever_left_m: 0.4                    # m, l_L; Table 2
  lever_right_m: 0.4                   # m, l_R; Table 2
  fit:                                 # §2.8: tau = sign(D)·max(0, 0.446·|D| - 2.05) N (PAPER_NOTES)
    slope_n_per_pct: 0.446             # N/%; §2.8
    offset_n: 2.05                     # N; §2.8 (dead band below |D| = 4.6 %)
    max_duty_pct: 100.0                # %; full thrust 42.55 N
    min_thrust_n: 0.05                 # N; *assumed*: demands below this map to duty 0, not to the 4.6 % edge, so
                                       # noise around zero does not toggle the thruster across its dead band
  pwm:                                 # DESIGN: 1100...1900 us <-> -100...+100 % duty, 1500 neutral
    neutral_us: 1500.0                 # us
    full_scale_us: 400.0               # us from neutral at 100 %
    reversed: [false, false, false, false, false, false]  # HL HR VFL VFR VBL VBR; *assumed*: as mounted
