# No current: cuv_hil.plant.params.EnvironmentParams (the paper's runs, §3-4).
current:
  mean_ned_mps: [0.0, 0.0, 0.0]   # m/s NED; the paper models no current
  sigma_ned_mps: [0.0, 0.0, 0.0]  # m/s
  time_constant_s: 60.0           # s; unused with zero sigma, kept at the harbour value
