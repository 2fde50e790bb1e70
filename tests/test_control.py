"""Control and allocation (§4.3, eq. 29, §2.8): pure parts, then closed loops against the paper's model."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.autopilot import allocation as al
from cuv_hil.autopilot.control import PidState, pid_step
from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.guidance import EllipseTrajectory, PointTarget
from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.params import NavigationParams, PidGains
from cuv_hil.config import load
from surge_yaw_plant import SurgeYawPlant, fly

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "autopilot" / "default.yaml"


@pytest.fixture(scope="module")
def params() -> NavigationParams:
    return load(CONFIG, NavigationParams)


# --------------------------------------------------------------------------- allocation


def test_allocation_round_trip_through_c(params):
    # GIVEN surge forces and yaw moments the two thrusters can make
    a = params.allocation
    (c11, c12), (c21, c22) = al.allocation_matrix(a)
    rng = np.random.default_rng(3)
    for _ in range(200):
        x, n = rng.uniform(-40, 40), rng.uniform(-15, 15)
        # WHEN allocated by C⁻¹ and mapped back by C THEN the same force and moment come out
        hl, hr = al.allocate_horizontal(x, n, a)
        assert c11 * hl + c12 * hr == pytest.approx(x, abs=1e-9)
        assert c21 * hl + c22 * hr == pytest.approx(n, abs=1e-9)


def test_full_thrust_figures(params):
    a = params.allocation
    # THEN 42.55 N a thruster, 34.04 N·m of yaw, no surge headroom left at full yaw (PAPER_NOTES)
    assert al.max_thrust_n(a.fit) == pytest.approx(42.55)
    assert al.max_yaw_nm(a) == pytest.approx(34.04)
    assert al.surge_headroom_n(34.04, a) == pytest.approx(0.0, abs=1e-9)
    assert al.surge_headroom_n(0.0, a) == pytest.approx(85.1)
    # AND with a moment of 10 N·m the headroom keeps both thrusters inside their range
    head = al.surge_headroom_n(10.0, a)
    hl, hr = al.allocate_horizontal(head, 10.0, a)
    assert max(abs(hl), abs(hr)) == pytest.approx(42.55)


def test_inverse_fit_round_trip_and_dead_band(params):
    fit = params.allocation.fit
    # GIVEN thrusts from the smallest served to full WHEN mapped to duty and back by the fit THEN equal
    for thrust in np.concatenate([np.linspace(fit.min_thrust_n, 42.55, 50), -np.linspace(fit.min_thrust_n, 42.55, 50)]):
        duty = al.thrust_to_duty_pct(float(thrust), fit)
        assert al.duty_to_thrust_n(duty, fit) == pytest.approx(thrust, abs=1e-9)
        assert abs(duty) >= fit.offset_n / fit.slope_n_per_pct  # past the dead-band edge (4.6 %)
    # AND duties outside the dead band round-trip too
    for duty in (5.0, 20.0, 100.0, -5.0, -73.0):
        assert al.thrust_to_duty_pct(al.duty_to_thrust_n(duty, fit), fit) == pytest.approx(duty)
    # AND demands below the minimum are off, beyond full are clamped
    assert al.thrust_to_duty_pct(0.5 * fit.min_thrust_n, fit) == 0.0
    assert al.thrust_to_duty_pct(0.0, fit) == 0.0
    assert al.thrust_to_duty_pct(80.0, fit) == 100.0 and al.thrust_to_duty_pct(-80.0, fit) == -100.0
    assert al.duty_to_thrust_n(3.0, fit) == 0.0  # inside the dead band


def test_pwm_map(params):
    a = params.allocation
    pwm = a.pwm
    assert [al.duty_pct_to_pwm_us(d, pwm) for d in (-100.0, 0.0, 100.0, 50.0, 250.0)] == [1100, 1500, 1900, 1700, 1900]
    assert al.duty_pct_to_pwm_us(25.0, pwm, reversed_=True) == 1400
    assert al.duty_pct_to_pwm_us(float("nan"), pwm) == 1500 and al.duty_pct_to_pwm_us(float("-inf"), pwm) == 1100
    # GIVEN six demands WHEN mapped THEN full forward, neutral and full reverse land on the ends
    assert al.thrusts_to_pwm_us((42.55, 0.0, -42.55, 0.01, 100.0, -1.0), a)[:5] == (1900, 1500, 1100, 1500, 1900)


# --------------------------------------------------------------------------- PI and anti-windup


def test_integrator_stays_bounded_under_saturation_and_recovers_at_once():
    gains = PidGains(kp=20.0, ki=2.0, kd=0.0, integral_limit=50.0, output_limit=85.1)
    state = PidState()
    # GIVEN a large constant error that saturates the output for 100 s
    for _ in range(5000):
        r = pid_step(gains, state, 30.0, 0.02)
        state = r.state
    # THEN the output is clamped and the integral did not grow (conditional integration)
    assert r.saturated and r.output == pytest.approx(85.1)
    assert state.integral == pytest.approx(0.0)
    # WHEN the error reverses THEN the output reverses on the next step (no wound-up integral to unwind)
    assert pid_step(gains, state, -1.0, 0.02).output == pytest.approx(-20.0)
    # GIVEN an unsaturated error held long THEN |ki·∫e| stops at integral_limit
    state = PidState()
    for _ in range(10000):
        state = pid_step(gains, state, 1.0, 0.02).state
    assert gains.ki * state.integral == pytest.approx(50.0)


def test_pid_passes_nan_on_without_poisoning_the_integral():
    gains = PidGains(kp=1.0, ki=1.0, kd=0.0, integral_limit=10.0, output_limit=5.0)
    r = pid_step(gains, PidState(integral=2.0), float("nan"), 0.1)
    # THEN NaN is not clamped into a full-scale output (the navigator refuses it) and the integral is kept
    assert math.isnan(r.output) and r.state.integral == 2.0


def test_pid_narrowed_limits_and_derivative_on_rate():
    gains = PidGains(kp=10.0, ki=0.0, kd=5.0, integral_limit=0.0, output_limit=100.0)
    r = pid_step(gains, PidState(), 2.0, 0.01, rate=1.0, lo=-30.0, hi=12.0)
    assert r.unclamped == pytest.approx(15.0) and r.output == pytest.approx(12.0) and r.saturated


# --------------------------------------------------------------------------- closed loops (paper's model)


def test_point_to_point_converges_and_stays_within_a_metre(params):
    # GIVEN the vehicle at the origin, zero yaw, target (−30, −30) (Fig. 6/7), the EKF on clean sensors
    nav = Navigator(params, EkfEstimator(params.ekf, params.depth_filter))
    nav.set_reference(PointTarget(-30.0, -30.0))
    flight = fly(nav, SurgeYawPlant(), 180.0, alloc=params.allocation, imu_hz=50, control_every=1, dvl_every=5)
    t, n, e = flight.arrays()
    d = np.hypot(n + 30.0, e + 30.0)
    # THEN it arrives inside 1 m within 100 s (42.4 m at ≤ 0.55 m/s after a 135° turn) and stays there
    arrival = t[np.argmax(d < 1.0)]
    assert d.min() < 1.0 and arrival < 100.0
    assert d[t >= arrival].max() < 1.0
    assert d[-1] < 0.3


def test_ellipse_is_tracked_with_small_cross_track_error(params):
    # GIVEN Fig. 5: start at the ellipse's centre with zero yaw, follow it five times (clean sensors)
    ep = params.guidance.ellipse
    nav = Navigator(params, EkfEstimator(params.ekf, params.depth_filter))
    nav.set_reference(EllipseTrajectory(ep))
    flight = fly(nav, SurgeYawPlant(), ep.period_s * ep.laps + 30.0, alloc=params.allocation, imu_hz=50,
                 control_every=1, dvl_every=5)
    t, n, e = flight.arrays()
    theta = np.linspace(0.0, math.tau, 4000)
    path_n = ep.centre_north_m + ep.semi_axis_north_m * np.cos(theta)
    path_e = ep.centre_east_m + ep.semi_axis_east_m * np.sin(theta)
    cross = np.array([np.min(np.hypot(path_n - a, path_e - b)) for a, b in zip(n[::10], e[::10])])
    ts = t[::10]
    # THEN after the first lap (the run-in from the centre) the RMS cross-track error is below 0.1 m
    # (measured 0.026 m; the lag behind the moving target is ~0.7 m along the path, not across it)
    laps_2_to_5 = (ts >= ep.period_s) & (ts < ep.period_s * ep.laps)
    assert math.sqrt(np.mean(cross[laps_2_to_5] ** 2)) < 0.1
    assert cross[laps_2_to_5].max() < 0.25
    # AND it holds near the end point afterwards (inside the hold ring the heading is frozen, so a
    # sideways offset from arriving along the path stays: within hold_release_radius_m)
    end_n, end_e = ep.centre_north_m + ep.semi_axis_north_m, ep.centre_east_m
    assert math.hypot(n[-1] - end_n, e[-1] - end_e) < 1.0


def test_speed_cap_is_the_drag_at_the_limit_trimmed_by_the_speed_error(params):
    from cuv_hil.autopilot.control import speed_cap_bounds_n

    p = params.control.speed_limit
    drag = p.drag_linear_kg_s * 0.3 + p.drag_quadratic_kg_m * 0.3**2  # what holds the vehicle at 0.3 m/s
    # AT the limit the cap is the drag there: forward thrust holds the speed, no more
    lo, hi = speed_cap_bounds_n(p, 0.3, 0.3)
    assert hi == pytest.approx(drag) and lo == pytest.approx(-drag - p.kp_n_per_mps * 0.6)
    # below it a little more (it gets there), above it less (it slows); backing up, mirrored
    assert speed_cap_bounds_n(p, 0.3, 0.1)[1] > drag > speed_cap_bounds_n(p, 0.3, 0.5)[1]
    assert speed_cap_bounds_n(p, 0.3, -0.3)[0] == pytest.approx(-drag)
    # far above the limit the cap is a brake (negative); lo < hi always
    lo, hi = speed_cap_bounds_n(p, 0.1, 2.0)
    assert hi < 0.0 and lo < hi
