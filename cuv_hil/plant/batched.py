"""K decoupled vehicles stepped at once with numpy (Monte Carlo), the same physics as ``Vehicle``.

The model is that of ``decoupled.py`` (eq. 18-24 with the errata, sway for the current,
RK4, the mean-thrust lag, the surface boundary). Two choices make it fast, neither
changes the physics beyond rounding (tests/test_plant_batched.py holds it to the
single-vehicle path):

- the heading is carried as (cos ψ, sin ψ) rows with d/dt(cos ψ) = -r·sin ψ,
  d/dt(sin ψ) = r·cos ψ: numpy's sin/cos cost ~30 times a multiply, and RK4 would call
  them eight times a step. ψ = atan2(sin, cos) is formed only when asked for;
- the surface rule (no net buoyancy at z <= 0) is a masked add, not a branch;
- the thrust lag runs on the generalised force (F_u, F_v, F_w, N) rather than on each
  thruster: the lag is linear with one time constant, so the two are the same.

Arrays are (rows, K) so that every row is contiguous; all work arrays are allocated
once and every operation writes with ``out=``. The fleet owns its state: ``eta_nu()``
returns copies.
"""

from __future__ import annotations

import math

import numpy as np

from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.thrusters import configuration_matrix, lag_factors, max_thrust_n

_X, _Y, _Z, _C, _S, _U, _W, _R, _V = range(9)  # sway last: dropped when nothing can move it
_FORCE_ROWS = (0, 2, 5, 1)  # rows of B giving the forces on u, w, r, v


class BatchedDecoupled:
    def __init__(self, params: VehicleParams, eta0: np.ndarray, nu0: np.ndarray, *, current: bool = True) -> None:
        """``eta0``, ``nu0``: (6, K) initial η and ν (roll, pitch, p, q ignored: the model holds them at 0).

        ``current=False`` promises still water: then, if no thruster drives sway and every
        vehicle starts with v = 0, v stays exactly 0 and the sway DOF is left out.
        """
        eta0, nu0 = np.asarray(eta0, dtype=float), np.asarray(nu0, dtype=float)
        if eta0.ndim != 2 or eta0.shape[0] != 6 or nu0.shape != eta0.shape:
            raise ValueError(f"eta0, nu0: shapes {eta0.shape}, {nu0.shape}: both must be (6, K)")
        self.params = params
        self.k = k = eta0.shape[1]
        h = params.hydrodynamics
        dofs = ((h.surge.mass_kg, h.surge.drag_linear_kg_s, h.surge.drag_quadratic_kg_m),
                (h.heave.mass_kg, h.heave.drag_linear_kg_s, h.heave.drag_quadratic_kg_m),
                (h.yaw.inertia_kgm2, h.yaw.drag_linear_nms, h.yaw.drag_quadratic_nms2),
                (h.sway.mass_kg, h.sway.drag_linear_kg_s, h.sway.drag_quadratic_kg_m))
        b = configuration_matrix(params.thrusters.layout)
        # thrust -> acceleration, only the non-zero terms (thruster, coefficient / mass)
        terms = [[(j, b[i][j] / mass) for j in range(6) if b[i][j] != 0.0] for i, (mass, _, _) in zip(_FORCE_ROWS, dofs)]
        self.current = current
        self._sway = current or bool(terms[3]) or bool(np.any(nu0[1] != 0.0))
        n_dof = 4 if self._sway else 3
        self._rows = 5 + n_dof
        self._dyn = slice(2, self._rows)  # the rows the derivative depends on (x and y never feed back)
        # drag per unit mass, lin + quad·|ν_r|, as columns: the velocity rows u, w, r (, v) are one block
        self._lin = np.array([[lin / mass] for mass, lin, _ in dofs[:n_dof]])
        self._quad = np.array([[quad / mass] for mass, _, quad in dofs[:n_dof]])
        self._vel = slice(_U, _U + n_dof)
        self._heave_bias = -params.rigid_body.net_buoyancy_n / h.heave.mass_kg  # (W - B)/(m - Z_ẇ)
        self._driven = [i for i in range(n_dof) if terms[i]]  # force rows some thruster drives
        self._terms = [terms[i] for i in self._driven]
        self._limit_n = max_thrust_n(params.thrusters.fit)

        rows = self._rows
        self._x = np.zeros((rows, k))
        self._x[[_X, _Y, _Z]] = eta0[:3]
        self._x[_C] = np.cos(eta0[5])
        self._x[_S] = np.sin(eta0[5])
        self._x[[_U, _W, _R]] = nu0[[0, 2, 5]]
        if self._sway:
            self._x[_V] = nu0[1]
        self._mask = np.empty(k, dtype=bool)
        self._submerged = np.empty(k, dtype=bool)
        self._constrain()
        n_driven = len(self._driven)
        self._accel = np.zeros((n_driven, k))  # lagged thrust as acceleration: force / (mass or inertia)
        self._demand = np.empty((n_driven, k))
        self._diff = np.empty((n_driven, k))
        self._mean = np.zeros((n_dof, k))  # the step's mean thrust acceleration, per DOF (undriven rows stay 0)
        self._stage = np.empty((rows, k))
        self._ks = [np.empty((rows, k)) for _ in range(3)]
        self._t = np.empty(k)
        self._t2 = np.empty((2, k))
        self._signs = np.ones((rows, 1))
        self._signs[_C] = -1.0  # the cos ψ row of a derivative is stored negated
        self._factors_h = math.nan
        self._factors: tuple[np.ndarray, np.ndarray, np.ndarray] = ()  # type: ignore[assignment]
        self._clip = np.empty((6, k))
        self._rel = np.empty((n_dof, k))  # ν_r rows u, w, r, v
        self._drag = np.empty((n_dof, k))

    def eta_nu(self) -> tuple[np.ndarray, np.ndarray]:
        """(6, K) copies of η and ν."""
        x = self._x
        eta = np.zeros((6, self.k))
        nu = np.zeros((6, self.k))
        eta[:3] = x[:3]
        eta[5] = np.arctan2(x[_S], x[_C])
        nu[[0, 2, 5]] = x[[_U, _W, _R]]
        if self._sway:
            nu[1] = x[_V]
        return eta, nu

    def step(self, thrust_demand_n: np.ndarray, dt_ns: int, current_ned_mps: np.ndarray | None = None) -> None:
        """Advance all K vehicles by ``dt_ns``; ``thrust_demand_n`` (6, K) or (6,), current (3, K) or (3,) or None.

        Demands beyond full thrust saturate; a NaN demand makes only its own vehicle's state NaN.
        """
        if not isinstance(dt_ns, int) or dt_ns <= 0:
            raise ValueError(f"dt_ns = {dt_ns!r}: must be a positive integer number of nanoseconds")
        dt_s = dt_ns * 1e-9
        n = max(1, math.ceil(dt_s / self.params.integrator.dt_s - 1e-9))
        h = dt_s / n
        decay, weight = lag_factors(self.params.thrusters.time_constant_s, h)
        thrust = np.asarray(thrust_demand_n, dtype=float)
        if thrust.shape not in ((6,), (6, self.k)):
            raise ValueError(f"thrust_demand_n: shape {thrust.shape}: must be (6, K) or (6,)")
        clip = self._clip
        np.clip(np.broadcast_to(thrust.reshape(6, -1), clip.shape), -self._limit_n, self._limit_n, out=clip)
        demand, t0 = self._demand, self._t
        for row, ((j, c), *rest) in zip(demand, self._terms):
            np.multiply(clip[j], c, out=row)
            for j, c in rest:
                np.multiply(clip[j], c, out=t0)
                row += t0
        current = None
        if current_ned_mps is not None:
            if not self.current:
                raise ValueError("current_ned_mps given to a fleet built with current=False")
            current = np.asarray(current_ned_mps, dtype=float)
            if current.shape not in ((3,), (3, self.k)):
                raise ValueError(f"current_ned_mps: shape {current.shape}: must be (3, K) or (3,)")
            current = current.reshape(3, -1)
        accel, diff, mean = self._accel, self._diff, self._mean
        for _ in range(n):
            np.subtract(accel, demand, out=diff)
            for i, row in enumerate(self._driven):  # mean = demand + diff·weight
                np.multiply(diff[i], weight, out=mean[row])
                mean[row] += demand[i]
            diff *= decay  # accel = demand + diff·decay
            np.add(demand, diff, out=accel)
            self._rk4(h, current)
            self._constrain()

    def _rk4(self, h: float, current: np.ndarray | None) -> None:
        rows, dyn = self._rows, self._dyn
        x, stage, (a, b, c) = self._x, self._stage[:rows], self._ks
        half, full, sixth = self._stage_factors(h)
        self._derivative(x, a, current)  # a = k1
        np.multiply(a[dyn], half[dyn], out=stage[dyn])
        stage[dyn] += x[dyn]
        self._derivative(stage, b, current)  # b = k2
        np.multiply(b[dyn], half[dyn], out=stage[dyn])
        stage[dyn] += x[dyn]
        self._derivative(stage, c, current)  # c = k3
        b += c  # b = k2 + k3
        np.multiply(c[dyn], full[dyn], out=stage[dyn])
        stage[dyn] += x[dyn]
        self._derivative(stage, c, current)  # c = k4
        a += c
        b *= 2.0
        a += b
        a *= sixth
        x += a

    def _stage_factors(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """h/2, h and h/6 as (rows, 1) columns, negated on the cos ψ row (see ``_derivative``)."""
        if self._factors_h != h:
            self._factors_h = h
            self._factors = (self._signs * (0.5 * h), self._signs * h, self._signs * (h / 6.0))
        return self._factors

    def _derivative(self, s: np.ndarray, k: np.ndarray, current: np.ndarray | None) -> None:
        """k = ds/dt, except the cos ψ row, which holds -d(cos ψ)/dt = r·sin ψ.

        Stored so, (ẋ, ẏ) and (-d cos ψ/dt, d sin ψ/dt) are one numpy call each; ``_rk4``
        applies the sign in its step factors, where it costs nothing (IEEE rounding is
        symmetric, so the result is bit for bit that of the plain form).
        """
        u, w, r = s[_U], s[_W], s[_R]
        sin_cos = s[_S:_C - 1:-1]  # the rows (sin ψ, cos ψ), a view
        np.multiply(s[_C:_S + 1], u, out=k[_X:_Y + 1])  # u·(cos ψ, sin ψ)
        if self._sway:
            v = s[_V]
            t2 = self._t2
            np.multiply(sin_cos, v, out=t2)
            k[_X] -= t2[0]
            k[_Y] += t2[1]
        k[_Z] = w
        np.multiply(sin_cos, r, out=k[_C:_S + 1])  # r·(sin ψ, cos ψ)
        if current is None:
            rel = s[self._vel]
        else:  # ν_r = ν - R^T·current (r is not changed by an irrotational current)
            c, sn, t0 = s[_C], s[_S], self._t
            rel = self._rel
            ur, wr, rr, vr = rel
            cn, ce, cd = current
            np.multiply(c, cn, out=ur)
            np.multiply(sn, ce, out=t0)
            ur += t0
            np.subtract(u, ur, out=ur)
            np.subtract(w, cd, out=wr)
            rr[...] = r
            np.multiply(c, ce, out=vr)
            np.multiply(sn, cn, out=t0)
            vr -= t0
            np.subtract(v, vr, out=vr)
        drag = self._drag
        np.abs(rel, out=drag)
        drag *= self._quad
        drag += self._lin
        drag *= rel
        np.subtract(self._mean, drag, out=k[self._vel])
        np.greater(s[_Z], 0.0, out=self._submerged)  # floating at the surface, the water line carries B - W
        np.add(k[_W], self._heave_bias, out=k[_W], where=self._submerged)

    def _constrain(self) -> None:
        x, above = self._x, self._mask
        np.less(x[_Z], 0.0, out=above)
        np.maximum(x[_W], 0.0, out=x[_W], where=above)
        np.maximum(x[_Z], 0.0, out=x[_Z])
