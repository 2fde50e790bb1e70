"""The simulated vehicle, SITL style: thrust demands in, state out.

``step(thrust_demand_n, dt_ns)`` holds the demands and the current over dt, splits dt
into equal RK4 steps no longer than ``params.integrator.dt_s``, and per RK4 step:
lags the thrusts (first order; the step's mean thrust is held, see
``thrusters.lag_factors``), maps them to the model's generalised force, integrates the
injected dynamics model and applies the surface boundary. The current advances once
per ``step``. ``truth()`` reports the state with ν̇ evaluated at it.

The lag's mean, the force map and the RK4 step are one generated function
(``integrator.rk4_lagged``), and ``truth()``'s derivative takes the thrusts directly
(``codegen.compile_derivative_of_thrust``): the same arithmetic as calling the force map,
then the stepper or the derivative, without the calls and tuples in between, which in
CPython cost more than the model's own arithmetic.
"""

from __future__ import annotations

import math

from cuv_hil.plant.dynamics import Dynamics, make_dynamics
from cuv_hil.plant.environment import Environment
from cuv_hil.plant.codegen import compile_derivative_of_thrust, compile_truth_parts, frozen_constructor
from cuv_hil.plant.integrator import rk4_lagged
from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.state import Truth, Vec6
from cuv_hil.plant.thrusters import lag_factors, max_thrust_n

_ZERO6: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_TRUTH = frozen_constructor(Truth)  # a Truth per step: without the frozen __init__, half the cost


class Vehicle:
    __slots__ = ("params", "dynamics", "environment", "_t_ns", "_x", "_thrust", "_limit_n", "_rk4", "_rk4_zero",
                 "_zero_index", "_f_of_thrust", "_f_zero", "_parts", "_parts_zero", "_constrain", "_plans", "_truth")

    def __init__(
        self,
        params: VehicleParams,
        dynamics: Dynamics | str,
        environment: Environment,
        t0_ns: int = 0,
        *,
        eta0: Vec6 = _ZERO6,
        nu0: Vec6 = _ZERO6,
    ) -> None:
        self.params = params
        if isinstance(dynamics, str):  # still water needs no water-relative terms: leave them out of the model
            dynamics = make_dynamics(dynamics, params, current=environment.has_current)
        elif environment.has_current and not dynamics.current:
            raise ValueError(f"dynamics {dynamics.name!r} was built for still water (current=False); the environment has a current")
        self.dynamics = dynamics
        self.environment = environment
        self._t_ns = t0_ns
        eta0, nu0 = tuple(map(float, eta0)), tuple(map(float, nu0))
        if len(eta0) != 6 or len(nu0) != 6 or not all(map(math.isfinite, eta0 + nu0)):
            raise ValueError(f"eta0 = {eta0}, nu0 = {nu0}: each must be six finite numbers")
        self._x = self.dynamics.constrain(self.dynamics.state_from(eta0, nu0))
        self._thrust: Vec6 = _ZERO6
        self._limit_n = max_thrust_n(params.thrusters.fit)
        spec, rows = self.dynamics.spec, self.dynamics.force_rows
        self._rk4 = rk4_lagged(spec, rows)
        # while the state's component _zero_index is exactly 0, the cheaper stepper gives the same step
        self._zero_index, zero_spec = self.dynamics.zero_state_spec or (0, None)
        self._rk4_zero = rk4_lagged(zero_spec, rows) if zero_spec is not None else None
        self._f_of_thrust = compile_derivative_of_thrust(spec, rows, f"{spec.name}_of_thrust")
        # the same ν̇ there (the rates of the positions, which no truth reports, may differ in the sign of a zero)
        self._f_zero = compile_derivative_of_thrust(zero_spec, rows, f"{zero_spec.name}_of_thrust") if zero_spec else None
        # below the surface (no rate constraint) truth() takes η, ν and ν̇ from one generated call
        eta_index, nu_index = self.dynamics.ETA_INDEX, self.dynamics.NU_INDEX
        self._parts = compile_truth_parts(spec, rows, eta_index, nu_index, f"{spec.name}_truth")
        self._parts_zero = (compile_truth_parts(zero_spec, rows, eta_index, nu_index, f"{zero_spec.name}_truth")
                            if zero_spec else None)
        self._constrain = self.dynamics.constrain
        self._plans: dict[int, tuple[int, float, float, float, float]] = {}
        self._truth: Truth | None = None

    @property
    def t_ns(self) -> int:
        return self._t_ns

    def step(self, thrust_demand_n: Vec6, dt_ns: int) -> None:
        plan = self._plans.get(dt_ns) or self._plan(dt_ns)
        n, h, decay, weight, dt_s = plan
        d0, d1, d2, d3, d4, d5 = thrust_demand_n
        lim = self._limit_n
        nlim = -lim
        if not (nlim <= d0 <= lim and nlim <= d1 <= lim and nlim <= d2 <= lim and nlim <= d3 <= lim
                and nlim <= d4 <= lim and nlim <= d5 <= lim):  # also false for NaN
            d0, d1, d2, d3, d4, d5 = self._saturated(thrust_demand_n)
        demand = (d0, d1, d2, d3, d4, d5)
        thrust = self._thrust
        constrain, rk4 = self._constrain, self._rk4
        current = self.environment.current_ned_mps
        x = self._x
        if self._rk4_zero is not None and x[self._zero_index] == 0.0:  # stays 0: the model keeps it so
            rk4 = self._rk4_zero
        for _ in range(n):
            x = rk4(x, h, demand, thrust, weight, current)
            if not x[2] >= 0.0:  # above the surface (each model's constrain returns x unchanged at z >= 0)
                x = constrain(x)
            t0, t1, t2, t3, t4, t5 = thrust
            thrust = (d0 + (t0 - d0) * decay, d1 + (t1 - d1) * decay, d2 + (t2 - d2) * decay,
                      d3 + (t3 - d3) * decay, d4 + (t4 - d4) * decay, d5 + (t5 - d5) * decay)
        self._x = x
        self._thrust = thrust
        environment = self.environment
        if environment.varies:  # a call that returns at once costs as much as a fifth of the lag's arithmetic
            environment.advance(dt_s)
        self._t_ns += dt_ns
        self._truth = None

    def truth(self) -> Truth:
        if self._truth is None:
            x = self._x
            current = self.environment.current_ned_mps
            zero = self._f_zero is not None and x[self._zero_index] == 0.0
            if x[2] > 0.0:  # under water: no rate constraint (each model's constrain_rate returns xdot unchanged)
                eta, nu, nu_dot = (self._parts_zero if zero else self._parts)(x, self._thrust, current)
            else:
                dyn = self.dynamics
                xdot = (self._f_zero if zero else self._f_of_thrust)(x, self._thrust, current)
                xdot = dyn.constrain_rate(x, xdot)
                eta, nu = dyn.eta_nu(x)
                nu_dot = dyn.nu_of(xdot)
            self._truth = _TRUTH(self._t_ns, eta, nu, nu_dot, self._thrust, current)
        return self._truth

    def _saturated(self, thrust_demand_n: Vec6) -> Vec6:
        """A thruster gives no more than full duty; a non-finite demand is a caller's bug, not a thrust."""
        if not all(map(math.isfinite, thrust_demand_n)):
            raise ValueError(f"thrust_demand_n = {thrust_demand_n!r}: every thrust must be a finite number")
        lim = self._limit_n
        return tuple(min(max(d, -lim), lim) for d in thrust_demand_n)

    def _plan(self, dt_ns: int) -> tuple[int, float, float, float, float]:
        if not isinstance(dt_ns, int) or dt_ns <= 0:
            raise ValueError(f"dt_ns = {dt_ns!r}: must be a positive integer number of nanoseconds")
        dt_s = dt_ns * 1e-9
        n = max(1, math.ceil(dt_s / self.params.integrator.dt_s - 1e-9))
        h = dt_s / n
        decay, weight = lag_factors(self.params.thrusters.time_constant_s, h)
        plan = (n, h, decay, weight, dt_s)
        if len(self._plans) < 64:  # a loop uses a handful of step lengths; never grow without bound
            self._plans[dt_ns] = plan
        return plan
