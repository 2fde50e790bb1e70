# The EKF as in the paper, §3; state x = [psi, psi_dot, x, y, u, u_dot] (rad, rad/s, m, m, m/s, m/s^2)
# cuv_hil.autopilot.params.EkfParams. Every number: unit, source (paper / *assumed*: reason).

initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]        # x̂₀; §3 ("[0, 0, 0, 0, 0, .5]")
initial_covariance_diag: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # P₀ = I; §3
process_noise_diag: [1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-5]  # Q, eq. (28), per prediction step
process_noise_period_s: 0.004        # s; *assumed*: eq. (25)'s Δt is "the sampling period of the sensors": the
                                     # filter predicts at the IMU's 250 Hz, so eq. (28)'s Q is taken per 4 ms step
channels: ekf_channels.yaml           # R, eq. (27), and the gates
health: ekf_health.yaml
