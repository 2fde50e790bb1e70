"""The general 6-DOF model against the decoupled one, and the model registry."""

from __future__ import annotations

import math

import pytest

from cuv_hil.config import with_overrides
from cuv_hil.errors import UserError
from cuv_hil.plant.decoupled import DecoupledDynamics
from cuv_hil.plant.dynamics import MODELS, make_dynamics
from cuv_hil.plant.sixdof import SixDofDynamics, block_inverse
from cuv_hil.plant.params import mass_matrix
from plant_helpers import PARAMS, environment, run

DIAGONAL = with_overrides(PARAMS, {"sixdof.coriolis": False, "sixdof.off_diagonal": False})


def turning(t_s: float) -> tuple[float, ...]:
    """Surge, then a turn to starboard, then one to port, verticals holding ~constant depth."""
    hl, hr = (42.55, 42.55) if t_s < 10 else (42.55, 15.0) if t_s < 35 else (20.0, 42.55)
    return (hl, hr, 1.25, 1.25, 1.25, 1.25)


@pytest.mark.parametrize("current", [(0.0, 0.0, 0.0), (0.1, -0.15, 0.02)])
def test_diagonal_sixdof_reproduces_the_decoupled_model(current):
    """GIVEN the 6-DOF model with couplings and Coriolis off WHEN both fly the same 60 s turning manoeuvre
    THEN their η and ν agree to 1e-9."""
    a = run(turning, 60.0, model="decoupled", params=DIAGONAL, environment=environment(mean=current), every_s=1.0)
    b = run(turning, 60.0, model="sixdof", params=DIAGONAL, environment=environment(mean=current), every_s=1.0)
    path_m = sum(math.dist(p.eta[:3], q.eta[:3]) for p, q in zip(a, a[1:]))
    assert path_m > 20.0 and max(abs(t.eta[5]) for t in a) > 1.5  # it did go somewhere, turning
    worst = max(abs(p - q) for ta, tb in zip(a, b) for p, q in zip(ta.eta + ta.nu + ta.nu_dot, tb.eta + tb.nu + tb.nu_dot))
    assert worst < 1e-9


def test_coupled_sixdof_departs_but_stays_close():
    """GIVEN the couplings and Coriolis on WHEN the same manoeuvre is flown THEN the tracks part, by less than the
    distance covered: the decoupling assumption is an approximation, not a different vehicle."""
    a = run(turning, 60.0, model="decoupled", every_s=60.0)[-1]
    b = run(turning, 60.0, model="sixdof", every_s=60.0)[-1]
    gap_m = math.hypot(a.eta[0] - b.eta[0], a.eta[1] - b.eta[1])
    assert 0.01 < gap_m < 10.0
    assert abs(b.eta[3]) < 0.2 and abs(b.eta[4]) < 0.2  # roll and pitch stay small: upright-stable


def test_diagonal_switch_removes_the_generated_terms():
    source = SixDofDynamics(DIAGONAL).derivative.source
    assert "h0 =" not in source and "a0 =" not in source  # no Coriolis terms
    full = SixDofDynamics(PARAMS).derivative.source
    assert "h0 =" in full and "a0 =" in full


def test_mass_matrix_inverse_is_exact_per_block():
    m = mass_matrix(PARAMS)
    inv = block_inverse(m)
    assert abs(inv @ m - __import__("numpy").eye(6)).max() < 1e-12
    assert inv[0, 1] == 0.0 and inv[0, 5] == 0.0  # surge is not coupled to sway or yaw by M
    d = block_inverse(mass_matrix(DIAGONAL))
    assert d[0, 0] == 1.0 / 150.3


def test_registry_resolves_names():
    assert set(MODELS) == {"decoupled", "sixdof"}
    assert isinstance(make_dynamics("decoupled", PARAMS), DecoupledDynamics)
    with pytest.raises(UserError, match="unknown; known: decoupled, sixdof"):
        make_dynamics("fourdof", PARAMS)


@pytest.mark.parametrize("model", ["decoupled", "sixdof"])
def test_still_water_build_is_the_same_model_without_the_current_terms(model):
    """GIVEN a model built for still water WHEN run against the full build in zero current THEN identical runs."""
    full, still = make_dynamics(model, PARAMS, current=True), make_dynamics(model, PARAMS, current=False)
    assert "current_ned\n" not in still.derivative.source.split("):", 1)[1] and "cn, ce, cd" not in still.derivative.source
    x = full.state_from((1.0, 2.0, 3.0, 0.1, -0.05, 0.7), (0.3, 0.05, -0.02, 0.01, 0.02, 0.1))
    tau = full.force((30.0, 20.0, 3.0, 2.0, 1.0, 4.0))
    assert full.derivative(x, tau, (0.0, 0.0, 0.0)) == still.derivative(x, tau, (0.0, 0.0, 0.0))


def test_vehicle_refuses_a_still_water_model_in_a_current():
    from cuv_hil.plant.vehicle import Vehicle

    with pytest.raises(ValueError, match="still water"):
        Vehicle(PARAMS, DecoupledDynamics(PARAMS, current=False), environment(mean=(0.1, 0.0, 0.0)))
    # by name the vehicle builds the variant its environment needs
    assert Vehicle(PARAMS, "decoupled", environment(mean=(0.1, 0.0, 0.0))).dynamics.current
    assert not Vehicle(PARAMS, "decoupled", environment()).dynamics.current
