"""K decoupled vehicles stepped at once with numpy (Monte Carlo), the same physics as ``Vehicle``.

The model is that of ``decoupled.py`` (eq. 18-24 with the errata, sway for the current,
RK4, the mean-thrust lag, the surface boundary). The choices that make it fast change the
physics by rounding only (tests/test_plant_batched.py holds it to the single-vehicle path):

- the heading is carried as (cos ψ, sin ψ) rows with d/dt(cos ψ) = -r·sin ψ,
  d/dt(sin ψ) = r·cos ψ: numpy's sin/cos cost ~30 times a multiply, and RK4 would call
  them eight times a step. ψ = atan2(sin, cos) is formed only when asked for;
- the thrust lag runs on the generalised force (F_u, F_v, F_w, N) rather than on each
  thruster: the lag is linear with one time constant, so the two are the same. The net
  buoyancy rides in the lagged heave force (a constant passes a linear lag unchanged),
  and the lag's factors absorb the thrust -> acceleration coefficients;
- each derivative is evaluated already multiplied by its stage's step, g_i = c_i·k_i with
  c = (h/2, h/2, h, h/2): the coefficients are scaled once per step length, a stage value
  is one add (s_i+1 = x + g_i), and the RK4 sum needs no copy of x:
  x + (h/6)(k1 + 2k2 + 2k3 + k4) = (g1 + 2·s3 + s4 + g4)/3;
- the positions x, y feed nothing back, so each stage adds its share (h/6, h/3, h/3, h/6
  of u·(cos ψ, sin ψ)) straight into them: they take no part in the stage values or the sum;
- the surface rules (no net buoyancy at z <= 0; z >= 0 and no rising at the surface) are
  arithmetic on a 0/1 mask, skipped when the smallest z says no vehicle is at the
  surface: numpy's masked ``where=`` loops cost ~20 multiplies per element;
- saturation is a max/min check, and a clip only when some demand exceeds full thrust.

Arrays are (rows, K), every row contiguous; the state rows are x, y, cos ψ, sin ψ, z, then
the velocity block [v,] u, r, w (sway first, so that without it the block stays one
slice). All work arrays and their views are made once; every operation writes into them
(``out``), so a step allocates nothing. A numpy call costs ~0.5 µs, a pass over ~1500
elements, so one call covers a block of rows wherever the maths allows, and constants are
0-d arrays (numpy converts a Python float anew on every call). At K = 10 000 a step makes
about 180 passes over (K,) rows. The fleet owns its state: ``eta_nu()`` returns copies.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.thrusters import configuration_matrix, lag_factors, max_thrust_n

_X, _Y, _C, _S, _Z = range(5)
_V = 5  # first row of the velocity block (v with sway, else u)
_THIRD = np.array(1.0 / 3.0)
_FORCE_ROWS = {"sway": 1, "surge": 0, "yaw": 5, "heave": 2}  # rows of B


def _views(a: np.ndarray, u: int, r: int, w: int) -> SimpleNamespace:
    """The row blocks a step reads or writes, made once per buffer (a slice costs ~0.2 µs)."""
    return SimpleNamespace(
        all=a, xy=a[_X:_Y + 1], dyn=a[_C:], cs=a[_C:_S + 1], sc=a[_S:_C - 1:-1],  # sc: (sin ψ, cos ψ), a view
        c=a[_C], s=a[_S], z=a[_Z], vel=a[_V:], vu=a[_V:u + 1], v=a[_V], u=a[u], r=a[r], w=a[w])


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
        self._rows = rows = _V + len(names)
        u, r, w = rows - 3, rows - 2, rows - 1
        n_vel = len(names)
        self._lin = np.array([[dofs[n][1] / dofs[n][0]] for n in names])  # drag per unit mass, columns
        self._quad = np.array([[dofs[n][2] / dofs[n][0]] for n in names])
        self._heave_bias = -params.rigid_body.net_buoyancy_n / h.heave.mass_kg  # (W - B)/(m - Z_ẇ)
        self._limit_n = max_thrust_n(params.thrusters.fit)
        self._lag = self._demand_plan(names, terms)

        self._x = np.zeros((rows, k))
        self._x[[_X, _Y, _Z]] = eta0[:3]
        self._x[_C] = np.cos(eta0[5])
        self._x[_S] = np.sin(eta0[5])
        self._x[[u, r, w]] = nu0[[0, 5, 2]]
        if self._sway:
            self._x[_V] = nu0[1]
        self._acc = np.zeros((rows, k))  # g1, then the RK4 sum (rows x, y unused: positions are summed in place)
        self._g = np.zeros((rows, k))
        self._stage = np.zeros((rows, k))
        self._vx, self._vacc, self._vg, self._vst = (_views(a, u, r, w) for a in (self._x, self._acc, self._g, self._stage))
        n_lag = self._lag.stop - self._lag.start
        self._accel = np.zeros((n_lag, k))  # lagged thrust acceleration, buoyancy included
        self._accel[n_vel - 1 - self._lag.start] = self._heave_bias
        self._sums = np.empty((n_lag, k))  # per lagged DOF, the thrusts summed as the plan says
        self._sums_col = np.empty((n_lag, 1))  # the same for a demand shared by all vehicles
        self._sum_rows = list(self._sums)
        self._lag_tmp = np.empty((n_lag, k))
        self._m = (np.zeros((n_vel, k)), np.zeros((n_vel, k)))  # h/2 and h times the mean thrust acceleration
        self._m_lag = tuple(m[self._lag] for m in self._m)  # the rows the lag writes (the others stay 0)
        self._wu = np.empty(k)  # (weight·u) for the positions
        self._cr = np.empty((2, k))  # c·(-r, r) for the heading
        self._p = np.empty((2, k))
        self._t1 = np.empty(k)
        self._t2 = np.empty((2, k))
        self._mask = np.empty(k, dtype=bool)
        self._cur = np.empty((2, 2, k)) if current else None  # [ce, cn], [-cn, ce]
        self._body_current = np.zeros((n_vel, k))  # R^T·current per stage: [v_c, u_c, 0, w_c]
        self._body_vu = self._body_current[0:2]
        self._rel = np.empty((n_vel, k))
        self._clip = np.empty((6, k))
        self._plan_h = math.nan
        self._plan: tuple = ()
        self._constrain()

    def _demand_plan(self, names: tuple[str, ...], terms: dict) -> slice:
        """How each lagged DOF's thrusts are summed, and its coefficient (the rows the lag spans).

        A DOF whose thrusters all share one |coefficient| (every DOF of the shipped layout)
        is summed with signs, s = t_a ± t_b ..., and its coefficient goes into the lag's
        factors; otherwise the sum carries the coefficients and the factor is 1. The
        heave sum also carries the buoyancy, as bias / coefficient.
        """
        driven = [i for i, n in enumerate(names) if terms[n]] + [len(names) - 1]  # heave: the buoyancy
        span = slice(min(driven), max(driven) + 1)
        self._sum_ops, coefs = [], []
        for name in names[span]:
            groups: dict[float, list[tuple[int, float]]] = {}
            for j, c in terms[name]:
                groups.setdefault(abs(c), []).append((j, math.copysign(1.0, c)))
            if len(groups) == 1:
                (coef, members), = groups.items()
                sign0 = members[0][1]
                self._sum_ops.append([(1.0, [(j, s * sign0) for j, s in members])])
                coefs.append(coef * sign0)
            else:
                self._sum_ops.append([(c * m[0][1], [(j, s * m[0][1]) for j, s in m]) for c, m in groups.items()])
                coefs.append(1.0)
        self._bias_index = heave = len(coefs) - 1
        self._bias_sum = self._heave_bias / coefs[heave]
        self._coefs = np.array(coefs).reshape(-1, 1)
        return span

    def eta_nu(self) -> tuple[np.ndarray, np.ndarray]:
        """(6, K) copies of η and ν."""
        x = self._vx
        eta = np.zeros((6, self.k))
        nu = np.zeros((6, self.k))
        eta[0], eta[1], eta[2] = x.xy[0], x.xy[1], x.z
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
        sums = self._sums_of(thrust)
        for _ in range(n):
            self._lag_step(sums)
            self._rk4(with_current)
            self._constrain()

    # ---------------------------------------------------------------- per step

    def _make_plan(self, h: float) -> None:
        """The factors for step ``h``: the lag's, and per RK4 stage the scaled drag, buoyancy and weights."""
        decay, weight = lag_factors(self.params.thrusters.time_constant_s, h)
        scalar = np.array  # 0-d arrays (see the module docstring)
        lag = (scalar(0.5 * h * weight), self._coefs * (0.5 * h * (1.0 - weight)), scalar(decay),
               self._coefs * (1.0 - decay))
        stages = []
        for c, position_weight, m in ((0.5 * h, h / 6.0, 0), (0.5 * h, h / 3.0, 0), (h, h / 3.0, 1), (0.5 * h, h / 6.0, 0)):
            # negated drag: g = -c·(lin + quad·|ν_r|)·ν_r + c·mean is then an in-place add
            stages.append((scalar(c), np.array([[-c], [c]]), scalar(position_weight), np.array([[-position_weight],
                           [position_weight]]), -self._quad * c, -self._lin * c, scalar(self._heave_bias * c), self._m[m]))
        self._plan = (lag, tuple(stages))
        self._plan_h = h

    def _sums_of(self, thrust: np.ndarray) -> np.ndarray:
        """The saturated thrusts summed per lagged DOF (``_demand_plan``), (n, K), or (n, 1) for one shared demand."""
        lim = self._limit_n
        if thrust.ndim == 1:  # one demand for all: plain floats, then a column
            t = [min(max(d, -lim), lim) if d == d else d for d in thrust.tolist()]
            col = self._sums_col
            for row, ops in enumerate(self._sum_ops):
                col[row, 0] = sum(coef * sum(sign * t[j] for j, sign in members) for coef, members in ops)
            col[self._bias_index, 0] += self._bias_sum
            return col
        if not (np.maximum.reduce(thrust, axis=None) <= lim and np.minimum.reduce(thrust, axis=None) >= -lim):
            thrust = np.clip(thrust, -lim, lim, out=self._clip)  # NaN fails the check too, and the clip keeps it
        t1 = self._t1
        for row, ops in zip(self._sum_rows, self._sum_ops):
            for n_op, (coef, members) in enumerate(ops):
                target = row if n_op == 0 else t1
                (j0, _), *rest = members
                if rest:
                    (j1, s1), *rest = rest
                    (np.add if s1 > 0 else np.subtract)(thrust[j0], thrust[j1], target)
                    for j, s in rest:
                        (np.add if s > 0 else np.subtract)(target, thrust[j], target)
                else:
                    np.copyto(target, thrust[j0])
                if coef != 1.0:
                    target *= coef
                if n_op:
                    row += target
            if not ops:
                row.fill(0.0)
        if self._bias_sum:
            self._sum_rows[self._bias_index] += self._bias_sum
        return self._sums

    def _set_current(self, current: np.ndarray) -> None:
        """ν_r = ν - R^T·current: [v_c, u_c] = cos ψ·[ce, cn] + sin ψ·[-cn, ce]; w_c = cd."""
        cn, ce, cd = current
        cur = self._cur
        np.copyto(cur[0, 0], ce)
        np.copyto(cur[0, 1], cn)
        np.negative(cn, out=cur[1, 0])
        np.copyto(cur[1, 1], ce)
        np.copyto(self._body_current[-1], cd)

    def _lag_step(self, sums: np.ndarray) -> None:
        """First-order lag over the step: (h/2 and h) × the mean acceleration over it, and its value at the end.

        mean = (1 - weight)·demand + weight·accel, end = decay·accel + (1 - decay)·demand,
        with demand = coef·sums (buoyancy included).
        """
        alpha, beta, decay, gamma = self._plan[0]
        accel, tmp = self._accel, self._lag_tmp
        m_half, m_full = self._m_lag
        np.multiply(accel, alpha, m_half)
        accel *= decay
        if sums.shape[1] == 1:
            m_half += beta * sums
            accel += gamma * sums
        else:
            np.multiply(sums, beta, tmp)
            m_half += tmp
            np.multiply(sums, gamma, tmp)
            accel += tmp
        np.add(m_half, m_half, m_full)

    # ---------------------------------------------------------------- RK4

    def _rk4(self, with_current: bool) -> None:
        x, acc, g, st = self._vx, self._vacc, self._vg, self._vst
        stage1, stage2, stage3, stage4 = self._plan[1]
        derivative = self._derivative
        derivative(x, acc, stage1, with_current)  # acc = g1
        np.add(x.dyn, acc.dyn, st.dyn)  # s2
        derivative(st, g, stage2, with_current)
        g.dyn.__iadd__(x.dyn)  # s3 (in place: two streams, not three)
        acc.dyn.__iadd__(g.dyn)
        acc.dyn.__iadd__(g.dyn)
        derivative(g, st, stage3, with_current)
        st.dyn.__iadd__(x.dyn)  # s4
        acc.dyn.__iadd__(st.dyn)
        derivative(st, g, stage4, with_current)
        acc.dyn.__iadd__(g.dyn)
        np.multiply(acc.dyn, _THIRD, x.dyn)  # (g1 + 2·s3 + s4 + g4)/3

    def _derivative(self, s: SimpleNamespace, g: SimpleNamespace, stage: tuple, with_current: bool) -> None:
        """g = c·ds/dt for the rows past x, y; x, y += weight·(dx/dt, dy/dt) (they feed nothing back)."""
        c, c_signed, weight, weight_signed, quad, lin, bias, m = stage
        x = self._vx
        wu, p = self._wu, self._p
        np.multiply(s.u, weight, wu)
        np.multiply(s.cs, wu, p)  # weight·u·(cos ψ, sin ψ)
        if self._sway:
            t2 = self._t2
            np.multiply(weight_signed, s.v, t2)
            np.multiply(s.sc, t2, t2)  # weight·v·(-sin ψ, cos ψ)
            p += t2
        x.xy.__iadd__(p)
        cr = self._cr
        np.multiply(c_signed, s.r, cr)
        np.multiply(s.sc, cr, g.cs)  # c·r·(-sin ψ, cos ψ)
        np.multiply(s.w, c, g.z)
        if with_current:
            rel, vu, cur, t2 = self._rel, self._body_vu, self._cur, self._t2
            np.multiply(cur[0], s.c, vu)
            np.multiply(cur[1], s.s, t2)
            vu += t2
            np.subtract(s.vel, self._body_current, rel)
        else:
            rel = s.vel
        out = g.vel
        np.abs(rel, out)
        out *= quad
        out += lin
        out *= rel  # -c·(lin + quad·|ν_r|)·ν_r
        out += m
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
