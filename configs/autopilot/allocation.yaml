# eq. (29): [X, N] = C [F_HL, F_HR], C = [[1, 1], [l_L, -l_R]]
# cuv_hil.autopilot.params.AllocationParams. Every number: unit, source (paper / *assumed*: reason).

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
