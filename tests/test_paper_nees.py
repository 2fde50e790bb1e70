"""The NEES finding of docs/paper.md: the EKF is consistent on a truth drawn from its own model, and
u̇ reads 1/(2 − K) (≈ 0.5) on a truth whose acceleration does not move, as Fig. 3's run after its start."""

from __future__ import annotations

import numpy as np
import pytest

from cuv_hil.analysis.paper import consistency, nees_model

SEEDS = range(1, 9)
DURATION_S = 15.0
U_DOT = 1 + consistency.STATES.index("u̇")  # row of the per-state ratios in a seed's block


def _per_state(truth: str) -> dict[str, float]:
    nav = consistency.navigation("NEES-tuned Q")
    nees = np.stack([nees_model.nees_one_seed(s, DURATION_S, nav, truth) for s in SEEDS])
    t_s = np.arange(nees.shape[-1]) * nees_model.SAMPLE_EVERY * nees_model.TICK_NS * 1e-9
    return consistency.summarise(nees, t_s, consistency.bounds_95(len(SEEDS), 6))["mean_normalised_error_per_state"]


def test_on_its_own_model_the_filter_is_consistent_in_the_acceleration():
    # the truth's u̇ is a random walk of Q_u̇ per 4 ms tick, as eq. (25) says: a filter that applies Q per
    # step right reads ~1 (8 seeds × 100 nearly independent samples: ±0.1); a Q c times too large reads
    # (1 + c)/(2c) for K ≪ 1: per second taken for per step (c = 250 or 1/250) fails this, twice (0.75) only just
    assert _per_state("model truth")["u̇"] == pytest.approx(1.0, abs=0.2)


def test_a_still_acceleration_reads_one_over_two_minus_k():
    nav = consistency.navigation("NEES-tuned Q")
    q = nav.ekf.process_noise_diag[5] * nees_model.TICK_NS * 1e-9 / nav.ekf.process_noise_period_s
    predicted = nees_model.constant_truth_ratio(q, nav.ekf.channels.surge_accel.sigma ** 2)
    assert predicted == pytest.approx(0.525, abs=0.001)  # K ≈ 0.095 for Q_u̇ = 1e-4, R = 0.01
    assert _per_state("constant acceleration")["u̇"] == pytest.approx(predicted, abs=0.1)


def test_the_constant_truth_ratio_is_the_scalar_filters_own():
    # a scalar random walk measured directly, run to steady state on a truth that never moves
    q, r = 1e-4, 1e-2
    rng = np.random.default_rng(7)
    x_hat, p, err2, claimed = 0.0, 1.0, [], []
    for k in range(200_000):
        p += q
        gain = p / (p + r)
        x_hat += gain * (np.sqrt(r) * rng.standard_normal() - x_hat)
        p *= 1.0 - gain
        if k > 1000:
            err2.append(x_hat * x_hat)
            claimed.append(p)
    assert np.mean(err2) / np.mean(claimed) == pytest.approx(nees_model.constant_truth_ratio(q, r), rel=0.03)


def test_an_unknown_truth_is_refused():
    with pytest.raises(ValueError, match="truth"):
        nees_model.nees_one_seed(1, 0.1, consistency.navigation("eq. (28) Q"), "wishful")
