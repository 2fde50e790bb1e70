"""The navigation EKF: µs per predict and per update, beside a bare filterpy filter of the same size.

The bare ``ExtendedKalmanFilter(dim_x=6, dim_z=4)`` is measured in the same run (the machine
is shared and noisy: only the ratio is trusted). Its predict is linear (F·x) and its update
one 4-D vector update with a 4×4 inverse; ours is eq. (25)'s nonlinear predict with its
Jacobian, and eq. (26)'s four measurements as sequential gated scalar updates, through the
estimator's public ``on_measurement`` (dispatch, NaN checks, gates and counters included).

The autopilot's step per 250 Hz tick (``--step-flight-s``): a Fig. 5 ellipse flight is flown in
lockstep (one process) with a flight log, and its logged HIL input is replayed through a fresh
autopilot (``mission.replay``'s link, no socket), its parts timed at their seams: the decoder,
the estimator fed each measurement (predict and updates), the navigator's step (estimate and
health, guidance, control, allocation), the actuator message's encoder, and the link's packing
(not the autopilot's); and the CPU time of all of it with the process loop's glue. The parts are timed in the flow of a real flight, where the caches
hold the rest of the tick's code: a part timed alone in a loop comes out 2–3× cheaper.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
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
from cuv_hil.paths import CONFIG_DIR

HELP = "navigation EKF: us per predict and per update beside a bare filterpy EKF (6 states, 4 measurements)"

DEFAULT_CONFIG = CONFIG_DIR / "autopilot" / "default.yaml"
_RATIO = 1.5  # target: ours <= 1.5x the bare filter
_ROUNDS = 3  # bare and ours measured alternately, best of each: a load change hits both
_NAV_STEP_US = 10.0  # the Navigator's share of a 40 us autopilot step (replay at 100x real time)
_STEP_US = 40.0  # the autopilot's step per 4 ms tick for a replay at 100x real time (issue #7)
_STEP_ROUNDS = 3  # replays of the flight; the median per part is reported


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
    parser.add_argument("--step-flight-s", type=_flight_seconds, default=20.0, metavar="S",
                        help="simulated seconds of the ellipse flight whose replay times the autopilot's step "
                             "per part (0: skip; default: %(default)s)")


def _positive_seconds(text: str) -> float:
    value = float(text)
    if not (value > 0.0 and value <= 60.0):
        raise argparse.ArgumentTypeError(f"--min-time {text}: must be between 0 and 60 s")
    return value


def _flight_seconds(text: str) -> float:
    value = float(text)
    if not (value >= 0.0 and value <= 600.0):
        raise argparse.ArgumentTypeError(f"--step-flight-s {text}: must be between 0 and 600 s")
    return value


class _Seams:
    """Wall time spent in each part of the autopilot's step, measured at the seams between the parts.

    The process calls its decoder, its navigator and its encoder through attributes; each is
    wrapped (on the instance, for this measurement only) in a timer. The timer's own cost,
    measured here, is taken off each call.
    """

    def __init__(self, process, link) -> None:
        self.ns = dict.fromkeys(("decode", "estimator", "navigator", "outputs", "link"), 0)
        self.calls = dict.fromkeys(self.ns, 0)
        now = time.perf_counter_ns
        t0 = now()
        for _ in range(1000):
            now()
        self._timer_ns = (now() - t0) / 1001
        nav = process.navigator
        process.decoder.sensor = self._timed("decode", process.decoder.sensor)
        process.decoder.sensor_sample = self._timed("decode", process.decoder.sensor_sample)
        # the link's HIL_SENSOR wire tuple, as the process decodes it on the hot path
        process.decoder.sensor_sample_fields = self._timed("decode", process.decoder.sensor_sample_fields)
        nav.update = self._timed("estimator", nav.update)
        nav.update_sample = self._timed("estimator", nav.update_sample)  # a HIL_SENSOR's measurements at once
        nav.thrust_demand_n = self._timed("navigator", nav.thrust_demand_n)
        encode = process._encode
        process._encode = self._timed("outputs", encode)
        process._encode.msg_id = getattr(encode, "msg_id", None)  # the packed answer is framed by its message id
        if process._encode_payload is not None:  # the answer's payload packed without a message object
            process._encode_payload = self._timed("outputs", process._encode_payload)
        link.send = self._timed("link", link.send)
        link.send_packed = self._timed("link", link.send_packed)

    def _timed(self, part: str, fn):
        ns, calls, now = self.ns, self.calls, time.perf_counter_ns

        def timed(*a):
            t0 = now()
            out = fn(*a)
            ns[part] += now() - t0
            calls[part] += 1
            return out

        return timed

    def per_tick_us(self, ticks: int) -> dict[str, float]:
        return {k: (v - self.calls[k] * self._timer_ns) / ticks / 1e3 for k, v in self.ns.items()}


def step_parts_us(flight_s: float, progress: Progress) -> tuple[dict[str, float], float, int]:
    """Median µs per tick of each part of the autopilot's step over a replayed ellipse flight (the
    duties, computed by the process loop between the navigator and the encoder, are its glue, not
    a part); the CPU µs per tick of the whole handling (all messages, glue included); the ticks."""
    from cuv_hil.analysis.paper.hil_trace import scenario
    from cuv_hil.config import with_overrides
    from cuv_hil.launch import run_single_process
    from cuv_hil.log import open_log
    from cuv_hil.mission.replay import build_replay_autopilot, read_flight, replay_config

    with tempfile.TemporaryDirectory(prefix="cuv-hil-bench-ekf-") as tmp:
        path = str(Path(tmp) / "ellipse.mcap")
        progress(f"an ellipse flight of {flight_s:g} s in lockstep, logged, for the step's input")
        summary = run_single_process(scenario("paper_fig5", {"duration_s": flight_s}), should_stop=lambda: False,
                                     log_path=path)
        if not summary.get("ok"):
            raise RuntimeError(f"ellipse flight failed: {summary.get('failed')}")
        flight = read_flight(open_log(path))
    config = with_overrides(replay_config(flight), {"autopilot.gcs": None})
    progress(f"the autopilot's step per part, replaying the flight {_STEP_ROUNDS} times")
    rounds, cpu = [], []
    for _ in range(_STEP_ROUNDS):
        process, link = build_replay_autopilot(config)
        received = [link.feed(data) for _, data in flight.rx]  # parsing is the link's, not timed
        fresh, fresh_link = build_replay_autopilot(config)
        t0 = time.thread_time_ns()
        for msgs in received:
            for msg in msgs:
                fresh.handle(msg)
        ticks = fresh.counters.steps
        cpu.append((time.thread_time_ns() - t0) / ticks / 1e3)
        seams = _Seams(process, link)
        for msgs in received:
            for msg in msgs:
                process.handle(msg)
        rounds.append(seams.per_tick_us(process.counters.steps))
    parts = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
    return parts, statistics.median(cpu), ticks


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

    rows = [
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
    if args.step_flight_s > 0:
        parts, cpu_us, ticks = step_parts_us(args.step_flight_s, progress)
        step_us = parts["decode"] + parts["estimator"] + parts["navigator"] + parts["outputs"]
        rows += [
            Row(f"step part: {name}", parts[key], "us", note=f"per tick, median of {_STEP_ROUNDS} replays of {ticks} ticks")
            for key, name in (("decode", "decode HIL_SENSOR"), ("estimator", "EKF and depth filter (predict, updates)"),
                              ("navigator", "navigator (estimate, health, guidance, control, allocation)"),
                              ("outputs", "SERVO_OUTPUT_RAW encoder"), ("link", "link packing (not the step's)"))
        ]
        rows += [
            Row("autopilot step per tick (decode .. outputs)", step_us, "us", f"<= {_STEP_US:g} us", step_us <= _STEP_US,
                note="wall time in the flow of a replayed ellipse flight; the process loop's glue not included"),
            Row("autopilot handling per tick, CPU time", cpu_us, "us",
                note="every message of the replayed flight through AutopilotProcess.handle, glue and packing included"),
        ]
    return rows
