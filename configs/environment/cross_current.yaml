# A steady 0.1 m/s current from the west (setting east), no gusts: cuv_hil.plant.params.EnvironmentParams.
# For the ellipse-with-current experiment of docs/paper.md (the brief's 0.1 m/s cross current).
current:
  mean_ned_mps: [0.0, 0.1, 0.0]     # m/s NED; *assumed*: 0.1 m/s, a fifth of the cruise speed, across the
                                    # ellipse's long (north) axis
  sigma_ned_mps: [0.0, 0.0, 0.0]    # m/s; steady, so the error is the controller's alone
  time_constant_s: 60.0             # s; unused with zero sigma
