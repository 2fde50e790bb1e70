"""The general model of §2.2-2.7: M·ν̇ + C(ν)ν + D(ν)ν + g(η) = τ, η̇ = J(η)ν, in 6 DOF.

- M = M_RB + M_A (eq. 2-7): the diagonal from Table 2 and the assumed sums, the
  couplings of ``params.sixdof`` (and I_xz) when ``off_diagonal`` is on; M⁻¹ is
  computed once, per block of DOF that M couples (so a diagonal M gives exactly 1/M_ii).
- C(ν)ν = C_RB(ν)ν + C_A(ν_r)ν_r (eq. 8-11), written in the equivalent vector
  (Kirchhoff) form [ω × p₁; v × p₁ + ω × p₂] with p = M·ν; skew-symmetric, so it does
  no work (tests hold the energy).
- D(ν_r)ν_r = D_lin·ν_r + diag(quadratic)·|ν_r|·ν_r (eq. 12-15, erratum 1; the
  off-diagonal quadratic terms of eq. 15 are taken as zero: no data, and they are of
  second order in the already small couplings).
- g(η) of eq. (16) (erratum 3: of η), CG at the origin, W = m·g, B = W + net buoyancy;
  floating at z <= 0 the emerged hull carries B - W, so only the righting moments remain.
- J(η): ZYX Euler angles, singular at θ = ±90°. The righting moment B·z_B (43 N·m) keeps the
  vehicle upright unless the verticals are driven fully against each other (51 N·m of
  pitch authority): a controller that does that has failed already, and the model then
  tumbles in pitch, becoming inaccurate only if it also turns near θ = ±90°.
- Current: ν_r = ν - (R^T·v_c, 0, 0, 0); drag and the added-mass Coriolis act on ν_r; the
  added-mass force of the current's own acceleration, M_A·dν_c/dt, is neglected (as in
  the decoupled model).

The derivative is generated once per parameter set as straight-line float code
(``codegen``) with the constants written in and the zero terms left out.

State x = (x, y, z, φ, θ, ψ, u, v, w, p, q, r); generalised force τ = B·thrust (6).
"""

from __future__ import annotations

import math

import numpy as np

from cuv_hil.plant.codegen import DerivativeSpec, compile_derivative, const, linear_map, magnitude, sparse_sum
from cuv_hil.plant.params import VehicleParams, linear_drag_matrix, mass_matrix, quadratic_drag, rigid_body_mass_matrix
from cuv_hil.plant.state import Vec6
from cuv_hil.plant.thrusters import configuration_matrix

State = tuple[float, ...]
_NU = ("u", "v", "w", "p", "q", "r")
_NU_R = ("ur", "vr", "wr", "p", "q", "r")


class SixDofDynamics:
    name = "sixdof"
    n_states = 12
    ETA_INDEX = (0, 1, 2, 3, 4, 5)  # η and ν as state indices (None: held at 0), as eta_nu reads them
    NU_INDEX = (6, 7, 8, 9, 10, 11)

    def __init__(self, params: VehicleParams, *, current: bool = True) -> None:
        """``current=False``: built for still water; ``derivative`` then ignores its current argument."""
        self.params = params
        self.current = current
        self.force_rows = configuration_matrix(params.thrusters.layout)
        self.force = linear_map(self.force_rows, "sixdof_force")
        self.spec = derivative_spec(params, current)
        self.derivative = compile_derivative(self.spec)
        self.zero_state_spec = None  # every DOF is coupled to the others

    @staticmethod
    def state_from(eta: Vec6, nu: Vec6) -> State:
        return (*eta, *nu)

    @staticmethod
    def eta_nu(x: State) -> tuple[Vec6, Vec6]:
        return x[:6], x[6:]

    @staticmethod
    def nu_of(x: State) -> Vec6:
        """The ν part of ``eta_nu(x)`` (of a state or of its rate)."""
        return x[6:]

    @staticmethod
    def constrain(x: State) -> State:
        """The surface: z >= 0; at z = 0 the body velocity is cut to no upward (NED) motion."""
        if x[2] >= 0.0:
            return x
        r20, r21, r22 = _down_row(x[3], x[4])
        u, v, w = x[6], x[7], x[8]
        if r20 * u + r21 * v + r22 * w < 0.0:
            w = -(r20 * u + r21 * v) / r22
        return (x[0], x[1], 0.0, *x[3:8], w, *x[9:])

    @staticmethod
    def constrain_rate(x: State, xdot: State) -> State:
        """Pushed up against the surface (thrust) the vehicle does not accelerate through it."""
        if x[2] > 0.0:
            return xdot
        r20, r21, r22 = _down_row(x[3], x[4])
        if r20 * x[6] + r21 * x[7] + r22 * x[8] > 0.0:
            return xdot
        if r20 * xdot[6] + r21 * xdot[7] + r22 * xdot[8] >= 0.0:
            return xdot
        return (*xdot[:8], -(r20 * xdot[6] + r21 * xdot[7]) / r22, *xdot[9:])


def _down_row(phi: float, theta: float) -> tuple[float, float, float]:
    """Third row of R(Θ): the body axes' components along NED down."""
    cth = math.cos(theta)
    return -math.sin(theta), cth * math.sin(phi), cth * math.cos(phi)


def block_inverse(m: np.ndarray) -> np.ndarray:
    """M⁻¹ with the blocks M does not couple exactly zero (inverted block by block)."""
    n = len(m)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(n):
        for j in range(n):
            if m[i, j] != 0.0:
                parent[root(i)] = root(j)
    out = np.zeros_like(m)
    for r in {root(i) for i in range(n)}:
        idx = [i for i in range(n) if root(i) == r]
        out[np.ix_(idx, idx)] = np.linalg.inv(m[np.ix_(idx, idx)])
    return out


def derivative_spec(params: VehicleParams, current: bool) -> DerivativeSpec:
    m_total = mass_matrix(params)
    m_rb = rigid_body_mass_matrix(params)
    m_a = m_total - m_rb
    m_inv = block_inverse(m_total)
    d_lin = linear_drag_matrix(params)
    d_quad = quadratic_drag(params)
    rb = params.rigid_body
    weight_n = rb.mass_kg * params.gravity_mps2
    buoyancy_n = weight_n + rb.net_buoyancy_n
    w_minus_b = -rb.net_buoyancy_n
    xb, yb, zb = (buoyancy_n * c for c in rb.centre_of_buoyancy_m)  # B·r_B

    body = [
        f"wb = {const(w_minus_b)} if z > 0.0 else 0.0",  # floating at the surface, the water line carries B - W
        "cph = cos(phi); sph = sin(phi); cth = cos(theta); sth = sin(theta); cps = cos(psi); sps = sin(psi)",
        # R(Θ) body -> NED, ZYX (eq. 1, J(η))
        "r00 = cps * cth; r01 = cps * sth * sph - sps * cph; r02 = cps * sth * cph + sps * sph",
        "r10 = sps * cth; r11 = sps * sth * sph + cps * cph; r12 = sps * sth * cph - cps * sph",
        "r20 = -sth; r21 = cth * sph; r22 = cth * cph",
        "sq = sph * q + cph * r",
    ]
    if current:
        body += [
            "ur = u - (r00 * cn + r10 * ce + r20 * cd)",
            "vr = v - (r01 * cn + r11 * ce + r21 * cd)",
            "wr = w - (r02 * cn + r12 * ce + r22 * cd)",
        ]
    else:
        body.append("ur, vr, wr = u, v, w")
    # g(η), eq. (16)
    g = [
        "wb * sth",
        "-wb * cth * sph",
        "-wb * cth * cph",
        sparse_sum([(yb, "cth * cph"), (-zb, "cth * sph")]),
        sparse_sum([(-zb, "sth"), (-xb, "cth * cph")]),
        sparse_sum([(xb, "cth * sph"), (yb, "sth")]),
    ]
    rhs = []
    for i in range(6):
        damping = sparse_sum([(d_lin[i, j], _NU_R[j]) for j in range(6)])
        quad = f" + {const(d_quad[i])} * {magnitude(_NU_R[i])} * {_NU_R[i]}" if d_quad[i] else ""
        terms = [f"f{i}", f"- ({damping}{quad})"]
        if g[i] != "0.0":
            terms.append(f"- ({g[i]})")
        rhs.append(terms)
    if params.sixdof.coriolis:
        # rigid body on ν: [m ω × v; ω × I₀ω]; added mass on ν_r: [ω × a₁; v_r × a₁ + ω × a₂], a = M_A ν_r
        mass = m_rb[0, 0]
        for i in range(3):
            body.append(f"h{i} = {sparse_sum([(m_rb[3 + i, 3 + j], _NU[3 + j]) for j in range(3)])}")
        for i in range(6):
            body.append(f"a{i} = {sparse_sum([(m_a[i, j], _NU_R[j]) for j in range(6)])}")
        coriolis = [
            f"{const(mass)} * (q * w - r * v) + q * a2 - r * a1",
            f"{const(mass)} * (r * u - p * w) + r * a0 - p * a2",
            f"{const(mass)} * (p * v - q * u) + p * a1 - q * a0",
            "q * h2 - r * h1 + vr * a2 - wr * a1 + q * a5 - r * a4",
            "r * h0 - p * h2 + wr * a0 - ur * a2 + r * a3 - p * a5",
            "p * h1 - q * h0 + ur * a1 - vr * a0 + p * a4 - q * a3",
        ]
        for i in range(6):
            rhs[i].append(f"- ({coriolis[i]})")
    for i in range(6):
        body.append(f"e{i} = {' '.join(rhs[i])}")
    nu_dot = [sparse_sum([(m_inv[i, j], f"e{j}") for j in range(6)]) for i in range(6)]
    return DerivativeSpec(
        name="sixdof_derivative",
        states=("_x", "_y", "z", "phi", "theta", "psi", *_NU),
        inputs=("tau", "current_ned"),
        prologue=("cn, ce, cd = current_ned",) if current else (),
        body=tuple(body),
        result=(
            "r00 * u + r01 * v + r02 * w", "r10 * u + r11 * v + r12 * w", "r20 * u + r21 * v + r22 * w",
            "p + sq * sth / cth", "cph * q - sph * r", "sq / cth", *nu_dot,
        ),
        namespace={"cos": math.cos, "sin": math.sin},
        force=("f0", "f1", "f2", "f3", "f4", "f5"),
    )
