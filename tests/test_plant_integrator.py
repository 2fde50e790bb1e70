"""RK4: fourth order (error ratio ~16 when the step halves); the unrolled stepper is the reference arithmetic."""

from __future__ import annotations

import math

import pytest

from cuv_hil.plant.decoupled import DecoupledDynamics
from cuv_hil.plant.codegen import DerivativeSpec, compile_derivative_of_thrust
from cuv_hil.plant.integrator import rk4_fused, rk4_lagged, rk4_step
from cuv_hil.plant.sixdof import SixDofDynamics
from cuv_hil.plant.params import load_vehicle

DYN = DecoupledDynamics(load_vehicle())
# Under way at 3 m depth (u, w, r > 0 throughout): |ν|·ν is smooth away from ν = 0, where
# its second derivative jumps and any fixed-step method drops order.
X0 = (0.0, 0.0, 3.0, 0.2, 0.1, 0.0, 0.05, 0.05)
TAU = DYN.force((42.55, 10.0, 5.0, 5.0, 5.0, 5.0))  # a turn while diving
CURRENT = (0.0, 0.0, 0.0)


def run(h: float, t_end: float) -> tuple[float, ...]:
    x = X0
    for _ in range(round(t_end / h)):
        x = rk4_step(DYN.derivative, x, h, TAU, CURRENT)
    return x


def error(x: tuple[float, ...], ref: tuple[float, ...]) -> float:
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(x, ref)))


def test_rk4_is_fourth_order():
    """GIVEN a turning, diving manoeuvre WHEN the step halves THEN the error falls ~16-fold."""
    t_end = 4.0
    ref = run(0.0125, t_end)  # 8x finer than the finest step below
    errors = [error(run(h, t_end), ref) for h in (0.4, 0.2, 0.1)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(14.0 < r < 18.0 for r in ratios), (errors, ratios)


@pytest.mark.parametrize("model", [DecoupledDynamics, SixDofDynamics])
@pytest.mark.parametrize("current", [True, False])
def test_fused_stepper_is_the_same_arithmetic(model, current):
    """GIVEN a model WHEN stepped 200 times by the inlined RK4 and by the textbook one THEN bit-identical states."""
    dyn = model(load_vehicle(), current=current)
    x = dyn.state_from((1.0, -2.0, 3.0, 0.05, -0.03, 0.2), (0.3, 0.02, 0.05, 0.01, -0.02, 0.1))
    tau = dyn.force((42.55, 10.0, 5.0, 4.0, 6.0, 5.0))
    water = (0.1, -0.05, 0.01) if current else (0.0, 0.0, 0.0)
    step = rk4_fused(dyn.spec)
    a = b = x
    for _ in range(200):
        a = rk4_step(dyn.derivative, a, 0.001, tau, water)
        b = step(b, 0.001, tau, water)
    assert a == b


@pytest.mark.parametrize("model", [DecoupledDynamics, SixDofDynamics])
@pytest.mark.parametrize("current", [True, False])
def test_lagged_stepper_and_derivative_of_thrust_are_the_same_arithmetic(model, current):
    """GIVEN a lagging thrust WHEN the force is formed inside the generated code THEN bit-identical to the map + stepper."""
    dyn = model(load_vehicle(), current=current)
    x = dyn.state_from((1.0, -2.0, 3.0, 0.05, -0.03, 0.2), (0.3, 0.02, 0.05, 0.01, -0.02, 0.1))
    demand, thrust = (42.55, -10.0, 5.0, 4.0, -6.0, 5.0), (3.0, 7.5, -1.0, 0.25, 2.0, 0.0)
    water = (0.1, -0.05, 0.01) if current else (0.0, 0.0, 0.0)
    lagged, plain = rk4_lagged(dyn.spec, dyn.force_rows), rk4_fused(dyn.spec)
    of_thrust = compile_derivative_of_thrust(dyn.spec, dyn.force_rows, "f_of_thrust")
    a = b = x
    for i in range(200):
        weight = 0.3 + i * 1e-3
        mean = tuple(d + (t - d) * weight for d, t in zip(demand, thrust))
        a = plain(a, 0.001, dyn.force(mean), water)
        b = lagged(b, 0.001, demand, thrust, weight, water)
        assert of_thrust(b, thrust, water) == dyn.derivative(b, dyn.force(thrust), water)
    assert a == b


def test_sway_free_stepper_is_the_full_one_while_v_is_zero():
    """GIVEN still water and v = 0 WHEN stepped with the sway-free spec THEN the same states as the full one, bit for bit."""
    dyn = DecoupledDynamics(load_vehicle(), current=False)
    index, spec = dyn.zero_state_spec
    assert index == 5 and "v" not in spec.states
    full, free = rk4_lagged(dyn.spec, dyn.force_rows), rk4_lagged(spec, dyn.force_rows)
    a = b = dyn.state_from((1.0, -2.0, 0.02, 0.0, 0.0, -0.3), (0.0,) * 6)
    thrust, surfaced = (0.0,) * 6, 0
    for i in range(3000):  # from rest: ahead and turning up to the surface, then astern and diving
        demand = (40.0, 20.0, -30.0, -30.0, -30.0, -30.0) if i < 2000 else (-30.0, -35.0, 5.0, 5.0, 5.0, 5.0)
        a, b = dyn.constrain(full(a, 0.001, demand, thrust, 0.4, None)), dyn.constrain(free(b, 0.001, demand, thrust, 0.4, None))
        thrust = demand
        surfaced += a[2] == 0.0
        assert a == b
    assert a[5] == 0.0 and surfaced > 100 and a[4] < 0.0
    assert DecoupledDynamics(load_vehicle(), current=True).zero_state_spec is None
    assert SixDofDynamics(load_vehicle(), current=False).zero_state_spec is None


def test_fused_stepper_of_one_state():
    spec = DerivativeSpec(name="decay", states=("y",), inputs=(), prologue=(), body=(), result=("-y",))
    h = 0.1
    # dy/dt = -y: one RK4 step is the 4th-order Taylor polynomial of exp(-h)
    assert rk4_fused(spec)((1.0,), h)[0] == pytest.approx(1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24, abs=1e-15)


def test_spec_checks_its_shape():
    with pytest.raises(ValueError, match="2 results for 1 states"):
        DerivativeSpec(name="bad", states=("y",), inputs=(), prologue=(), body=(), result=("y", "y"))
