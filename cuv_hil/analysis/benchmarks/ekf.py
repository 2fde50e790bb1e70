"""The navigation EKF: µs per predict and per update, beside a bare filterpy filter of the same size.

The bare ``ExtendedKalmanFilter(dim_x=6, dim_z=4)`` is measured in the same run (the machine
is shared and noisy: only the ratio is trusted). Its predict is linear (F·x) and its update
one 4-D vector update with a 4×4 inverse; ours is eq. (25)'s nonlinear predict with its
Jacobian, and eq. (26)'s four measurements as sequential gated scalar updates, through the
estimator's public ``on_measurement`` (dispatch, NaN checks, gates and counters included).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.autopilot.ekf import EkfEstimator, process_jacobian
from cuv_hil.autopilot.guidance import PointTarget
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    PositionFix,
    VelocityMeasurement,
)
from cuv_hil.autopilot.modes import Mode
from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load

HELP = "navigation EKF: us per predict and per update beside a bare filterpy EKF (6 states, 4 measurements)"

DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "configs" / "autopilot" / "default.yaml"
_RATIO = 1.5  # target: ours <= 1.5x the bare filter
_ROUNDS = 3  # bare and ours measured alternately, best of each: a load change hits both
_NAV_STEP_US = 10.0  # the Navigator's share of a 40 us autopilot step (replay at 100x real time)


def _paired_ns(bare, ours, min_time_s: float) -> tuple[float, float]:
    best_bare = best_ours = float("inf")
    for _ in range(_ROUNDS):
        best_bare = min(best_bare, time_per_call_ns(bare, min_time_s=min_time_s))
        best_ours = min(best_ours, time_per_call_ns(ours, min_time_s=min_time_s))
    return best_bare, best_ours


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--navigation", default=str(DEFAULT_CONFIG), help="navigation config (default: %(default)s)")
    parser.add_argument("--min-time", type=_positive_seconds, default=0.15, metavar="S",
                        help="seconds of calls per measurement round (default: %(default)s)")


def _positive_seconds(text: str) -> float:
    value = float(text)
    if not (value > 0.0 and value <= 60.0):
        raise argparse.ArgumentTypeError(f"--min-time {text}: must be between 0 and 60 s")
    return value


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    params = load(args.navigation, NavigationParams)
    min_s = args.min_time
    x = np.array([[0.3], [0.05], [1.0], [2.0], [0.5], [0.1]])

    progress("bare filterpy ExtendedKalmanFilter(6, 4) and ours, alternately")
    bare = ExtendedKalmanFilter(dim_x=6, dim_z=4)
    bare.x = x.copy()
    bare.F = process_jacobian(x, 0.004)
    bare.Q = np.eye(6) * 1e-3
    bare.R = np.diag([0.0489**2, 0.0401**2, 1.0, 0.01])
    H = np.zeros((4, 6))
    H[0, 0] = H[1, 1] = H[2, 4] = H[3, 5] = 1.0
    z = np.array([[0.3], [0.05], [0.5], [0.1]])

    progress("ours: predict (eq. 25 + Jacobian), eq. (26)'s four measurements as gated scalar updates")
    est = EkfEstimator(params.ekf, params.depth_filter)
    est.filter.x = x.copy()
    bare_predict_ns, predict_ns = _paired_ns(bare.predict, lambda: est.filter.propagate(0.004), min_s)

    est = EkfEstimator(params.ekf, params.depth_filter)
    t_ns = 1_000_000
    imu = ImuMeasurement(t_ns, (0.1, 0.0, -9.81), (0.0, 0.0, 0.05))
    heading = HeadingMeasurement(t_ns, 0.3)
    dvl = VelocityMeasurement(t_ns, (0.5, 0.0, 0.0))
    fix = PositionFix(t_ns, 1.0, 2.0, 1.5)
    for m in (imu, heading, dvl):  # the first folds in at t_ns; every later call has dt = 0: updates only
        est.on_measurement(m)

    def four() -> None:
        est.on_measurement(heading)
        est.on_measurement(imu)
        est.on_measurement(dvl)

    bare_update_ns, update_ns = _paired_ns(lambda: bare.update(z, lambda _x: H, lambda s: H @ s), four, min_s)
    fix_ns = time_per_call_ns(lambda: est.on_measurement(fix), min_time_s=min_s)

    progress("ours: one IMU sample end to end (predict 4 ms, rate and acceleration updates)")
    est = EkfEstimator(params.ekf, params.depth_filter)
    clock = [0]

    def imu_sample() -> None:
        clock[0] += 4_000_000
        est.on_measurement(ImuMeasurement(clock[0], (0.1, 0.0, -9.81), (0.0, 0.0, 0.05)))

    imu_ns = time_per_call_ns(imu_sample, min_time_s=min_s)

    progress("Navigator in AUTO: the loop's step, and with the log's snapshot dict")
    nav = Navigator(params, EkfEstimator(params.ekf, params.depth_filter))
    for m in (imu, heading, dvl, DepthMeasurement(t_ns, 1.5)):  # depth too: the verticals' PI runs, as in the loop
        nav.on_measurement(m)
    nav.set_reference(PointTarget(-30.0, -30.0, 2.0))
    step_ns = time_per_call_ns(lambda: nav.thrust_demand_n(Mode.AUTO, t_ns), min_time_s=min_s)
    command_ns = time_per_call_ns(lambda: nav.command(t_ns, Mode.AUTO), min_time_s=min_s)

    return [
        Row("bare filterpy predict", bare_predict_ns / 1000, "us", note="linear F·x, P = F P F' + Q"),
        Row("bare filterpy update (dim_z=4)", bare_update_ns / 1000, "us", note="4x4 inverse"),
        Row("ours: predict", predict_ns / 1000, "us", f"<= {_RATIO}x bare", predict_ns <= _RATIO * bare_predict_ns,
            f"{predict_ns / bare_predict_ns:.2f}x bare; eq. (25) f(x) and Jacobian"),
        Row("ours: update, eq. (26)'s 4 measurements", update_ns / 1000, "us", f"<= {_RATIO}x bare",
            update_ns <= _RATIO * bare_update_ns,
            f"{update_ns / bare_update_ns:.2f}x bare; heading, rate, accel, DVL: 4 gated scalar updates"),
        Row("ours: GPS fix (2-D gate, 2 scalar updates)", fix_ns / 1000, "us"),
        Row("ours: IMU sample end to end", imu_ns / 1000, "us", note="predict + 2 scalar updates, every 4 ms"),
        Row("Navigator step (AUTO)", step_ns / 1000, "us",
            note=f"target <= {_NAV_STEP_US:g} us ({'met' if step_ns <= _NAV_STEP_US * 1000 else 'missed'} here); "
                 "thrust_demand_n, the loop's 250 Hz call: estimate, health, LOS, PI/P, depth PI, allocation"),
        Row("Navigator.command (AUTO), snapshot built", command_ns / 1000, "us",
            note="the step plus the flight log's snapshot dict (built only when a log asks)"),
    ]
