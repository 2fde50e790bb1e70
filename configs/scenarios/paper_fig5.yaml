# Fig. 5: the ellipse of autopilot/guidance.yaml followed five times from its centre, at 2 m depth, the paper's noise.
# cuv_hil.system.RunConfig; `cuv-hil paper fig5` runs it with autopilot.estimator ekf and raw
# (docs/navigation.md, "Without EKF"). Every number: unit and source.
seed: 1                        # the experiments override it per run
duration_s: 605.0              # s; five 120 s laps (guidance.yaml) and 5 s of holding at the end
dynamics: decoupled            # the paper's model (sec. 2.8)
vehicle: ../vehicle/canterbury.yaml
environment: ../environment/still_water.yaml   # the paper's runs have no current
sensors: ../sensors/default.yaml               # the paper's sensor noise (sec. 3, eq. 27)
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
