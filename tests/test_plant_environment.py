"""The ocean current: seeded, with the statistics of a first-order Gauss-Markov process."""

from __future__ import annotations

import math

import numpy as np
import pytest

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
