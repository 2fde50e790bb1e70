"""The EKF's consistency against a truth drawn from its OWN process model: is the filter right, or the run?

The NEES study (``consistency``) flies Fig. 3's profile, whose surge acceleration decays to ~0 within
5 s and then stays put, while eq. (25) says u̇ is a random walk of Q_u̇ per step. To tell a filter
error (Q mis-scaled for the 4 ms step, a residual or frame mistake) from that mismatch, the same
``EkfEstimator`` is fed two synthetic truths, no plant in between:

* *model truth*: x_{k+1} = f(x_k) + w_k of eq. (25), w ~ N(0, Q·dt/period) per 4 ms tick, with the
  filter's own Q; heading, gyro, accelerometer at 250 Hz and the DVL at 10 Hz with the filter's R.
  A correct filter reads eᵢ²/Pᵢᵢ ≈ 1 in every state and its ANEES falls in the χ² band.
* *constant acceleration*: the same but u̇ never moves (w on u̇ zero), as on Fig. 3's run after the
  start. For a random-walk model of a state measured directly, with gain K in steady state, a truth
  that does not move leaves an error variance K·R/(2 − K) under a claimed P = K·R: the state reads
  1/(2 − K) (≈ 0.5 for K ≪ 1) however well the filter is built (``constant_truth_ratio``).

The start is drawn from P₀ as in the consistency study's *drawn start*.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import consistency
from cuv_hil.autopilot.ekf import PSI, U, U_DOT, EkfEstimator, process_model
from cuv_hil.autopilot.measurements import HeadingMeasurement, ImuMeasurement, VelocityMeasurement
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.geo import wrap_pi

TRUTHS = ("model truth", "constant acceleration")
TICK_NS = 4_000_000  # the IMU's 250 Hz, the HIL tick
DVL_EVERY = 25  # ticks: the DVL's 10 Hz
SAMPLE_EVERY = 25  # ticks: NEES at 10 Hz, as the consistency study
_STREAM = 0x3EE5  # this study's random stream, apart from the consistency study's


def constant_truth_ratio(q_per_step: float, r: float) -> float:
    """eᵢ²/Pᵢᵢ in steady state of a scalar random walk (Q per step) measured with variance R, on a truth that never moves."""
    p_prior = 0.5 * (q_per_step + math.sqrt(q_per_step * q_per_step + 4.0 * q_per_step * r))
    k = p_prior / (p_prior + r)
    return 1.0 / (2.0 - k)


def nees_one_seed(seed: int, duration_s: float, nav: NavigationParams, truth_kind: str) -> np.ndarray:
    """(7, samples): the NEES and each state's eᵢ²/Pᵢᵢ of one seed against a synthetic truth."""
    if truth_kind not in TRUTHS:
        raise ValueError(f"truth {truth_kind!r}: one of {TRUTHS}")
    ekf = nav.ekf
    rng = np.random.default_rng([seed, _STREAM])
    dt_s = TICK_NS * 1e-9
    q_sigma = np.sqrt(np.asarray(ekf.process_noise_diag, dtype=float) * dt_s / ekf.process_noise_period_s)
    if truth_kind == "constant acceleration":
        q_sigma[U_DOT] = 0.0
    ch = ekf.channels
    s_heading, s_rate, s_dvl, s_accel = (ch.heading.sigma, ch.yaw_rate.sigma, ch.surge_velocity.sigma,
                                         ch.surge_accel.sigma)
    f = EkfEstimator(ekf, nav.depth_filter)
    x = np.asarray(ekf.initial_state, dtype=float) + np.sqrt(np.asarray(ekf.initial_covariance_diag)) * rng.standard_normal(6)
    x[PSI] = wrap_pi(x[PSI])
    ticks = int(round(duration_s * 1e9)) // TICK_NS
    out = np.empty((7, ticks // SAMPLE_EVERY))
    for k in range(ticks):
        if k:  # the truth moves by eq. (25) plus its noise; the filter predicts the same f
            x = process_model(x[:, None], dt_s)[:, 0] + q_sigma * rng.standard_normal(6)
            x[PSI] = wrap_pi(x[PSI])
        t_ns = k * TICK_NS
        n = rng.standard_normal(4)
        f.on_measurement(ImuMeasurement(t_ns, (x[U_DOT] + s_accel * n[0], 0.0, 0.0), (0.0, 0.0, x[1] + s_rate * n[1])))
        f.on_measurement(HeadingMeasurement(t_ns, wrap_pi(x[PSI] + s_heading * n[2])))
        if k % DVL_EVERY == 0:
            f.on_measurement(VelocityMeasurement(t_ns, (x[U] + s_dvl * n[3], 0.0, 0.0)))
        if k % SAMPLE_EVERY == 0 and k // SAMPLE_EVERY < out.shape[1]:
            e = f.filter.x[:, 0] - x
            e[PSI] = wrap_pi(e[PSI])
            P = f.filter.P
            out[0, k // SAMPLE_EVERY] = float(e @ np.linalg.solve(P, e))
            out[1:, k // SAMPLE_EVERY] = e * e / np.diag(P)
    return out


FILTERS = ("eq. (28) Q", "NEES-tuned Q")  # the paper's Q and the one the consistency study ships


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map) -> dict:
    """Every filter of ``FILTERS`` against both truths; the consistency study's band and judging window."""
    seeds = list(range(1, (9 if quick else 51)))
    duration_s = 15.0 if quick else 30.0
    progress(f"nees_model: {len(seeds)} seeds × {duration_s:g} s, synthetic truths, estimator alone")
    columns = [(name, truth) for name in FILTERS for truth in TRUTHS]
    blocks = list(mapper(_one, [(s, duration_s) for s in seeds]))  # each (columns, 7, samples)
    nees = np.stack(blocks)
    n = len(seeds)
    band = consistency.bounds_95(n, len(consistency.STATES))
    t_s = np.arange(nees.shape[-1]) * SAMPLE_EVERY * TICK_NS * 1e-9
    out = {"seeds": n, "duration_s": duration_s, "judged_after_s": consistency.JUDGED_AFTER_S,
           "bounds_95": list(band), "state_bounds_95": list(consistency.bounds_95(n, 1)), "filters": {}}
    for i, (name, truth) in enumerate(columns):
        out["filters"].setdefault(name, {})[truth] = consistency.summarise(nees[:, i], t_s, band)
    for name in FILTERS:
        ekf = consistency.navigation(name).ekf
        out["filters"][name]["predicted u̇ ratio, constant truth"] = constant_truth_ratio(
            ekf.process_noise_diag[U_DOT] * TICK_NS * 1e-9 / ekf.process_noise_period_s, ekf.channels.surge_accel.sigma ** 2)
    out["figures"] = []
    return out


def _one(args: tuple[int, float]) -> np.ndarray:
    seed, duration_s = args
    navs = {name: consistency.navigation(name) for name in FILTERS}
    return np.stack([nees_one_seed(seed, duration_s, navs[name], truth) for name in FILTERS for truth in TRUTHS])
