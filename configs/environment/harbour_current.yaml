# A tidal current in a port, where the vehicle cleans sea chests: cuv_hil.plant.params.EnvironmentParams.
current:
  mean_ned_mps: [0.15, 0.05, 0.0]   # m/s NED; *assumed*: a weak tidal stream (0.16 m/s, a third of the cruise speed)
  sigma_ned_mps: [0.03, 0.03, 0.005] # m/s; *assumed*: gusts of ~20 % of the mean horizontally, little vertical flow
  time_constant_s: 30.0              # s; *assumed*: eddies shed by the hull and the quay last tens of seconds
