# The short leg over seeds, with Table 2's surge and yaw coefficients +-20 % (uniform, one draw
# per run cell) and a steady current of two strengths: does the mission still pass?
name: short_leg_table2
kind: closed_loop
mission: ../missions/short_leg.yaml
seed: 0                       # the perturbation draws' seed
seeds: {start: 1, count: 4}   # the runs' seeds (sensor noise, current variation)
draws: 2                      # parameter draws per grid cell
perturbations:
  - {kind: scale, field: vehicle.hydrodynamics.surge.mass_kg, spread_pct: 20}          # Table 2 +-20 %
  - {kind: scale, field: vehicle.hydrodynamics.surge.drag_linear_kg_s, spread_pct: 20}
  - {kind: scale, field: vehicle.hydrodynamics.yaw.inertia_kgm2, spread_pct: 20}
  - {kind: current, speed_mps: [0.0, 0.05], direction_deg: [90.0], sigma_mps: 0.01}    # *assumed*: a gentle harbour current
