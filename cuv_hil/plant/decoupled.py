"""The decoupled model of §2.8, eq. (18)-(24) with the errata of PAPER_NOTES.

    (m - X_u̇)·u̇ = -X_u·u_r - X_u|u|·|u_r|·u_r + F_u                 (22, erratum 1)
    (m - Y_v̇)·v̇ = -Y_v·v_r - Y_v|v|·|v_r|·v_r + F_v                 (18-19, sway)
    (m - Z_ẇ)·ẇ = -Z_w·w_r - Z_w|w|·|w_r|·w_r + F_w + (W - B)       (23, errata 1-2)
    (I_z - N_ṙ)·ṙ = -N_r·r - N_r|r|·|r|·r + N                          (24, erratum 1)
    ẋ = u·cos ψ - v·sin ψ,  ẏ = u·sin ψ + v·cos ψ,  ż = w,  ψ̇ = r     (J(η) with φ = θ = 0)

Roll and pitch are held at zero (§2.8: "stable in the roll and pitch angle"), so the
thrusters' roll and pitch moments are dropped, as eq. (21) does. Sway is kept: no
thruster drives it and without current v stays exactly 0 (eq. 22-24 as printed),
but a cross current must carry the vehicle along, and only a sway DOF can do that.

Surface: the vehicle cannot rise above z = 0 (``constrain`` after every RK4 step). At
z <= 0 it floats: the emerged part of the hull carries the net buoyancy, so W - B is
dropped there and a vehicle at rest stays at rest.

Current: the drag acts on the water-relative velocity ν_r = ν - ν_c (ν_c the current
in body axes); the added-mass force of a time-varying or rotating current,
M_A·dν_c/dt, is neglected (the Gauss-Markov current varies over tens of seconds).

State x = (x, y, z, ψ, u, v, w, r); generalised force τ = (F_u, F_v, F_w, N).
"""

from __future__ import annotations

import math

from cuv_hil.plant.codegen import DerivativeSpec, compile_derivative, const, linear_map, magnitude
from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.state import Vec6
from cuv_hil.plant.thrusters import configuration_matrix

State = tuple[float, ...]
_FORCE_ROWS = (0, 1, 2, 5)  # surge, sway, heave, yaw rows of B
_V = 5  # index of v in the state


class DecoupledDynamics:
    """Pure derivative and state mapping of the decoupled model; holds only constants."""

    name = "decoupled"
    n_states = 8
    ETA_INDEX = (0, 1, 2, None, None, 3)  # η and ν as state indices (None: held at 0), as eta_nu reads them
    NU_INDEX = (4, 5, 6, None, None, 7)

    def __init__(self, params: VehicleParams, *, current: bool = True) -> None:
        """``current=False``: built for still water; ``derivative`` then ignores its current argument."""
        self.params = params
        self.current = current
        b = configuration_matrix(params.thrusters.layout)
        self.force_rows = tuple(b[i] for i in _FORCE_ROWS)
        self.force = linear_map(self.force_rows, "decoupled_force")
        self.spec = derivative_spec(params, current)
        self.derivative = compile_derivative(self.spec)
        # Still water and no thruster driving sway: v = 0 stays exactly 0, and a step from v = 0
        # needs none of the sway terms (the paper's eq. 22-24 as printed).
        sway_free = not current and not any(self.force_rows[1])
        self.zero_state_spec = (_V, derivative_spec(params, current, sway=False)) if sway_free else None

    @staticmethod
    def state_from(eta: Vec6, nu: Vec6) -> State:
        return (eta[0], eta[1], eta[2], eta[5], nu[0], nu[1], nu[2], nu[5])

    @staticmethod
    def eta_nu(x: State) -> tuple[Vec6, Vec6]:
        return (x[0], x[1], x[2], 0.0, 0.0, x[3]), (x[4], x[5], x[6], 0.0, 0.0, x[7])

    @staticmethod
    def nu_of(x: State) -> Vec6:
        """The ν part of ``eta_nu(x)`` (of a state or of its rate)."""
        return (x[4], x[5], x[6], 0.0, 0.0, x[7])

    @staticmethod
    def constrain(x: State) -> State:
        """The surface: z >= 0; at z = 0 the vehicle may not move up (it floats there)."""
        if x[2] >= 0.0:
            return x
        return (x[0], x[1], 0.0, x[3], x[4], x[5], max(x[6], 0.0), x[7])

    @staticmethod
    def constrain_rate(x: State, xdot: State) -> State:
        """Pushed up against the surface (thrust) the vehicle does not accelerate through it."""
        if x[2] > 0.0 or x[6] > 0.0 or xdot[6] >= 0.0:
            return xdot
        return (*xdot[:6], 0.0, xdot[7])


def derivative_spec(params: VehicleParams, current: bool, *, sway: bool = True) -> DerivativeSpec:
    """Straight-line code with the constants written in; without current, ν_r is ν and its terms are left out.

    ``sway=False`` (still water only): the derivative at v = 0 with no sway force, v not read
    and v̇ = 0; it equals the full one there (v·s, v·c and the sway drag are zeros).
    """
    if not sway and current:
        raise ValueError("the sway-free derivative is for still water only: a current drives sway")
    h = params.hydrodynamics
    lit = const
    ur, vr, wr = ("ur", "vr", "wr") if current else ("u", "v", "w")
    body = ["c = cos(psi)", "s = sin(psi)"]
    if current:
        body += ["ur = u - c * cn - s * ce", "vr = v - c * ce + s * cn", "wr = w - cd"]
    weight_minus_buoyancy = lit(-params.rigid_body.net_buoyancy_n)
    result = (
        "u * c - v * s" if sway else "u * c",
        "u * s + v * c" if sway else "u * s",
        "w",
        "r",
        f"(fu - ({lit(h.surge.drag_linear_kg_s)} + {lit(h.surge.drag_quadratic_kg_m)} * {magnitude(ur)}) * {ur})"
        f" * {lit(1 / h.surge.mass_kg)}",
        f"(fv - ({lit(h.sway.drag_linear_kg_s)} + {lit(h.sway.drag_quadratic_kg_m)} * {magnitude(vr)}) * {vr})"
        f" * {lit(1 / h.sway.mass_kg)}" if sway else "0.0",
        f"(fw + ({weight_minus_buoyancy} if z > 0.0 else 0.0)"
        f" - ({lit(h.heave.drag_linear_kg_s)} + {lit(h.heave.drag_quadratic_kg_m)} * {magnitude(wr)}) * {wr})"
        f" * {lit(1 / h.heave.mass_kg)}",
        f"(fn - ({lit(h.yaw.drag_linear_nms)} + {lit(h.yaw.drag_quadratic_nms2)} * {magnitude('r')}) * r)"
        f" * {lit(1 / h.yaw.inertia_kgm2)}",
    )
    return DerivativeSpec(
        name="decoupled_derivative" if sway else "decoupled_derivative_sway_free",
        states=("_x", "_y", "z", "psi", "u", "v" if sway else "_v", "w", "r"),
        inputs=("tau", "current_ned"),
        prologue=("cn, ce, cd = current_ned",) if current else (),
        body=tuple(body),
        result=result,
        namespace={"cos": math.cos, "sin": math.sin},
        force=("fu", "fv", "fw", "fn"),
    )
