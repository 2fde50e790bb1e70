# The EKF of §3 with Q tuned; x̂₀, P₀, R and the gates as in ekf_paper.yaml. cuv_hil.autopilot.params.EkfParams.
#
# Why: eq. (28)'s Q per 4 ms step makes u a random walk of 0.25 (m/s)²/s, so the 1 m/s DVL
# noise passes almost unfiltered into the speed and the position (σ_u ≈ 0.4 m/s), and heading
# noise passes into the yaw moment. Sized instead from what the vehicle can do in one 4 ms step
# (Table 2 dynamics at full thrust): ψ̇ changes by ≤ 0.35 rad/s² · 4 ms ≈ 1.4e-3 rad/s,
# u̇ by ≤ 0.57 m/s² per 0.1 s thruster lag ≈ 0.02 m/s² per step; ψ, x, y, u follow their
# derivatives through eq. (25) and get only a small floor. *assumed*: variances ~ those steps
# squared, rounded up a decade. Measured (tests/test_navigation.py, the Fig. 6 run): thruster
# demands vary ~10x less than fed raw, against ~1.5x with eq. (28)'s Q.

initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]        # x̂₀; §3
initial_covariance_diag: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # P₀ = I; §3
process_noise_diag: [1.0e-6, 1.0e-5, 1.0e-6, 1.0e-6, 1.0e-7, 1.0e-4]  # rad², (rad/s)², m², m², (m/s)², (m/s²)²
                                     # per step; *assumed*, see above
process_noise_period_s: 0.004        # s; the IMU's 250 Hz step, as ekf_paper.yaml
channels: ekf_channels.yaml
health: ekf_health.yaml
