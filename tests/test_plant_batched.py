"""The batched path: K vehicles at once give what K single vehicles give."""

from __future__ import annotations

import numpy as np
import pytest

from cuv_hil.config import with_overrides

from cuv_hil.plant.batched import BatchedDecoupled
from cuv_hil.plant.environment import still_water
from cuv_hil.plant.vehicle import Vehicle
from plant_helpers import MS, PARAMS, environment

K = 5
RNG = np.random.default_rng(11)
ETA0 = np.array([RNG.uniform(-5, 5, K), RNG.uniform(-5, 5, K), [0.0, 0.3, 2.0, 5.0, 0.01],
                 np.zeros(K), np.zeros(K), RNG.uniform(-3, 3, K)])
NU0 = np.array([RNG.uniform(-0.3, 0.5, K), np.zeros(K), [-0.2, 0.1, 0.0, 0.05, -0.1],
                np.zeros(K), np.zeros(K), RNG.uniform(-0.2, 0.2, K)])


def thrust(t_s: float) -> np.ndarray:
    """Per vehicle, changing over time (a demand > full thrust on vehicle 0 checks the saturation)."""
    base = np.array([[60.0, 42.55, 0.0, -20.0, 10.0], [30.0, -10.0, 0.0, -20.0, 42.55]])
    hl, hr = base * (1.0 if t_s < 3 else 0.5)
    vertical = np.array([-40.0, 2.0, 0.0, 10.0, -5.0]) * (1 if t_s < 5 else -1)
    return np.array([hl, hr, vertical, vertical, vertical + 1.0, vertical - 1.0])


@pytest.mark.parametrize("current, dt_ns", [(None, MS), ((0.12, -0.07, 0.01), MS), ((0.12, -0.07, 0.01), 4 * MS)])
def test_batched_equals_single_vehicles(current, dt_ns):
    """GIVEN K vehicles with different starts and thrusts WHEN stepped 7 s batched and one by one
    THEN η and ν agree to 1e-9 (rounding only), through the surface boundary and the saturation."""
    fleet = BatchedDecoupled(PARAMS, ETA0, NU0, current=current is not None)
    env = environment(mean=current) if current is not None else None
    singles = [Vehicle(PARAMS, "decoupled", env or still_water(), eta0=tuple(ETA0[:, i]), nu0=tuple(NU0[:, i]))
               for i in range(K)]
    surfaced = np.zeros(K, dtype=bool)
    for step in range(round(7e9 / dt_ns)):
        demand = thrust(step * dt_ns * 1e-9)
        fleet.step(demand, dt_ns, None if current is None else np.array(current))
        for i, vehicle in enumerate(singles):
            vehicle.step(tuple(demand[:, i].tolist()), dt_ns)
        surfaced |= fleet.eta_nu()[0][2] == 0.0
    eta, nu = fleet.eta_nu()
    for i, vehicle in enumerate(singles):
        truth = vehicle.truth()
        diff = eta[:, i] - truth.eta
        diff[5] = (diff[5] + np.pi) % (2 * np.pi) - np.pi  # the batch reports ψ in (-π, π]
        assert np.abs(diff).max() < 1e-9
        assert np.allclose(nu[:, i], truth.nu, rtol=0, atol=1e-9)
    assert surfaced.sum() >= 2  # the boundary was exercised


@pytest.mark.parametrize("current", [None, (0.1, 0.2, -0.02)])
def test_deep_fleet_with_one_shared_demand_equals_single_vehicles(current):
    """GIVEN K vehicles all well below the surface (the batch skips the surface rules) and one (6,)
    demand for all, turning and diving past saturation WHEN stepped 3 s THEN each equals its single vehicle."""
    k = 3
    eta0 = np.array([[0.0, 1.0, -2.0], [0.0, 0.5, 3.0], [4.0, 6.0, 8.0], np.zeros(k), np.zeros(k), [0.0, 1.0, -2.5]])
    nu0 = np.array([[0.0, 0.2, -0.1], np.zeros(k), [0.0, 0.05, -0.05], np.zeros(k), np.zeros(k), [0.0, 0.1, -0.1]])
    fleet = BatchedDecoupled(PARAMS, eta0, nu0, current=current is not None)
    env = environment(mean=current) if current is not None else None
    singles = [Vehicle(PARAMS, "decoupled", env or still_water(), eta0=tuple(eta0[:, i]), nu0=tuple(nu0[:, i]))
               for i in range(k)]
    for step in range(3000):
        demand = np.array([60.0, 20.0, 3.0, 3.0, -50.0, 3.0]) if step < 1500 else np.array([-10.0, 30.0, 0.0, 0.0, 0.0, 0.0])
        fleet.step(demand, MS, None if current is None else np.array(current))
        for vehicle in singles:
            vehicle.step(tuple(demand.tolist()), MS)
    eta, nu = fleet.eta_nu()
    assert eta[2].min() > 3.0  # never near the surface
    for i, vehicle in enumerate(singles):
        truth = vehicle.truth()
        diff = eta[:, i] - truth.eta
        diff[5] = (diff[5] + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(diff).max() < 1e-9
        assert np.allclose(nu[:, i], truth.nu, rtol=0, atol=1e-9)


def test_per_vehicle_current_and_broadcast_thrust():
    """GIVEN one thrust for all and a different current per vehicle THEN each drifts with its own current."""
    k = 3
    coarse = with_overrides(PARAMS, {"integrator.dt_s": 0.01})  # a 10 ms RK4 step is ample for a slow drift
    fleet = BatchedDecoupled(coarse, np.tile([[0.0], [0.0], [5.0], [0.0], [0.0], [0.0]], (1, k)), np.zeros((6, k)))
    current = np.array([[0.0, 0.1, -0.1], [0.2, 0.0, 0.0], [0.0, 0.0, 0.0]])
    neutral = 1.25  # each vertical balances a quarter of the 5 N buoyancy
    for _ in range(30 * 20):
        fleet.step(np.array([0.0, 0.0, neutral, neutral, neutral, neutral]), 50 * MS, current)
    eta, nu = fleet.eta_nu()
    assert eta[0, 0] == pytest.approx(0.0, abs=1e-9) and eta[1, 0] > 4.0
    assert eta[0, 1] > 2.0 and eta[0, 2] < -2.0
    assert nu[1, 0] == pytest.approx(0.2, abs=0.002) and nu[0, 1] == pytest.approx(0.1, abs=0.002)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="must be"):
        BatchedDecoupled(PARAMS, np.zeros((6, 3)), np.zeros((6, 2)))
    fleet = BatchedDecoupled(PARAMS, np.zeros((6, 2)), np.zeros((6, 2)), current=False)
    with pytest.raises(ValueError, match="shape"):
        fleet.step(np.zeros(5), MS)
    with pytest.raises(ValueError, match="current=False"):
        fleet.step(np.zeros(6), MS, np.zeros(3))
    with pytest.raises(ValueError, match="positive integer"):
        fleet.step(np.zeros(6), 0)
    with pytest.raises(ValueError, match="shape"):
        fleet.step(np.zeros((6, 3)), MS)
    drifting = BatchedDecoupled(PARAMS, np.zeros((6, 2)), np.zeros((6, 2)))
    with pytest.raises(ValueError, match="current_ned_mps"):
        drifting.step(np.zeros(6), MS, np.zeros((3, 5)))
