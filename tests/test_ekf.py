"""The paper's EKF (§3): model, residuals, gating, covariance, health, and the Fig. 4 claim."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.autopilot.ekf import PSI, U, X, Y, DepthFilter, EkfEstimator, process_jacobian, process_model
from cuv_hil.autopilot.guidance import paper_fig3_kinematics
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    PositionFix,
    VelocityMeasurement,
    sample_measurements,
)
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "autopilot" / "default.yaml"
IMU_NS = 4_000_000  # 250 Hz
DVL_EVERY = 25  # 10 Hz


@pytest.fixture(scope="module")
def params() -> NavigationParams:
    return load(CONFIG, NavigationParams)


def feed_still(est: EkfEstimator, steps: int, *, t0_ns: int = 0, heading: float = 0.0, dvl: bool = True) -> int:
    """A vehicle at rest with perfect readings; returns the time stamp of the last step."""
    t = t0_ns
    for k in range(steps):
        t = t0_ns + k * IMU_NS
        est.on_measurement(ImuMeasurement(t, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)))
        est.on_measurement(HeadingMeasurement(t, heading))
        if dvl and k % DVL_EVERY == 0:
            est.on_measurement(VelocityMeasurement(t, (0.0, 0.0, 0.0)))
    return t


# --------------------------------------------------------------------------- model


def test_config_carries_the_papers_numbers(params):
    # GIVEN the default config WHEN loaded THEN R (eq. 27), Q (eq. 28), x̂₀ and P₀ (§3) are the paper's
    ch = params.ekf.channels
    assert (ch.heading.sigma, ch.yaw_rate.sigma, ch.surge_velocity.sigma, ch.surge_accel.sigma) == (0.0489, 0.0401, 1.0, 0.1)
    assert params.ekf.process_noise_diag == (1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-5)
    assert params.ekf.initial_state == (0.0, 0.0, 0.0, 0.0, 0.0, 0.5)
    assert params.ekf.initial_covariance_diag == (1.0,) * 6


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_analytic_jacobian_matches_finite_differences(seed):
    # GIVEN random states (any heading, speeds up to 1 m/s) and sensor periods
    rng = np.random.default_rng(seed)
    x = np.array([[rng.uniform(-3.0, 3.0)], [rng.normal(0, 0.3)], [rng.normal(0, 20)], [rng.normal(0, 20)],
                  [rng.uniform(-1, 1)], [rng.normal(0, 0.5)]])
    dt = float(rng.choice([0.004, 0.1, 0.5]))
    # WHEN the Jacobian of eq. (25) is computed analytically and by central differences
    F = process_jacobian(x, dt)
    h = 1e-6
    numeric = np.empty((6, 6))
    for j in range(6):
        e = np.zeros((6, 1))
        e[j, 0] = h
        numeric[:, j] = ((process_model(x + e, dt) - process_model(x - e, dt)) / (2 * h))[:, 0]
    # THEN they agree to finite-difference accuracy
    np.testing.assert_allclose(F, numeric, atol=1e-7)


def test_process_model_is_pure_and_wraps_heading():
    # GIVEN a state turning across +π WHEN predicted 0.1 s THEN a new array, heading wrapped, input untouched
    x = np.array([[math.pi - 0.01], [0.5], [0.0], [0.0], [0.5], [0.0]])
    before = x.copy()
    out = process_model(x, 0.1)
    assert out is not x
    np.testing.assert_array_equal(x, before)
    assert out[0, 0] == pytest.approx(-math.pi + 0.04)
    assert out[2, 0] == pytest.approx(0.05 * math.cos(math.pi - 0.01))


# --------------------------------------------------------------------------- residuals, gating


def test_heading_residual_is_wrapped_across_pi(params):
    # GIVEN a filter settled at a heading just below +π
    est = EkfEstimator(params.ekf, params.depth_filter)
    t = feed_still(est, 250, heading=math.pi - 0.02)
    assert est.estimate().heading_rad == pytest.approx(math.pi - 0.02, abs=1e-3)
    # WHEN the magnetometer reads just past it, i.e. −π + 0.02 (0.04 rad away the short way)
    for k in range(1, 250):
        est.on_measurement(HeadingMeasurement(t + k * IMU_NS, -math.pi + 0.02))
    # THEN the estimate crossed ±π the short way, no gate rejected it, nothing swung through 0
    assert abs(abs(est.estimate().heading_rad) - math.pi) < 0.03
    assert est.health().rejected["heading"] == 0


def test_gate_rejects_a_ten_sigma_outlier_and_counts_it(params):
    # GIVEN a filter settled at rest with DVL updates
    est = EkfEstimator(params.ekf, params.depth_filter)
    t = feed_still(est, 1000)
    u_before = est.estimate().surge_mps
    s = math.sqrt(est.filter.P[U, U] + params.ekf.channels.surge_velocity.sigma ** 2)
    # WHEN one DVL reading 10 innovation sigmas off arrives
    est.on_measurement(VelocityMeasurement(t, (10.0 * s, 0.0, 0.0)))
    # THEN it is rejected (state unchanged) and counted on its channel, and the filter stays healthy
    assert est.estimate().surge_mps == pytest.approx(u_before, abs=1e-12)
    health = est.health()
    assert health.rejected["surge_velocity"] == 1
    assert health.healthy, health.reason
    # AND a 2-sigma reading is taken
    est.on_measurement(VelocityMeasurement(t, (2.0 * s, 0.0, 0.0)))
    assert est.health().rejected["surge_velocity"] == 1
    assert est.estimate().surge_mps > u_before


def test_far_gps_fix_is_rejected_then_resets_position_after_a_run(params):
    # GIVEN a filter at the origin WHEN fixes 40 m away keep arriving (5 Hz)
    est = EkfEstimator(params.ekf, params.depth_filter)
    t = feed_still(est, 250)
    n = params.ekf.channels.position.reset_after_rejections
    for k in range(n):
        est.on_measurement(PositionFix(t + k * 200_000_000, 40.0, -30.0, 1.5))
        if k < n - 1:
            assert est.estimate().north_m == pytest.approx(0.0, abs=0.5)
    # THEN after the configured run of rejections the position is re-initialised from the fix
    e = est.estimate()
    assert (e.north_m, e.east_m) == (pytest.approx(40.0), pytest.approx(-30.0))
    h = est.health()
    assert h.rejected["position"] == n and h.resets["position"] == 1


def test_non_finite_readings_are_dropped_and_counted(params):
    # GIVEN a settled filter WHEN NaN and inf readings arrive on every channel
    est = EkfEstimator(params.ekf, params.depth_filter)
    t = feed_still(est, 100)
    before = est.estimate()
    est.on_measurement(ImuMeasurement(t + IMU_NS, (math.nan, 0.0, -9.81), (0.0, 0.0, math.inf)))
    est.on_measurement(HeadingMeasurement(t + IMU_NS, math.nan))
    est.on_measurement(VelocityMeasurement(t + IMU_NS, (math.inf, 0.0, 0.0)))
    est.on_measurement(PositionFix(t + IMU_NS, math.nan, 0.0, 1.0))
    est.on_measurement(DepthMeasurement(t + IMU_NS, math.nan))
    # THEN nothing changed, each is counted, the filter is healthy
    assert est.estimate() == before
    h = est.health()
    assert h.invalid == {"heading": 1, "yaw_rate": 1, "surge_velocity": 1, "surge_accel": 1, "position": 1, "depth": 1}
    assert h.healthy


# --------------------------------------------------------------------------- covariance and health


def test_covariance_grows_without_velocity_updates_until_unhealthy(params):
    # GIVEN a filter settled with DVL updates
    est = EkfEstimator(params.ekf, params.depth_filter)
    t = feed_still(est, 500)
    p_uu_aided = est.filter.P[U, U]
    # WHEN the DVL stops and only IMU and heading arrive for 30 s
    t = feed_still(est, 7500, t0_ns=t + IMU_NS, dvl=False)
    # THEN the surge variance grew past its bound and health says which state
    assert est.filter.P[U, U] > 10 * p_uu_aided
    h = est.health()
    assert not h.healthy and "surge_mps sigma" in h.reason
    # AND position variance grows without bound while submerged (eq. 25 never sees a position)
    assert est.filter.P[X, X] > 1.0 and est.filter.P[Y, Y] > 0.5


def test_health_reports_missing_and_stale_inputs_and_nan(params):
    est = EkfEstimator(params.ekf, params.depth_filter)
    # GIVEN nothing measured THEN no estimate, unhealthy
    assert est.estimate() is None and not est.health().healthy
    t = feed_still(est, 10)
    # GIVEN fresh readings THEN healthy; WHEN asked 1 s after the last IMU sample THEN stale
    assert est.health(t).healthy
    stale = est.health(t + 1_000_000_000)
    assert not stale.healthy and "no IMU" in stale.reason
    assert not stale.depth_ok and "no depth" in stale.depth_reason
    # GIVEN a numerical failure in the state THEN the NaN guard reports it
    est.filter.x[X, 0] = math.nan
    assert "not finite" in est.health().reason


# --------------------------------------------------------------------------- Fig. 4


def fig4_run(params: NavigationParams, seed: int, use_velocity: bool, duration_s: float = 90.0) -> float:
    """RMS position error (m) of the Fig. 3 profile run, truth in closed form, noise seeded.

    The accelerometer carries a constant bias drawn per seed (σ 0.05 m/s², *assumed*: a MEMS
    unit after calibration) besides its 0.1 m/s² noise: with white noise alone, integrating the
    accelerometer never drifts and the claim could not be tested. The DVL noise is the paper's 1 m/s.
    """
    rng = np.random.default_rng(seed)
    heading = 0.4  # rad, constant: the run is straight (Fig. 3 is a surge profile)
    bias = rng.normal(0.0, 0.05)
    est = EkfEstimator(params.ekf, params.depth_filter)
    ch = params.ekf.channels
    sq = 0.0
    steps = int(duration_s * 250)
    for k in range(steps + 1):
        t_s = k * 0.004
        accel, speed, dist = paper_fig3_kinematics(t_s)
        t_ns = k * IMU_NS
        est.on_measurement(ImuMeasurement(t_ns, (accel + bias + rng.normal(0, ch.surge_accel.sigma), 0.0, -9.81),
                                          (0.0, 0.0, rng.normal(0, ch.yaw_rate.sigma))))
        est.on_measurement(HeadingMeasurement(t_ns, heading + rng.normal(0, ch.heading.sigma)))
        if use_velocity and k % DVL_EVERY == 0:
            est.on_measurement(VelocityMeasurement(t_ns, (speed + rng.normal(0, ch.surge_velocity.sigma), 0.0, 0.0)))
        e = est.estimate()
        sq += (e.north_m - dist * math.cos(heading)) ** 2 + (e.east_m - dist * math.sin(heading)) ** 2
    return math.sqrt(sq / (steps + 1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fig4_acceleration_and_velocity_beats_acceleration_only(params, seed):
    # GIVEN the Fig. 3 profile (accelerate, then cruise at 0.5 m/s) and one noise realisation
    # WHEN the EKF runs with accelerometer + DVL, and with the accelerometer only
    aided = fig4_run(params, seed, use_velocity=True)
    accel_only = fig4_run(params, seed, use_velocity=False)
    # THEN the velocity-aided position error is smaller (the paper's Fig. 4 (a) vs (b)), and bounded
    assert aided < accel_only
    assert aided < 10.0  # m over 90 s, ~45 m travelled


def test_q_scales_with_the_prediction_step(params):
    # GIVEN eq. (28)'s Q per 4 ms step WHEN one filter predicts 0.1 s once and another 25 x 4 ms
    # THEN the position variance of a still vehicle grows the same (Q is a rate, not per call)
    a = EkfEstimator(params.ekf, params.depth_filter)
    b = EkfEstimator(params.ekf, params.depth_filter)
    a.filter.propagate(0.1)
    for _ in range(25):
        b.filter.propagate(0.004)
    # u, u̇ feed x through F, differently for 1 and 25 steps; heading-rate only through ψ: compare ψ̇
    assert a.filter.P[1, 1] == pytest.approx(b.filter.P[1, 1], rel=1e-12)
    assert a.filter.P[PSI, PSI] > 1.0 and a.filter.P[Y, Y] > 1.0


# --------------------------------------------------------------------------- heave


def test_depth_filter_tracks_a_descent_and_rejects_a_spike(params):
    # GIVEN a vehicle descending at 0.2 m/s, read at 50 Hz with 1 cm noise
    rng = np.random.default_rng(7)
    f = DepthFilter(params.depth_filter)
    for k in range(500):
        t_s = k * 0.02
        f.update(k * 20_000_000, 1.0 + 0.2 * t_s + rng.normal(0, 0.01))
    # THEN after 10 s depth and rate are within a few cm and cm/s of the truth
    assert f.depth_m == pytest.approx(1.0 + 0.2 * 9.98, abs=0.02)
    assert f.rate_mps == pytest.approx(0.2, abs=0.02)
    # WHEN one reading is 1 m off THEN it is rejected and counted
    assert not f.update(500 * 20_000_000, 1.0 + 0.2 * 10.0 + 1.0)
    assert f.rejected == 1 and f.depth_m == pytest.approx(3.0, abs=0.03)


def test_sequential_scalar_updates_equal_filterpys_vector_update(params):
    # GIVEN two copies of a filter in a correlated state (after predictions and some updates)
    from filterpy.kalman import ExtendedKalmanFilter

    est = EkfEstimator(params.ekf, params.depth_filter)
    rng = np.random.default_rng(11)
    for k in range(40):
        est.on_measurement(ImuMeasurement(k * IMU_NS, (0.2, 0.0, -9.81), (0.0, 0.0, 0.05 + rng.normal(0, 0.04))))
        est.on_measurement(HeadingMeasurement(k * IMU_NS, 0.4 + rng.normal(0, 0.05)))
    est.filter.propagate(0.5)
    bare = ExtendedKalmanFilter(dim_x=6, dim_z=4)
    bare.x, bare.P = est.filter.x.copy(), est.filter.P.copy()
    # WHEN eq. (26)'s four measurements are folded in: by filterpy's one vector update, and by ours
    z = np.array([[0.45], [0.06], [0.3], [0.15]])
    H = np.zeros((4, 6))
    H[0, 0] = H[1, 1] = H[2, 4] = H[3, 5] = 1.0
    R = np.diag([0.0489**2, 0.0401**2, 1.0, 0.01])
    bare.update(z, lambda _x: H, lambda x: H @ x, R=R)
    for row, (i, var) in enumerate(((0, R[0, 0]), (1, R[1, 1]), (4, R[2, 2]), (5, R[3, 3]))):
        y, s = est.filter.innovation(i, float(z[row, 0]), var, angular=(i == 0))
        est.filter.update_scalar(i, y, s)
    # THEN the posteriors agree (diagonal R): the sequential form is exact, not an approximation
    np.testing.assert_allclose(est.filter.x, bare.x, atol=1e-12)
    np.testing.assert_allclose(est.filter.P, bare.P, atol=1e-12)


def test_surfacing_for_gps_fixes_bounds_the_position_error(params):
    # GIVEN a 60 s dive on the Fig. 3 profile with a biased accelerometer and the paper's DVL noise,
    # started 5 m from where x̂₀ puts it (at (4, −3) m): an error no measurement under water can see
    rng = np.random.default_rng(5)
    est = EkfEstimator(params.ekf, params.depth_filter)
    heading, bias = 0.4, 0.05

    def step(k: int, fix: bool) -> float:
        t_s, t_ns = k * 0.004, k * IMU_NS
        accel, speed, dist = paper_fig3_kinematics(t_s)
        est.on_measurement(ImuMeasurement(t_ns, (accel + bias + rng.normal(0, 0.1), 0.0, -9.81),
                                          (0.0, 0.0, rng.normal(0, 0.0401))))
        est.on_measurement(HeadingMeasurement(t_ns, heading + rng.normal(0, 0.0489)))
        if k % DVL_EVERY == 0:
            est.on_measurement(VelocityMeasurement(t_ns, (speed + rng.normal(0, 1.0), 0.0, 0.0)))
        north, east = 4.0 + dist * math.cos(heading), -3.0 + dist * math.sin(heading)
        if fix and k % 50 == 0:  # 5 Hz, σ 1.5 m
            est.on_measurement(PositionFix(t_ns, north + rng.normal(0, 1.5), east + rng.normal(0, 1.5), 1.5))
        e = est.estimate()
        return math.hypot(e.north_m - north, e.east_m - east)

    dived = [step(k, fix=False) for k in range(15000)][-1]
    # WHEN it surfaces and gets 10 s of GPS fixes
    surfaced = [step(k, fix=True) for k in range(15000, 17500)]
    # THEN the fixes are taken (no gate rejection) and the error ends below the fixes' own σ
    assert est.health().rejected["position"] == 0
    assert surfaced[-1] < 1.5 and max(surfaced[-250:]) < 1.5
    assert dived > 4.0  # measured: 4.7 m after the dive, 0.64 m after 10 s of fixes


# --------------------------------------------------------------------------- the hot path is filterpy's


def _random_filter(params, seed: int):
    """Our filter in a random correlated state (any heading, P symmetric positive definite)."""
    rng = np.random.default_rng(seed)
    est = EkfEstimator(params.ekf, params.depth_filter)
    a = rng.normal(size=(6, 6))
    est.filter.x = np.array([[rng.uniform(-3, 3)], [rng.normal(0, 0.3)], [rng.normal(0, 20)], [rng.normal(0, 20)],
                             [rng.uniform(-1, 1)], [rng.normal(0, 0.5)]])
    est.filter.P = a @ a.T + np.eye(6)
    return est.filter, rng


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_propagate_is_eq25_and_filterpys_covariance_step_bit_for_bit(params, seed):
    # GIVEN a filter in a random state
    f, rng = _random_filter(params, seed)
    x, P = f.x.copy(), f.P.copy()
    dt = float(rng.choice([0.004, 0.1]))
    # WHEN it predicts dt ahead
    f.propagate(dt)
    # THEN x = f(x) of eq. (25), F its Jacobian, P = F P Fᵀ + Q as filterpy's predict computes it: the same bits
    F = process_jacobian(x, dt)
    Q = np.diag(np.array(params.ekf.process_noise_diag)) / params.ekf.process_noise_period_s * dt
    np.testing.assert_array_equal(f.x, process_model(x, dt))
    np.testing.assert_array_equal(f.F, F)
    np.testing.assert_array_equal(f.Q, Q)
    np.testing.assert_array_equal(f.P, np.dot(F, P).dot(F.T) + Q)
    # AND the prior is kept, as filterpy keeps it: equal, and not changed by a change of x or P
    np.testing.assert_array_equal(f.x_prior, f.x)
    np.testing.assert_array_equal(f.P_prior, f.P)
    prior = f.P_prior.copy()
    f.P[0, 0] += 1.0
    np.testing.assert_array_equal(f.P_prior, prior)


@pytest.mark.parametrize("index", [PSI, 1, X, 4, 5])
def test_scalar_update_is_filterpys_update_with_a_unit_row(params, index):
    # GIVEN our filter and a bare filterpy one in the same random state
    from filterpy.kalman import ExtendedKalmanFilter

    f, rng = _random_filter(params, 10 + index)
    bare = ExtendedKalmanFilter(dim_x=6, dim_z=1)
    bare.x, bare.P = f.x.copy(), f.P.copy()
    H = np.zeros((1, 6))
    H[0, index] = 1.0
    z, r = float(f.x[index, 0] + rng.normal(0, 0.3)), 0.04
    # WHEN one scalar measurement of that state is folded in: by filterpy's update, and by ours
    bare.update(np.array([[z]]), lambda _x: H, lambda x: H @ x, R=r)
    y, s = f.innovation(index, z, r, angular=False)
    f.update_scalar(index, y, s)
    # THEN state, covariance and filterpy's attributes of the step agree (filterpy: Joseph form)
    d = f.x - bare.x
    d[PSI, 0] = math.remainder(d[PSI, 0], math.tau)  # ours wraps the heading, filterpy does not
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    np.testing.assert_allclose(f.P, bare.P, atol=1e-12)
    np.testing.assert_allclose(f.K, bare.K, rtol=1e-12)
    np.testing.assert_allclose(f.y, bare.y, rtol=1e-12)
    np.testing.assert_allclose(f.S, bare.S, rtol=1e-12)
    np.testing.assert_allclose(f.SI, bare.SI, rtol=1e-12)
    assert f.log_likelihood == pytest.approx(bare.log_likelihood, rel=1e-9)
    np.testing.assert_array_equal(f.x_post, f.x)
    np.testing.assert_array_equal(f.P_post, f.P)
    assert f.x.shape == (6, 1) and f.P.shape == (6, 6) and f.K.shape == (6, 1) and f.S.shape == (1, 1)


def _numpy_scalar_update(x: np.ndarray, P: np.ndarray, index: int, y: float, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The unit-row update as NumPy code writes it (K = P[:, i]·(1/s); x += K y; P −= P[:, i] Kᵀ)."""
    col = P[:, index].copy()
    gain = col * (1.0 / s)
    x = x.copy()
    x[:, 0] += gain * y
    if index == PSI:
        x[PSI, 0] = math.remainder(x[PSI, 0], math.tau)
    return x, P - np.multiply.outer(col, gain)


def test_a_long_run_of_updates_gives_the_bits_numpy_gives(params):
    # GIVEN a filter and a NumPy copy of it WHEN 500 predictions and 2000 scalar updates run on both
    f, rng = _random_filter(params, 99)
    x, P = f.x.copy(), f.P.copy()
    for k in range(500):
        F = process_jacobian(x, 0.004)
        x, P = process_model(x, 0.004), np.dot(F, P).dot(F.T) + f._q_per_s * 0.004
        f.propagate(0.004)
        for index in (1, 5, PSI, 4):
            y, s = f.innovation(index, float(rng.normal(0, 0.2)), 0.01, angular=(index == PSI))
            x, P = _numpy_scalar_update(x, P, index, y, s)
            f.update_scalar(index, y, s)
    # THEN every bit agrees: the float path does the same IEEE operations in the same order
    np.testing.assert_array_equal(f.x, x)
    np.testing.assert_array_equal(f.P, P)


def test_an_array_read_from_the_filter_is_its_state_until_the_next_step(params):
    # GIVEN the filter's x and P read as arrays (filterpy's attributes)
    f, _ = _random_filter(params, 5)
    x, P = f.x, f.P
    # WHEN changed in place THEN the filter's next step starts from the changed values
    x[4, 0] = 0.75
    P[4, 4] = 2.0
    assert f.state()[4] == 0.75 and f.covariance()[4 * 7] == 2.0
    f.propagate(0.004)
    assert f.x[4, 0] == pytest.approx(0.75 + 0.004 * f.x[5, 0])
    # AND the arrays handed out before the step are no longer the filter's (filterpy rebinds them too)
    assert f.x is not x and f.P is not P


# --------------------------------------------------------------------------- a HIL_SENSOR tick whole


def _random_samples(seed: int, ticks: int):
    """A 250 Hz stream of sensor samples with everything the fused path must hand back: fields
    missing, NaN and inf, outliers alone and in runs (gate rejections, channel resets), a late
    and a repeated time stamp; DVL and GPS among them. Yields ("sample", s) or ("other", m)."""
    rng = np.random.default_rng(seed)
    t = 1_000_000
    heading = 0.0
    run = 0
    for k in range(ticks):
        t += IMU_NS if k % 97 else -IMU_NS // 2 if k % 2 else 0  # now and then late, or the same time again
        heading = math.remainder(heading + 0.01, math.tau)
        gyro = (0.0, 0.0, 0.05 + float(rng.normal(0, 0.02)))
        accel = (0.1 + float(rng.normal(0, 0.05)), 0.0, -9.81)
        h = heading + float(rng.normal(0, 0.03))
        if k % 101 == 0:
            run = int(rng.integers(1, 90))  # a run of outliers on one channel (a reset after 50)
            channel = int(rng.integers(0, 3))
        if run:
            run -= 1
            if channel == 0:
                gyro = (0.0, 0.0, 5.0)
            elif channel == 1:
                accel = (30.0, 0.0, -9.81)
            else:
                h = math.remainder(heading + math.pi * 0.9, math.tau)
        if k % 41 == 0:
            bad = float(rng.choice([math.nan, math.inf, -math.inf]))
            which = int(rng.integers(0, 4))
            gyro = (0.0, 0.0, bad) if which == 0 else gyro
            accel = (bad, 0.0, -9.81) if which == 1 else accel
            h = bad if which == 2 else h
        imu = k % 31 != 5
        mag = k % 29 != 3
        depth = 2.0 + float(rng.normal(0, 0.01)) if k % 5 == 0 else None
        if depth is not None and k % 45 == 0:
            depth = math.nan
        yield "sample", (t, accel if imu else None, gyro if imu else None, h if mag else None, depth)
        if k % 25 == 0:
            yield "other", VelocityMeasurement(t, (0.5 + float(rng.normal(0, 0.05)), 0.0, 0.0))
        if k % 50 == 0:
            yield "other", PositionFix(t, float(rng.normal(0, 2)), float(rng.normal(0, 2)), 1.5)


def _bits(values) -> list:
    return [struct.pack("d", v) for v in values]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_sensor_sample_is_its_measurements_one_by_one_bit_for_bit(params, seed):
    # GIVEN two estimators, one fed each sample whole and one fed its measurements in turn
    whole, parts = EkfEstimator(params.ekf, params.depth_filter), EkfEstimator(params.ekf, params.depth_filter)
    held = 0
    for kind, item in _random_samples(seed, 3000):
        if kind == "other":
            whole.on_measurement(item)
            parts.on_measurement(item)
            continue
        # WHEN the sample goes in both ways
        n = whole.on_sensor_sample(item)
        measurements = sample_measurements(item)
        for m in measurements:
            parts.on_measurement(m)
        held += n
        # THEN it says how many measurements it held, and the filters agree to the bit at every step
        assert n == len(measurements)
        assert _bits(whole.filter.state()) == _bits(parts.filter.state())
        assert _bits(whole.filter.covariance()) == _bits(parts.filter.covariance())
        assert whole.estimate() == parts.estimate()
    # AND so do the last update's filterpy attributes, the counters and the health
    for name in ("x_post", "P_post", "K", "y", "S", "SI", "x_prior", "P_prior"):
        np.testing.assert_array_equal(getattr(whole.filter, name), getattr(parts.filter, name))
    assert whole.filter.log_likelihood == parts.filter.log_likelihood
    assert whole.late == parts.late > 0
    t_last = whole._t_ns
    assert whole.health(t_last) == parts.health(t_last)
    health = whole.health(t_last)
    assert min(health.rejected[c] for c in ("heading", "yaw_rate", "surge_accel")) > 0
    assert min(health.resets[c] for c in ("heading", "yaw_rate", "surge_accel")) > 0
    assert min(health.invalid[c] for c in ("heading", "yaw_rate", "surge_accel")) > 0 and held > 6000


@pytest.mark.parametrize("predict", [False, True])
def test_the_three_updates_at_once_are_update_gated_three_times(params, predict):
    # GIVEN a filter in a random state, and the same state in a second filter
    for seed in range(30):
        f, rng = _random_filter(params, 200 + seed)
        g, _ = _random_filter(params, 200 + seed)
        f.propagate(0.004)  # (x and P held as floats, as in a run)
        g.propagate(0.004)
        z = [float(f.x[i, 0] + rng.normal(0, 1.0)) for i in (1, 5, PSI)]
        gates = [float(rng.choice([0.5, 2.0, 50.0])) for _ in range(3)]
        # WHEN the three scalars go in at once (after a prediction of dt: the tick's call), and one by one
        # until a gate turns one away
        dt = float(rng.choice([0.004, 0.01]))
        if predict:
            done = f.predict_update_rate_accel_heading(dt, z[0], 0.01, gates[0], z[1], 0.02, gates[1],
                                                       z[2], 0.03, gates[2])
            g.propagate(dt)
            for name in ("x_prior", "P_prior", "F", "Q"):
                np.testing.assert_array_equal(getattr(f, name), getattr(g, name))
        else:
            done = f.update_rate_accel_heading(z[0], 0.01, gates[0], z[1], 0.02, gates[1], z[2], 0.03, gates[2])
        expected = 0
        for (index, variance), zi, gate in zip(((1, 0.01), (5, 0.02), (PSI, 0.03)), z, gates):
            if not g.update_gated(index, zi, variance, gate, index == PSI):
                break
            expected += 1
        # THEN the same number done, and the same bits of the state and of the last update
        assert done == expected
        assert _bits(f.state()) == _bits(g.state()) and _bits(f.covariance()) == _bits(g.covariance())
        if done:
            for name in ("K", "y", "S", "SI", "x_post", "P_post"):
                np.testing.assert_array_equal(getattr(f, name), getattr(g, name))


def test_a_copied_filter_predicts_as_the_original(params):
    # GIVEN a filter that has predicted and updated, and a deep copy of it
    import copy

    f, _ = _random_filter(params, 7)
    f.propagate(0.004)
    f.update_gated(PSI, 0.1, 0.01, 25.0, True)
    g = copy.deepcopy(f)
    # WHEN both predict from a new state THEN the same bits (the copy writes its own F, not the original's)
    for h in (f, g):
        h.x = np.array([[1.0], [0.2], [3.0], [4.0], [0.5], [0.1]])
        h.propagate(0.01)
    np.testing.assert_array_equal(g.F, f.F)
    np.testing.assert_array_equal(g.P, f.P)
    np.testing.assert_array_equal(g.x, f.x)
    assert g.F is not f.F


def test_pose_is_the_estimates_position_and_heading_without_building_it(params):
    # GIVEN a filter fed moving, noisy readings (heading first alone: no estimate yet)
    est = EkfEstimator(params.ekf, params.depth_filter)
    rng = np.random.default_rng(7)
    est.on_measurement(HeadingMeasurement(0, 0.3))
    assert est.pose() is None and est.estimate() is None
    for k in range(1, 400):
        t = k * IMU_NS
        est.on_measurement(ImuMeasurement(t, (0.2 + 0.05 * rng.normal(), 0.0, -9.81), (0.0, 0.0, 0.02 + 0.01 * rng.normal())))
        est.on_measurement(HeadingMeasurement(t, 0.3 + 0.008 * k + 0.01 * rng.normal()))
        if k % DVL_EVERY == 0:
            est.on_measurement(VelocityMeasurement(t, (0.004 * k, 0.0, 0.0)))
        # WHEN the pose is read, before or after the estimate THEN it is the estimate's three values, bit for bit
        pose = est.pose()
        e = est.estimate()
        assert pose == (e.north_m, e.east_m, e.heading_rad) == est.pose()
    assert e.north_m != 0.0 and e.east_m != 0.0
