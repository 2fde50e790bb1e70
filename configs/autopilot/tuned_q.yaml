# The navigation stack with the EKF's process noise tuned for this vehicle (the paper: Q "has to be
# tuned during experiments", §3); everything else as default.yaml. cuv_hil.autopilot.params.NavigationParams.
# Use it as a run config's `navigation: autopilot/tuned_q.yaml`.

ekf: ekf_tuned_q.yaml
depth_filter: depth_filter.yaml
guidance: guidance.yaml
control: control.yaml
allocation: allocation.yaml
