"""RK4: fourth order (error ratio ~16 when the step halves); the unrolled stepper is the reference arithmetic."""

from __future__ import annotations

import math

import pytest

from cuv_hil.plant.decoupled import DecoupledDynamics
from cuv_hil.plant.integrator import rk4_step, rk4_stepper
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


def test_unrolled_stepper_is_the_same_arithmetic():
    x = X0
    step = rk4_stepper(8)
    for _ in range(100):
        a = rk4_step(DYN.derivative, x, 0.001, TAU, CURRENT)
        b = step(DYN.derivative, x, 0.001, TAU, CURRENT)
        assert a == b
        x = a


def test_stepper_of_one_state():
    step = rk4_stepper(1, 0)
    # dx/dt = -x: one RK4 step is the 4th-order Taylor polynomial of exp(-h)
    h = 0.1
    assert step(lambda x: (-x[0],), (1.0,), h)[0] == pytest.approx(1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24, abs=1e-15)
