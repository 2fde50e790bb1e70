"""K decoupled vehicles stepped at once with numpy (Monte Carlo), the same physics as ``Vehicle``.

The model is that of ``decoupled.py`` (eq. 18-24 with the errata, sway for the current,
RK4, the mean-thrust lag, the surface boundary). The choices that make it fast change the
physics by rounding only (tests/test_plant_batched.py holds it to the single-vehicle path):

- the heading is carried as (cos ψ, sin ψ) rows with d/dt(cos ψ) = -r·sin ψ,
  d/dt(sin ψ) = r·cos ψ: numpy's sin/cos cost ~30 times a multiply, and RK4 would call
  them eight times a step. ψ = atan2(sin, cos) is formed only when asked for;
- the thrust lag runs on the generalised force (F_u, F_v, F_w, N) rather than on each
  thruster: the lag is linear with one time constant, so the two are the same. The net
  buoyancy rides in the lagged heave force (a constant passes a linear lag unchanged);
- each derivative is evaluated already multiplied by its stage's step (h/2 or h): the
  coefficients are scaled once per step length, so a stage value is one add, x + g, and
  the RK4 sum is (g1 + 2·g2 + g3 + g4)/3 with g4 taken at h/2;
- the surface rules (no net buoyancy at z <= 0; z >= 0 and no rising at the surface) are
  arithmetic on a 0/1 mask, and skipped when a min() says no vehicle is at the surface:
  numpy's masked ``where=`` loops cost ~20 multiplies per element;
- saturation is a min()/max() check, and a clip only when some demand exceeds full thrust.

Arrays are (rows, K), every row contiguous; the state rows are x, y, z, cos ψ, sin ψ, then
the velocity block [v,] u, r, w (sway first, so that without it the block stays one
slice; u and r adjacent, so one multiply scales both). All work arrays and their views are
made once; every operation writes into them (``out``), so a step allocates nothing. The
cost of a numpy call (~0.5 µs) is that of a pass over ~1500 elements, so the passes are few
and wide: one call covers a block of rows wherever the maths allows. The fleet owns its
state: ``eta_nu()`` returns copies.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.thrusters import configuration_matrix, lag_factors, max_thrust_n

_X, _Y, _C, _S, _Z = range(5)
_THIRD = np.array(1.0 / 3.0)
_FORCE_ROWS = {"sway": 1, "surge": 0, "yaw": 5, "heave": 2}  # rows of B


def _views(a: np.ndarray, v: int, u: int, r: int, w: int, rows: int) -> SimpleNamespace:
    """The row blocks a derivative reads or writes, made once per buffer (a slice costs ~0.2 µs)."""
    return SimpleNamespace(
        all=a, xy=a[_X:_Y + 1], c=a[_C], s=a[_S], rest=a[_S:rows], z=a[_Z], cs=a[_C:_S + 1],
        sc=a[_S:_C - 1:-1],  # (sin ψ, cos ψ): a view
        vel=a[v:rows], scaled=a[v:r + 1], vu=a[v:u + 1], v=a[v], u=a[u], r=a[r], w=a[w], x=a[_X], y=a[_Y])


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
        dofs = {"sway": (h.sway.mass_kg, h.sway.drag_linear_kg_s, h.sway.drag_quadratic_kg_m),
                "surge": (h.surge.mass_kg, h.surge.drag_linear_kg_s, h.surge.drag_quadratic_kg_m),
                "yaw": (h.yaw.inertia_kgm2, h.yaw.drag_linear_nms, h.yaw.drag_quadratic_nms2),
                "heave": (h.heave.mass_kg, h.heave.drag_linear_kg_s, h.heave.drag_quadratic_kg_m)}
        b = configuration_matrix(params.thrusters.layout)
        # thrust -> acceleration, only the non-zero terms (thruster, coefficient / mass)
        terms = {name: [(j, b[_FORCE_ROWS[name]][j] / mass) for j in range(6) if b[_FORCE_ROWS[name]][j] != 0.0]
                 for name, (mass, _, _) in dofs.items()}
        self.current = current
        self._sway = current or bool(terms["sway"]) or bool(np.any(nu0[1] != 0.0))
        names = ("sway", "surge", "yaw", "heave") if self._sway else ("surge", "yaw", "heave")
        self._rows = rows = 5 + len(names)
        v, u, r, w = 5, rows - 3, rows - 2, rows - 1  # without sway the block starts at u (v is then never used)
        self._u_in_scaled = u - v  # position of c·u in the scaled (c·[v,] u, r) block
        n_vel = len(names)
        # drag per unit mass, lin + quad·|ν_r|, as columns over the velocity block
        self._lin = np.array([[dofs[n][1] / dofs[n][0]] for n in names])
        self._quad = np.array([[dofs[n][2] / dofs[n][0]] for n in names])
        self._heave_bias = -params.rigid_body.net_buoyancy_n / h.heave.mass_kg  # (W - B)/(m - Z_ẇ)
        self._limit_n = max_thrust_n(params.thrusters.fit)
        # each DOF's demand as groups of thrusters sharing |coefficient|: (|c|, [(j, sign)...]), summed then scaled
        self._groups = []
        for i, name in enumerate(names):
            groups: dict[float, list[tuple[int, float]]] = {}
            for j, c in terms[name]:
                groups.setdefault(abs(c), []).append((j, math.copysign(1.0, c)))
            self._groups.append((i, list(groups.items())))
        lagged = [i for i, (_, g) in enumerate(self._groups) if g] + [n_vel - 1]  # driven DOFs and heave (buoyancy)
        self._lag = slice(min(lagged), max(lagged) + 1)  # one contiguous span of the velocity block
        self._groups = [groups for _, groups in self._groups[self._lag]]  # per row of the span
        self._bias_row = n_vel - 1 - self._lag.start  # heave's row in the span

        self._x = np.zeros((rows, k))
        self._x[[_X, _Y, _Z]] = eta0[:3]
        self._x[_C] = np.cos(eta0[5])
        self._x[_S] = np.sin(eta0[5])
        self._x[[u, r, w]] = nu0[[0, 5, 2]]
        if self._sway:
            self._x[v] = nu0[1]
        self._acc = np.empty((rows, k))  # stage 1's g, then the RK4 sum
        self._g = np.empty((rows, k))
        self._stage = np.zeros((rows, k))  # rows x, y never used: positions feed nothing back
        view = lambda a: _views(a, v, u, r, w, rows)  # noqa: E731
        self._vx, self._vacc, self._vg, self._vst = view(self._x), view(self._acc), view(self._g), view(self._stage)
        n_lag = self._lag.stop - self._lag.start
        self._accel = np.zeros((n_lag, k))  # lagged thrust (and buoyancy) as acceleration
        self._accel[self._bias_row] = self._heave_bias
        self._demand = np.empty((n_lag, k))
        self._demand_col = np.empty((n_lag, 1))  # the same for a demand shared by all vehicles
        self._diff = np.empty((n_lag, k))
        self._lag_tmp = np.empty((n_lag, k))
        self._m = (np.zeros((n_vel, k)), np.zeros((n_vel, k)))  # h/2 and h times the mean thrust acceleration
        self._m_lag = tuple(m[self._lag] for m in self._m)  # the rows the lag writes (the others stay 0)
        self._scaled = np.empty((r + 1 - v, k))  # c·[v,] u, r
        self._t = np.empty((n_vel, k))
        self._t1 = np.empty(k)
        self._t2 = np.empty((2, k))
        self._mask = np.empty(k, dtype=bool)
        self._cur = np.empty((3, 2, k)) if current else None  # ([ce, cn], [-cn, ce], [cd, -]) for ν_r
        self._rel = np.empty((n_vel, k))
        self._rel_v = SimpleNamespace(vu=self._rel[0:2], r=self._rel[2], w=self._rel[3]) if self._sway else None
        self._clip = np.empty((6, k))
        self._plan_h = math.nan
        self._plan: tuple = ()
        self._constrain()

    def eta_nu(self) -> tuple[np.ndarray, np.ndarray]:
        """(6, K) copies of η and ν."""
        x = self._vx
        eta = np.zeros((6, self.k))
        nu = np.zeros((6, self.k))
        eta[0], eta[1], eta[2] = x.x, x.y, x.z
        eta[5] = np.arctan2(x.s, x.c)
        nu[0], nu[2], nu[5] = x.u, x.w, x.r
        if self._sway:
            nu[1] = x.v
        return eta, nu

    def step(self, thrust_demand_n: np.ndarray, dt_ns: int, current_ned_mps: np.ndarray | None = None) -> None:
        """Advance all K vehicles by ``dt_ns``; ``thrust_demand_n`` (6, K) or (6,), current (3, K) or (3,) or None.

        Demands beyond full thrust saturate; a NaN demand makes only its own vehicle's state NaN.
        """
        if not isinstance(dt_ns, int) or dt_ns <= 0:
            raise ValueError(f"dt_ns = {dt_ns!r}: must be a positive integer number of nanoseconds")
        thrust = np.asarray(thrust_demand_n, dtype=float)
        if thrust.shape not in ((6,), (6, self.k)):
            raise ValueError(f"thrust_demand_n: shape {thrust.shape}: must be (6, K) or (6,)")
        with_current = current_ned_mps is not None
        if with_current:
            if not self.current:
                raise ValueError("current_ned_mps given to a fleet built with current=False")
            current = np.asarray(current_ned_mps, dtype=float)
            if current.shape not in ((3,), (3, self.k)):
                raise ValueError(f"current_ned_mps: shape {current.shape}: must be (3, K) or (3,)")
            self._set_current(current.reshape(3, -1))
        dt_s = dt_ns * 1e-9
        n = max(1, math.ceil(dt_s / self.params.integrator.dt_s - 1e-9))
        h = dt_s / n
        if h != self._plan_h:
            self._make_plan(h)
        demand = self._demand_of(thrust)
        for _ in range(n):
            self._lag_step(demand)
            self._rk4(with_current)
            self._constrain()

    # ---------------------------------------------------------------- per step

    def _make_plan(self, h: float) -> None:
        """The coefficients for step ``h``: drag and buoyancy times h/2 and h, the lag's factors."""
        decay, weight = lag_factors(self.params.thrusters.time_constant_s, h)
        scalar = np.array  # a 0-d array: numpy converts a Python float anew on every call (~0.4 µs)
        # per stage scale c: -c·quad, -c·lin (negated: g = t·ν_r + m is then an in-place add), c·(W - B)/m, c
        self._plan = (scalar(decay), scalar(0.5 * h * weight), scalar(0.5 * h),
                      tuple((-self._quad * c, -self._lin * c, scalar(self._heave_bias * c), scalar(c)) for c in (0.5 * h, h)))
        self._plan_h = h

    def _demand_of(self, thrust: np.ndarray) -> np.ndarray:
        """The saturated thrusts as acceleration demand per lagged DOF (buoyancy included), (n, K) or (n, 1)."""
        lim = self._limit_n
        if thrust.ndim == 1:  # one demand for all: plain floats, then a column
            t = [min(max(d, -lim), lim) if d == d else d for d in thrust.tolist()]
            col = self._demand_col
            for row, groups in enumerate(self._groups):
                col[row, 0] = sum(coef * sum(sign * t[j] for j, sign in members) for coef, members in groups)
            col[self._bias_row, 0] += self._heave_bias
            return col
        if not (thrust.max() <= lim and thrust.min() >= -lim):  # NaN fails too, and the clip keeps it
            thrust = np.clip(thrust, -lim, lim, out=self._clip)
        demand = self._demand
        for row, groups in zip(demand, self._groups):
            if not groups:
                row.fill(0.0)
            first = True
            for coef, members in groups:
                target = row if first else self._t1
                (j0, s0), *rest = members
                if rest:
                    (j1, s1), *rest = rest
                    (np.add if s0 == s1 else np.subtract)(thrust[j0], thrust[j1], target)
                    for j, s in rest:
                        (np.add if s == s0 else np.subtract)(target, thrust[j], target)
                    np.multiply(target, coef * s0, target)
                else:
                    np.multiply(thrust[j0], coef * s0, target)
                if not first:
                    row += target
                first = False
        demand[self._bias_row] += self._heave_bias
        return demand

    def _set_current(self, current: np.ndarray) -> None:
        """ν_r = ν - R^T·current: [v_c, u_c] = cos ψ·[ce, cn] + sin ψ·[-cn, ce]; w_c = cd."""
        cn, ce, cd = current
        cur = self._cur
        np.copyto(cur[0, 0], ce)
        np.copyto(cur[0, 1], cn)
        np.negative(cn, out=cur[1, 0])
        np.copyto(cur[1, 1], ce)
        np.copyto(cur[2, 0], cd)

    def _lag_step(self, demand: np.ndarray) -> None:
        """First-order lag over the step: the mean over it (times h/2, h) and the value at its end."""
        decay, weight_h2, h2 = self._plan[:3]
        accel, diff, tmp = self._accel, self._diff, self._lag_tmp
        m_half, m_full = self._m_lag
        np.subtract(accel, demand, diff)  # mean = demand + diff·weight, end = demand + diff·decay
        np.multiply(diff, weight_h2, m_half)
        if demand.shape[1] == 1:
            m_half += demand * h2
        else:
            np.multiply(demand, h2, tmp)
            m_half += tmp
        np.add(m_half, m_half, m_full)
        diff *= decay
        np.add(demand, diff, accel)

    # ---------------------------------------------------------------- RK4

    def _rk4(self, with_current: bool) -> None:
        x, acc, g, st = self._vx, self._vacc, self._vg, self._vst
        self._derivative(x, acc, 0, with_current)  # acc = g1 = (h/2)·k1
        self._stage_value(acc)
        self._derivative(st, g, 0, with_current)  # g2 = (h/2)·k2
        acc.all.__iadd__(g.all)
        acc.all.__iadd__(g.all)
        self._stage_value(g)
        self._derivative(st, g, 1, with_current)  # g3 = h·k3
        acc.all.__iadd__(g.all)
        self._stage_value(g)
        self._derivative(st, g, 0, with_current)  # g4 = (h/2)·k4
        acc.all.__iadd__(g.all)
        acc.all.__imul__(_THIRD)  # (h/6)·(k1 + 2·k2 + 2·k3 + k4)
        x.xy.__iadd__(acc.xy)
        x.c.__isub__(acc.c)  # the cos ψ row of g is negated
        x.rest.__iadd__(acc.rest)

    def _stage_value(self, g: SimpleNamespace) -> None:
        """The next stage's input x + g, for the rows a derivative reads (positions x, y feed nothing back)."""
        x, st = self._vx, self._vst
        np.subtract(x.c, g.c, st.c)
        np.add(x.rest, g.rest, st.rest)

    def _derivative(self, s: SimpleNamespace, g: SimpleNamespace, scale: int, with_current: bool) -> None:
        """g = c·ds/dt with c = (h/2, h)[scale], except the cos ψ row, which holds c·r·sin ψ = -c·d(cos ψ)/dt.

        Stored so, (ẋ, ẏ) and (-d cos ψ/dt, d sin ψ/dt) are one numpy call each; the RK4 sum
        adds g for every row alike, and the stage values and the state take the cos ψ row
        with a minus (a separate call: cheaper than a pass negating it).
        """
        quad, lin, bias, c = self._plan[3][scale]
        scaled = self._scaled
        np.multiply(s.scaled, c, scaled)  # c·[v,] u, r
        cu, cr = scaled[self._u_in_scaled], scaled[-1]
        np.multiply(s.cs, cu, g.xy)  # c·u·(cos ψ, sin ψ)
        if self._sway:
            t2 = self._t2
            np.multiply(s.sc, scaled[0], t2)  # c·v·(sin ψ, cos ψ)
            g.x.__isub__(t2[0])
            g.y.__iadd__(t2[1])
        np.multiply(s.w, c, g.z)
        np.multiply(s.sc, cr, g.cs)  # c·r·(sin ψ, cos ψ)
        if with_current:
            rel, rv, cur, t2 = self._rel, self._rel_v, self._cur, self._t2
            np.multiply(cur[0], s.c, rv.vu)
            np.multiply(cur[1], s.s, t2)
            rv.vu.__iadd__(t2)
            np.subtract(s.vu, rv.vu, rv.vu)
            np.copyto(rv.r, s.r)
            np.subtract(s.w, cur[2, 0], rv.w)
        else:
            rel = s.vel
        t = self._t
        np.abs(rel, t)
        np.multiply(t, quad, t)
        np.add(t, lin, t)
        np.multiply(t, rel, g.vel)  # -c·(lin + quad·|ν_r|)·ν_r
        g.vel.__iadd__(self._m[scale])
        z = s.z
        if not z[z.argmin()] > 0.0:  # some vehicle floats at the surface (or is NaN): no net buoyancy there
            np.less_equal(z, 0.0, self._mask)
            np.multiply(self._mask, bias, self._t1)
            g.w.__isub__(self._t1)

    def _constrain(self) -> None:
        """z >= 0, and a vehicle above the surface may not move up: w = max(w, 0) where z < 0."""
        x = self._vx
        z, w = x.z, x.w
        if z[z.argmin()] < 0.0:
            t = self._t1
            np.less(z, 0.0, self._mask)
            np.minimum(w, 0.0, out=t)
            np.multiply(t, self._mask, t)
            w.__isub__(t)
            np.maximum(z, 0.0, out=z)
