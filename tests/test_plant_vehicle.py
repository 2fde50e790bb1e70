"""The Vehicle object: stepping, sub-stepping, the thrust lag, truth, bad input."""

from __future__ import annotations

import math

import pytest

from cuv_hil.config import with_overrides
from cuv_hil.errors import UserError
from cuv_hil.plant.environment import still_water
from cuv_hil.plant.sixdof import SixDofDynamics
from cuv_hil.plant.vehicle import Vehicle
from plant_helpers import MS, PARAMS, run

FULL = 42.55


def test_one_long_step_is_the_same_as_many_short_ones():
    """GIVEN a 4 ms step WHEN compared with four 1 ms steps THEN the state is bit-identical (same RK4 sub-steps)."""
    a = run((FULL, 20.0, 3, 3, 3, 3), 2.0, dt_ns=4 * MS)[-1]
    b = run((FULL, 20.0, 3, 3, 3, 3), 2.0, dt_ns=MS)[-1]
    assert a == b


def test_a_step_not_a_multiple_of_the_rk4_step_is_split_evenly():
    """GIVEN 2.5 ms steps (three RK4 sub-steps of 0.833 ms) THEN the result matches 1 ms steps to RK4 accuracy."""
    a = run((FULL, 20.0, 3, 3, 3, 3), 5.0, dt_ns=2_500_000)[-1]
    b = run((FULL, 20.0, 3, 3, 3, 3), 5.0, dt_ns=MS)[-1]
    assert a.t_ns == b.t_ns
    assert max(abs(p - q) for p, q in zip(a.eta + a.nu, b.eta + b.nu)) < 1e-7  # below a micrometre


def test_thrust_lag_is_first_order_with_the_configured_time_constant():
    """GIVEN a step demand WHEN one time constant passes THEN the delivered thrust is 1 - 1/e of it."""
    tau_s = PARAMS.thrusters.time_constant_s
    out = run((FULL, -FULL, 10.0, 0, 0, 0), tau_s, every_s=tau_s)
    assert out[-1].thrust_n[0] == pytest.approx(FULL * (1 - math.exp(-1)), rel=1e-9)
    assert out[-1].thrust_n[1] == pytest.approx(-FULL * (1 - math.exp(-1)), rel=1e-9)
    assert out[-1].thrust_n[2] == pytest.approx(10.0 * (1 - math.exp(-1)), rel=1e-9)
    instant = with_overrides(PARAMS, {"thrusters.time_constant_s": 0.0})
    assert run((FULL, 0, 0, 0, 0, 0), 0.001, params=instant)[-1].thrust_n[0] == FULL


def test_demand_beyond_full_thrust_is_saturated():
    out = run((500.0, -500.0, 0, 0, 0, 0), 2.0)[-1]
    assert out.thrust_n[0] == pytest.approx(FULL, rel=1e-6) and out.thrust_n[1] == pytest.approx(-FULL, rel=1e-6)


def test_truth_nu_dot_is_the_derivative_at_the_state():
    """GIVEN a run WHEN ν̇ of truth is compared with the finite difference of ν THEN they agree."""
    v = Vehicle(PARAMS, "sixdof", still_water(), eta0=(0, 0, 5, 0.1, 0.05, 0), nu0=(0.2, 0.0, 0.0, 0.0, 0.0, 0.1))
    for _ in range(500):
        v.step((FULL, 20.0, 3, 3, 3, 3), MS)
    t0 = v.truth()
    v.step((FULL, 20.0, 3, 3, 3, 3), MS)
    t1 = v.truth()
    for i in range(6):
        fd = (t1.nu[i] - t0.nu[i]) / 1e-3
        assert fd == pytest.approx(0.5 * (t0.nu_dot[i] + t1.nu_dot[i]), abs=1e-6)
    assert t1.t_ns == t0.t_ns + MS and v.truth() is t1  # cached until the next step


def test_still_water_truth_is_the_model_derivative_bit_for_bit():
    """GIVEN still water and v = 0 (the sway-free stepper and derivative) THEN truth's ν̇ is the full model's, exactly."""
    v = Vehicle(PARAMS, "decoupled", still_water(), eta0=(0, 0, 0.3, 0, 0, -0.4))
    dyn = v.dynamics
    for _ in range(3000):  # turning, rising to the surface and floating there
        v.step((FULL, 10.0, -20.0, -20.0, -20.0, -20.0), MS)
        t = v.truth()
        x = dyn.state_from(t.eta, t.nu)
        assert t.nu_dot == dyn.nu_of(dyn.constrain_rate(x, dyn.derivative(x, dyn.force(t.thrust_n), t.current_ned_mps)))
    assert t.eta[2] == 0.0 and t.nu[1] == 0.0


def test_dynamics_by_name_or_object_and_start_above_the_surface_clamped():
    by_name = Vehicle(PARAMS, "sixdof", still_water(), eta0=(0, 0, -1.0, 0, 0, 0), nu0=(0, 0, -0.5, 0, 0, 0))
    by_object = Vehicle(PARAMS, SixDofDynamics(PARAMS), still_water(), t0_ns=7)
    assert by_name.truth().eta[2] == 0.0 and by_name.truth().nu[2] == 0.0
    assert by_object.truth().t_ns == 7
    with pytest.raises(UserError, match="unknown"):
        Vehicle(PARAMS, "nonsense", still_water())


@pytest.mark.parametrize("dt_ns", [0, -5, 1.5])
def test_bad_step_is_refused(dt_ns):
    v = Vehicle(PARAMS, "decoupled", still_water())
    with pytest.raises(ValueError, match="positive integer"):
        v.step((0.0,) * 6, dt_ns)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_thrust_is_refused_and_the_state_kept(bad):
    v = Vehicle(PARAMS, "decoupled", still_water(), eta0=(0, 0, 3, 0, 0, 0))
    v.step((FULL, FULL, 0, 0, 0, 0), MS)
    before = v.truth()
    for position in (0, 5):
        demand = [1.0] * 6
        demand[position] = bad
        with pytest.raises(ValueError, match="finite"):
            v.step(tuple(demand), MS)
    assert v.truth() == before


@pytest.mark.parametrize("eta0, nu0", [((0, 0, float("nan"), 0, 0, 0), (0,) * 6), ((0,) * 6, (0,) * 5)])
def test_bad_initial_state_is_refused(eta0, nu0):
    with pytest.raises(ValueError, match="six finite numbers"):
        Vehicle(PARAMS, "decoupled", still_water(), eta0=eta0, nu0=nu0)
