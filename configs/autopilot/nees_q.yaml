# The navigation stack with the EKF's Q found consistent by the NEES study (ekf_nees_q.yaml: read its
# warning, it is not a Q to fly with); everything else as default.yaml. cuv_hil.autopilot.params.NavigationParams.
# Use it as a run config's `navigation: autopilot/nees_q.yaml`.

ekf: ekf_nees_q.yaml
depth_filter: depth_filter.yaml
guidance: guidance.yaml
control: control.yaml
allocation: allocation.yaml
