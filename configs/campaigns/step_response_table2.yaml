# Open-loop Monte Carlo of the surge step response (full thrust from rest) over Table 2's
# surge coefficients +-20 %, on the batched plant (no autopilot): 20 parameter draws x 20 seeds
# (each seed its own Gauss-Markov current realisation).
name: step_response_table2
kind: open_loop
seed: 0
seeds: {start: 1, count: 20}
draws: 20
open_loop: {duty_pct: 100.0, duration_s: 15.0, depth_m: 5.0}
perturbations:
  - {kind: scale, field: vehicle.hydrodynamics.surge.mass_kg, spread_pct: 20}
  - {kind: scale, field: vehicle.hydrodynamics.surge.drag_linear_kg_s, spread_pct: 20}
  - {kind: scale, field: vehicle.hydrodynamics.surge.drag_quadratic_kg_m, spread_pct: 20}
  - {kind: current, speed_mps: [0.0], sigma_mps: 0.02}   # *assumed*: small current variation so seeds differ
