# The autopilot's navigation stack: cuv_hil.autopilot.params.NavigationParams, as in the paper.
# Every number, in the files named here: unit, source (paper section / Table 2 / eq. N, or
# *assumed*: reason). The autopilot keeps its own copy of the vehicle facts it needs (thruster
# fit, lever arms, buoyancy): a real autopilot does not read the simulator's files.
# tuned_q.yaml is the same with the EKF's process noise tuned.

ekf: ekf_paper.yaml                  # §3: eq. (25)-(28), x̂₀, P₀
depth_filter: depth_filter.yaml      # heave, apart from the EKF
guidance: guidance.yaml              # §4.3: line of sight, acceptance radius, Fig. 5's ellipse
control: control.yaml                # §4.3: PI surge, P yaw; PI depth with buoyancy feed-forward
allocation: allocation.yaml          # eq. (29), §2.8 thruster fit, PWM map
