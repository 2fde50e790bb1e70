# The Canterbury hover-capable underwater vehicle: cuv_hil.plant.params.VehicleParams.
# Every number: unit, source (paper Table 2 / eq. N / PAPER_NOTES, or *assumed*: reason).
# Drag coefficients and inertia sums are positive magnitudes (PAPER_NOTES, Table 2):
# the surge drag force is -(60·u_r + 173.4·|u_r|·u_r) N.

name: canterbury
gravity_mps2: 9.81            # m/s^2; *assumed*: standard gravity rounded (the sensors use the same value)

rigid_body:
  mass_kg: 110.0              # kg; *assumed*: leaves X_u̇ = -40.3 kg (27 % of m) of Table 2's 150.3 kg as surge
                              # added mass, the usual 20-40 % of a box-shaped ROV moving forward
  inertia_kgm2: [8.2, 11.5, 15.0]  # kg·m^2 (I_xx, I_yy, I_zz); *assumed*: a uniform 1.0 x 0.8 x 0.5 m box of 110 kg
  ixz_kgm2: 0.0               # kg·m^2; *assumed*: x-z symmetry with the CG at the origin (§2.3) and no data
  net_buoyancy_n: 5.0         # N, B - W; *assumed*: "slightly positive buoyancy" (§1, PAPER_NOTES), a few newtons:
                              # with the thrusters off the vehicle rises at ~0.05 m/s
  centre_of_buoyancy_m: [0.0, 0.0, -0.04]  # m, body FRD; *assumed*: 4 cm above the CG, vertically aligned (§2.8),
                              # a righting moment of ~43 N·m/rad ("stable in roll and pitch", §2.8)

hydrodynamics:                # the diagonals of eq. (18) and (19)
  surge:
    mass_kg: 150.3            # kg, m - X_u̇; Table 2
    drag_linear_kg_s: 60.0    # kg/s, X_u; Table 2
    drag_quadratic_kg_m: 173.4  # kg/m, X_u|u|; Table 2 (with erratum 1: X_u|u|·|u|·u)
  sway:
    mass_kg: 180.0            # kg, m - Y_v̇; *assumed*: a larger side area gives more added mass than surge
    drag_linear_kg_s: 90.0    # kg/s, Y_v; *assumed*: 1.5 x X_u for the side area
    drag_quadratic_kg_m: 260.0  # kg/m, Y_v|v|; *assumed*: 1.5 x X_u|u|
  heave:
    mass_kg: 200.0            # kg, m - Z_ẇ; *assumed*: the flat top and bottom of a hover vehicle carry the most added mass
    drag_linear_kg_s: 100.0   # kg/s, Z_w; *assumed*: ~1.7 x X_u (largest projected area)
    drag_quadratic_kg_m: 350.0  # kg/m, Z_w|w|; *assumed*: ~2 x X_u|u|
  roll:
    inertia_kgm2: 40.0        # kg·m^2, I_xx - K_ṗ; *assumed*: in proportion to Table 2's yaw sum
    drag_linear_nms: 30.0     # N·m·s/rad, K_p; *assumed*
    drag_quadratic_nms2: 40.0 # N·m·s^2/rad^2, K_p|p|; *assumed*
  pitch:
    inertia_kgm2: 50.0        # kg·m^2, I_yy - M_q̇; *assumed*: in proportion to Table 2's yaw sum
    drag_linear_nms: 35.0     # N·m·s/rad, M_q; *assumed*
    drag_quadratic_nms2: 50.0 # N·m·s^2/rad^2, M_q|q|; *assumed*
  yaw:
    inertia_kgm2: 98.04       # kg·m^2/rad, I_z - N_ṙ; Table 2 (leaves N_ṙ = -83 kg·m^2 with the box I_zz above:
                              # Table 2 was borrowed from a larger vehicle, Smallwood & Whitcomb 2004)
    drag_linear_nms: 40.2     # kg·m^2/(rad·s), N_r; Table 2
    drag_quadratic_nms2: 187.1  # kg·m^2/rad^2, N_r|r|; Table 2 (with erratum 1)

# The general model of §2.2-2.7 only (cuv-hil model compare measures what they change).
# *assumed* throughout: the paper gives none of these; §2.8 (after Alessandri et al. 1998)
# says the off-diagonal terms are "much smaller than their diagonal counterparts", so each
# is ~2-5 % of the smaller diagonal entry it couples, with the signs of eq. (7)/(13).
sixdof:
  coriolis: true              # C_RB(ν)ν + C_A(ν_r)ν_r, eq. (8)-(11)
  off_diagonal: true          # the couplings below (and rigid_body.ixz_kgm2)
  added_mass:                 # SNAME derivatives (M_A = -[...], eq. 7)
    x_wdot_kg: -3.0           # kg
    x_qdot_kgm: -2.0          # kg·m
    y_pdot_kgm: -2.0          # kg·m
    y_rdot_kgm: 3.0           # kg·m
    z_qdot_kgm: -4.0          # kg·m
    k_rdot_kgm2: -1.0         # kg·m^2
  drag:                       # entries of D_lin as they act (force_i = -D_ij·ν_r,j), eq. (13)
    x_w_kg_s: 3.0             # kg/s
    x_q_kgm_s: 1.0            # kg·m/s
    y_p_kgm_s: 2.0            # kg·m/s
    y_r_kgm_s: 4.0            # kg·m/s
    z_u_kg_s: 3.0             # kg/s
    z_q_kgm_s: 4.0            # kg·m/s
    k_v_kgm_s: 2.0            # kg·m/s
    k_r_kgm2_s: 1.0           # kg·m^2/s
    m_u_kgm_s: 1.0            # kg·m/s
    m_w_kgm_s: 4.0            # kg·m/s
    n_v_kgm_s: 4.0            # kg·m/s
    n_p_kgm2_s: 1.0           # kg·m^2/s

thrusters:
  fit:                        # §2.8: τ = 0.446·D - 2.05 N, read as sign(D)·max(0, 0.446·|D| - 2.05) (PAPER_NOTES)
    slope_n_per_pct: 0.446    # N/%; §2.8
    offset_n: 2.05            # N; §2.8 (no thrust below |D| = 4.6 %)
    max_duty_pct: 100.0       # %; duty saturates at ±100 % (42.55 N)
  time_constant_s: 0.1        # s, first-order thrust lag; *assumed*: small brushless thrusters spin up in ~0.1 s
  # Positions in body FRD from the CG [m]; direction = where positive thrust pushes the vehicle.
  # HL on the port side (y < 0) pushing forward gives N = -y·τ = +0.4·τ: bow to starboard,
  # positive r (FRD z down), which is eq. (21)'s N = τ_HL·l_L - τ_HR·l_R.
  # Positive vertical thrust pushes down (+z, NED/FRD), eq. (21)'s F_w = sum of the four.
  layout:
    - {name: HL,  position_m: [-0.25, -0.4, 0.0], direction: [1.0, 0.0, 0.0]}   # y = -l_L (Table 2); x *assumed* aft,
    - {name: HR,  position_m: [-0.25, 0.4, 0.0], direction: [1.0, 0.0, 0.0]}    # z = 0 *assumed* (eq. 21 has no pitch moment)
    - {name: VFL, position_m: [0.3, -0.25, 0.0], direction: [0.0, 0.0, 1.0]}    # corners (PAPER_NOTES); *assumed*: the
    - {name: VFR, position_m: [0.3, 0.25, 0.0], direction: [0.0, 0.0, 1.0]}     # box of rigid_body, 5-10 cm in from
    - {name: VBL, position_m: [-0.3, -0.25, 0.0], direction: [0.0, 0.0, 1.0]}   # its edges
    - {name: VBR, position_m: [-0.3, 0.25, 0.0], direction: [0.0, 0.0, 1.0]}

integrator:
  dt_s: 0.001                 # s; fixed RK4 step (the issue's 1 ms default)
