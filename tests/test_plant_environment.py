"""The ocean current: seeded, with the statistics of a first-order Gauss-Markov process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cuv_hil.config import with_overrides
from plant_helpers import environment, run

SIGMA = (0.03, 0.02, 0.005)


def series(seed: int, n: int, dt_s: float = 0.1) -> np.ndarray:
    env = environment(mean=(0.15, 0.05, 0.0), sigma=SIGMA, tau_s=30.0, seed=seed)
    out = []
    for _ in range(n):
        env.advance(dt_s)
        out.append(env.current_ned_mps)
    return np.array(out)


def test_same_seed_same_current_different_seed_different():
    a, b, c = series(7, 500), series(7, 500), series(8, 500)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


def test_same_seed_same_run_of_the_vehicle():
    """GIVEN one seed WHEN a vehicle runs twice in a varying current THEN the runs are identical; another seed differs."""
    def final(seed):
        env = environment(mean=(0.1, 0.0, 0.0), sigma=SIGMA, tau_s=5.0, seed=seed)
        return run((30.0, 25.0, 1, 1, 1, 1), 10.0, environment=env)[-1]
    assert final(3) == final(3)
    assert final(3).eta != final(4).eta


def test_gauss_markov_statistics():
    """GIVEN many independent 100-s records WHEN pooled THEN mean, standard deviation and lag correlation
    match the configured process (sigma, e^(-dt/T))."""
    n_runs, n = 40, 1000
    dt_s, tau_s = 0.1, 30.0
    data = np.concatenate([series(seed, n, dt_s) for seed in range(n_runs)])
    dev = data - np.array([0.15, 0.05, 0.0])
    assert np.abs(dev.mean(axis=0)).max() < 0.01  # 40 x ~3 correlation times: mean known to ~sigma/sqrt(130)
    assert dev.std(axis=0) == pytest.approx(SIGMA, rel=0.15)
    one = series(99, 20000, dt_s)[:, 0] - 0.15
    lag = round(tau_s / dt_s)  # correlation at one time constant: 1/e
    rho = np.corrcoef(one[:-lag], one[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.12)


def test_still_water_has_no_current():
    env = environment()
    env.advance(1.0)
    assert env.current_ned_mps == (0.0, 0.0, 0.0)


def test_fleet_currents_have_the_same_statistics_and_are_seeded():
    """GIVEN a fleet of 2000 currents WHEN advanced THEN each column is the Gauss-Markov process of the config."""
    from cuv_hil.plant.environment import FleetEnvironment
    from cuv_hil.plant.params import EnvironmentParams

    params = EnvironmentParams.model_validate(
        {"current": {"mean_ned_mps": (0.15, 0.05, 0.0), "sigma_ned_mps": SIGMA, "time_constant_s": 30.0}}
    )
    fleet = FleetEnvironment(params, np.random.default_rng(5), 2000)
    start = np.array(fleet.current_ned_mps)
    for _ in range(300):  # 30 s: one time constant
        fleet.advance(0.1)
    end = np.array(fleet.current_ned_mps)
    dev = end - np.array([[0.15], [0.05], [0.0]])
    assert np.abs(dev.mean(axis=1)).max() < 0.003
    assert dev.std(axis=1) == pytest.approx(SIGMA, rel=0.1)
    rho = np.corrcoef(start[0], end[0])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.06)
    with pytest.raises(ValueError):
        fleet.current_ned_mps[0, 0] = 1.0  # the caller cannot change the fleet's current behind its back
    again = FleetEnvironment(params, np.random.default_rng(5), 2000)
    for _ in range(300):
        again.advance(0.1)
    assert np.array_equal(np.array(again.current_ned_mps), end)


def test_fleet_current_drives_the_batched_vehicles():
    """GIVEN a fleet in a varying current, no thrust WHEN run 20 s THEN each vehicle drifts its own way."""
    from cuv_hil.plant.batched import BatchedDecoupled
    from cuv_hil.plant.environment import FleetEnvironment
    from cuv_hil.plant.params import EnvironmentParams, load_vehicle

    params = EnvironmentParams.model_validate(
        {"current": {"mean_ned_mps": (0.0, 0.0, 0.0), "sigma_ned_mps": (0.2, 0.2, 0.0), "time_constant_s": 100.0}}
    )
    k = 4
    water = FleetEnvironment(params, np.random.default_rng(2), k)
    eta0 = np.zeros((6, k))
    eta0[2] = 5.0
    coarse = with_overrides(load_vehicle(), {"integrator.dt_s": 0.01})  # a 10 ms RK4 step is ample for a drift
    fleet = BatchedDecoupled(coarse, eta0, np.zeros((6, k)), current=water.has_current)
    hold = np.array([0.0, 0.0, 1.25, 1.25, 1.25, 1.25])  # verticals balance the buoyancy, no horizontal thrust
    for _ in range(200):
        fleet.step(hold, 100_000_000, water.current_ned_mps)
        water.advance(0.1)
    eta, _ = fleet.eta_nu()
    drift = np.hypot(eta[0], eta[1])
    assert (drift > 0.2).all() and len({round(d, 3) for d in drift}) == k
