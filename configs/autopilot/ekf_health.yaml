# When the EKF reports itself unhealthy. cuv_hil.autopilot.params.EkfHealthParams.

max_sigma: [0.5, 0.5, 50.0, 50.0, 2.0, 1.0]  # rad, rad/s, m, m, m/s, m/s^2; *assumed*: beyond these the estimate
                                   # is no use for guidance (50 m: the width of a harbour berth)
max_trace: 5000.0                  # mixed units; *assumed*: twice the two 50 m position variances
imu_timeout_s: 0.1                 # s; *assumed*: 25 missed IMU samples at 250 Hz
