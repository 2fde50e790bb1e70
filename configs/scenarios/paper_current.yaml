# The ellipse of Fig. 5 in a steady 0.1 m/s cross current, noise-free sensors (control, not estimation).
# cuv_hil.system.RunConfig; `cuv-hil paper current` runs it with the surge PI as configured and with ki = 0.
# Every number: unit and source.
seed: 1                        # the experiments override it per run
duration_s: 245.0              # s; two 120 s laps (lap 2 is judged) and 5 s of holding
dynamics: decoupled            # the paper's model (sec. 2.8)
vehicle: ../vehicle/canterbury.yaml
environment: ../environment/cross_current.yaml   # 0.1 m/s east, steady
sensors: ../sensors/perfect.yaml                 # noise-free: the integral action, not the filter, is judged
bridge:
  tick_hz: 250.0               # Hz; PX4 HIL_SENSOR cadence
autopilot:
  estimator: ekf               # ekf (eq. 25-28) or raw (without EKF)
  mode_schedule:
    - {at_s: 0.1, mode: AUTO}  # s; *assumed*: arm into AUTO once the first sensor ticks are in
  reference: {kind: ellipse, start_s: 0.0, depth_m: 2.0}  # Fig. 5; 2 m: submerged (no GPS)
  navigation: ../autopilot/default.yaml
  decoder: paper_decoder.yaml
  manual:
    max_thrust_n: 42.55        # N; sec. 2.8 full thrust (unused: no MANUAL here)
    manual_control_timeout_s: 0.5  # s; *assumed*, as configs/default.yaml
