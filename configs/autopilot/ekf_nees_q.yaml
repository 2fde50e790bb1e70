# The EKF of §3 with the Q tuned for consistency on the consistency study's run (docs/paper.md, "Filter
# consistency"); x̂₀, P₀, R and the gates as ekf_paper.yaml. cuv_hil.autopilot.params.EkfParams.
# Measured (50 seeds × 30 s, start drawn from P₀): mean ANEES 5.11 against the 95 % band [5.08, 7.00] --
# inside on average, on its lower edge, inside for 52 % of the samples (eq. (28)'s Q: 2.94, tuned_q: 4.33).
#
# How: cuv_hil.analysis.paper.q_search (the candidates as run, with their numbers in docs/paper.md).
# eq. (28)'s Q scaled as a whole never gets into the 95 % band (too cautious at ×1, ×0.01 still low,
# below that u̇ cannot follow the start of Fig. 3's profile and the filter is over-confident).
# ekf_tuned_q.yaml's Q is consistent in x, y and u, and too cautious in ψ and ψ̇ (eᵢ²/Pᵢᵢ ≈ 0.5: a
# random-walk Q on a heading that does not move settles at half the error it claims) and in u̇ (≈ 0.5,
# the same for every Q that still follows the start of Fig. 3's profile: left so; it is 1/(2 - K), what
# any random-walk filter reads on a truth that does not move -- docs/paper.md "Why u̇ reads 0.5"). So this is ekf_tuned_q.yaml with ψ and ψ̇ lowered until the
# filter's memory outlasts the 30 s run (Q·n ≪ R/n for n = 7500 steps: Q_ψ ≪ 4e-11 rad²).
#
# *assumed* and NOT for flying: it is consistent on a straight, open-loop run in still water, in
# which the heading never moves; with Q_ψ̇ = 1e-14 the filter all but refuses to believe in a turn.
# The closed-loop runs (Fig. 5, 6/7) use eq. (28)'s Q or ekf_tuned_q.yaml.

initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]        # x̂₀; §3
initial_covariance_diag: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # P₀ = I; §3
process_noise_diag: [1.0e-12, 1.0e-14, 1.0e-6, 1.0e-6, 1.0e-7, 1.0e-4]  # rad², (rad/s)², m², m², (m/s)², (m/s²)²
                                     # per step; *assumed*, see above (ψ, ψ̇ from q_search; the rest ekf_tuned_q.yaml)
process_noise_period_s: 0.004        # s; the IMU's 250 Hz step, as ekf_paper.yaml
channels: ekf_channels.yaml
health: ekf_health.yaml
