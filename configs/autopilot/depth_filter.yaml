# heave channel, apart from the EKF (the paper leaves heave out, §4)
# cuv_hil.autopilot.params.DepthFilterParams. Every number: unit, source (paper / *assumed*: reason).

depth_sigma_m: 0.01                  # m; *assumed*: 0.5 hPa pressure noise is ~5 mm of sea water, doubled for flow
accel_noise_mps2: 0.2                # m/s^2 per sqrt(Hz); *assumed*: heave accelerations of ~0.2 m/s^2 (the
                                     # vertical thrusters give at most ~0.8 m/s^2 on ~200 kg)
initial_rate_sigma_mps: 0.5          # m/s; *assumed*: the vehicle's top speed
gate_chi2: 25.0                      # *assumed*: 5 sigma, as the EKF's channels
reset_after_rejections: 25           # *assumed*: 0.5 s at the pressure sensor's 50 Hz
timeout_s: 1.0                       # s; *assumed*: 50 missed readings at 50 Hz
