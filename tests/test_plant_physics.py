"""Physics of the plant as scenarios, with physical tolerances, for both dynamics models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cuv_hil.config import with_overrides
from cuv_hil.plant.params import mass_matrix
from plant_helpers import PARAMS, environment, run

MODELS = ("decoupled", "sixdof")
FULL = 42.55
NEUTRAL = with_overrides(PARAMS, {"rigid_body.net_buoyancy_n": 0.0})


def kinetic_energy_j(truth, params) -> float:
    nu = np.array(truth.nu)
    return 0.5 * float(nu @ mass_matrix(params) @ nu)


def mechanical_energy_j(truth, params) -> float:
    """Kinetic (mass-matrix norm) + potential of weight and buoyancy: (B - W)·z + B·z_B·cos φ·cos θ."""
    rb = params.rigid_body
    buoyancy_n = rb.mass_kg * params.gravity_mps2 + rb.net_buoyancy_n
    _, _, z, phi, theta, _ = truth.eta
    potential = rb.net_buoyancy_n * z + buoyancy_n * rb.centre_of_buoyancy_m[2] * math.cos(phi) * math.cos(theta)
    return kinetic_energy_j(truth, params) + potential


def down_ned(truth, vec) -> float:
    """The NED-down component of a body vector (row 3 of R(Θ))."""
    _, _, _, phi, theta, _ = truth.eta
    return -math.sin(theta) * vec[0] + math.cos(theta) * (math.sin(phi) * vec[1] + math.cos(phi) * vec[2])


def test_terminal_surge_speed_is_0_549():
    """GIVEN both horizontal thrusters at 100 % WHEN held for 20 s THEN u -> 0.549 m/s (PAPER_NOTES)."""
    last = run((FULL, FULL, 0, 0, 0, 0), 20.0)[-1]
    assert last.nu[0] == pytest.approx(0.549, abs=0.002)
    assert abs(last.nu_dot[0]) < 1e-6


def test_terminal_yaw_rate_is_0_332():
    """GIVEN full differential thrust WHEN held for 20 s THEN r -> 0.332 rad/s and the vehicle turns on the spot."""
    last = run((FULL, -FULL, 0, 0, 0, 0), 20.0)[-1]
    assert last.nu[5] == pytest.approx(0.332, abs=0.001)
    assert math.hypot(last.eta[0], last.eta[1]) < 1e-9


@pytest.mark.parametrize("model", MODELS)
def test_decays_to_rest_without_thrust(model):
    """GIVEN a vehicle moving and turning WHEN the thrust stops THEN it comes to rest (no current, neutral buoyancy)."""
    last = run((0,) * 6, 60.0, model=model, params=NEUTRAL, nu0=(0.5, 0.1, 0.1, 0.0, 0.0, 0.3))[-1]
    assert max(abs(c) for c in last.nu) < 0.01


@pytest.mark.parametrize("model", MODELS)
def test_positive_yaw_moment_turns_the_bow_to_starboard(model):
    """GIVEN HL (port) stronger than HR, heading north WHEN run THEN r > 0, ψ grows and the track bends east (y > 0)."""
    out = run((FULL, 10.0, 0, 0, 0, 0), 5.0, model=model, params=NEUTRAL)[-1]
    assert out.nu[5] > 0.05 and out.eta[5] > 0.2
    assert out.eta[1] > 0.05 and out.eta[0] > 0.3


@pytest.mark.parametrize("model", MODELS)
def test_mirrored_thrust_gives_mirrored_motion(model):
    """GIVEN HL/HR thrusts swapped WHEN run THEN x, z, u match and y, ψ, r change sign."""
    a = run((FULL, 10.0, 2, 2, 2, 2), 15.0, model=model)[-1]
    b = run((10.0, FULL, 2, 2, 2, 2), 15.0, model=model)[-1]
    assert b.eta[0] == pytest.approx(a.eta[0], abs=1e-9)
    assert b.eta[2] == pytest.approx(a.eta[2], abs=1e-9)
    assert b.nu[0] == pytest.approx(a.nu[0], abs=1e-9)
    assert b.eta[1] == pytest.approx(-a.eta[1], abs=1e-9)
    assert b.eta[5] == pytest.approx(-a.eta[5], abs=1e-9)
    assert b.nu[5] == pytest.approx(-a.nu[5], abs=1e-9)
    assert abs(a.eta[1]) > 1.0  # the test would see a sign error


@pytest.mark.parametrize("model", MODELS)
def test_surfaces_with_vertical_thrusters_off_and_floats_there(model):
    """GIVEN 2 m deep, no thrust WHEN 120 s pass THEN the buoyancy brings it to z = 0, where it stays at rest."""
    out = run((0,) * 6, 120.0, model=model, eta0=(0, 0, 2.0, 0, 0, 0), every_s=1.0)
    depths = [t.eta[2] for t in out]
    assert all(b <= a + 1e-12 for a, b in zip(depths, depths[1:]))  # rises monotonically
    assert min(depths) == 0.0 and depths[-1] == 0.0
    last = out[-1]
    assert abs(down_ned(last, last.nu)) < 1e-12  # floating: no vertical motion,
    assert -1e-9 <= down_ned(last, last.nu_dot) < 1e-4  # no acceleration up through the surface
    assert 0.03 < -min(t.nu[2] for t in out) < 0.08  # rises at the few cm/s that ~5 N of buoyancy gives


@pytest.mark.parametrize("model", MODELS)
def test_the_surface_stops_a_vehicle_driven_up(model):
    """GIVEN full upward vertical thrust WHEN it reaches the surface THEN z never goes negative."""
    out = run((0, 0, -FULL, -FULL, -FULL, -FULL), 10.0, model=model, eta0=(0, 0, 1.0, 0, 0, 0), every_s=0.01)
    assert min(t.eta[2] for t in out) == 0.0
    assert out[-1].eta[2] == 0.0 and abs(down_ned(out[-1], out[-1].nu)) < 1e-12
    assert down_ned(out[-1], out[-1].nu_dot) >= -1e-9  # held by the surface, not accelerating up through it
    # driven down again it dives
    dive = run((0, 0, FULL, FULL, FULL, FULL), 2.0, model=model, eta0=(0, 0, 0.0, 0, 0, 0))[-1]
    assert dive.eta[2] > 0.2


@pytest.mark.parametrize("model", MODELS)
def test_energy_is_never_created_without_thrust_or_current(model):
    """GIVEN a tumbling vehicle, no thrust, no current WHEN it moves THEN kinetic + potential energy never grows."""
    out = run((0,) * 6, 30.0, model=model, eta0=(0, 0, 10.0, 0.2, -0.15, 0.5),
              nu0=(0.6, -0.2, 0.3, 0.4, -0.3, 0.5), every_s=0.01)
    energies = [mechanical_energy_j(t, PARAMS) for t in out]
    assert all(b <= a + 1e-9 for a, b in zip(energies, energies[1:]))
    assert energies[-1] < 0.5 * energies[0] + 0.5 * min(energies)  # and it does dissipate


@pytest.mark.parametrize("model", MODELS)
def test_kinetic_energy_never_grows_with_neutral_buoyancy(model):
    out = run((0,) * 6, 20.0, model=model, params=NEUTRAL, nu0=(0.6, -0.2, 0.3, 0.0, 0.0, 0.5), every_s=0.01)
    energies = [kinetic_energy_j(t, NEUTRAL) for t in out]
    assert all(b <= a + 1e-12 for a, b in zip(energies, energies[1:]))


@pytest.mark.parametrize("model", MODELS)
def test_current_carries_a_vehicle_without_thrust(model):
    """GIVEN a 0.2 m/s current from the west, no thrust WHEN 60 s pass THEN the vehicle drifts east at ~0.2 m/s."""
    env = environment(mean=(0.0, 0.2, 0.0))
    out = run((0,) * 6, 60.0, model=model, params=NEUTRAL, environment=env, every_s=1.0)
    ve = (out[-1].eta[1] - out[-11].eta[1]) / 10.0
    assert ve == pytest.approx(0.2, abs=0.005)
    assert out[-1].current_ned_mps == (0.0, 0.2, 0.0)


def test_vehicle_under_way_against_a_current_makes_less_ground_speed():
    """GIVEN full thrust north into a 0.2 m/s southward current THEN the speed over ground is ~0.549 - 0.2."""
    out = run((FULL, FULL, 0, 0, 0, 0), 30.0, params=NEUTRAL, environment=environment(mean=(-0.2, 0.0, 0.0)))
    assert out[-1].nu[0] == pytest.approx(0.549 - 0.2, abs=0.003)
