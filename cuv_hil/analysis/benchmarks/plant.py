"""The plant's physics per step: the decoupled model with its sensors, the 6-DOF model, the batched path.

Each single-vehicle figure is one 1 ms ``Vehicle.step`` (one RK4 step, thrust lag,
surface boundary) in a turning, depth-holding manoeuvre; the first row also samples the
sensor suite (configs/sensors/default.yaml) at its rates, as the bridge does every
step. The batched figure is one RK4 step of K decoupled vehicles divided by K. For
scale: Fossen's Python Vehicle Simulator takes about 85 µs per step of its REMUS 100
model. The floor rows (one Python float multiply-add, one numpy multiply over K) say how
fast this machine is running now: the machine is shared, so compare against them. The
batched rows also give the CPU time of this thread per vehicle-step (``thread_time``): on
a loaded host the wall figure counts the time other jobs held the core, the CPU one does not.

The host's speed swings by 1.5x between sessions, so the issue's scale is measured too:
one step of Fossen's REMUS 100 model (``_fossen_remus100``, his ``dynamics()`` computed as
his simulator does) is timed in the same run, and the two single-vehicle figures are also
given as a ratio to it, against the targets scaled the same way (10/85 and 30/85). The
ratios are taken in CPU time (wall-time ratio in the note): the figures are measured
seconds apart, and other jobs on the host move wall time far more than CPU time.
"""

from __future__ import annotations

import argparse
import math
import time
import timeit

import numpy as np

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.analysis.benchmarks._fossen_remus100 import Remus100
from cuv_hil.config import load
from cuv_hil.errors import UserError
from cuv_hil.plant.batched import BatchedDecoupled
from cuv_hil.plant.environment import still_water
from cuv_hil.plant.params import CONFIG_DIR, load_vehicle
from cuv_hil.plant.sensor_params import SensorParams
from cuv_hil.plant.sensors import SensorSuite
from cuv_hil.plant.vehicle import Vehicle

HELP = "plant physics: µs per 1 ms RK4 step (decoupled + sensors, 6-DOF), ns per vehicle-step batched"

_MS = 1_000_000
_REMUS_US = 85.0  # issue #2: "Fossen's Python Vehicle Simulator takes about 85 us per step" (REMUS 100)
DEMAND = (35.0, 25.0, 1.25, 1.25, 1.25, 1.25)  # turning to starboard, verticals holding the 5 N buoyancy


def _fleet_size(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise UserError(f"--k {text}: must be an integer") from None
    if not 1 <= k <= 1_000_000:
        raise UserError(f"--k {k}: must be between 1 and 1000000")
    return k


def _measure_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"--min-time {text}: must be a number of seconds") from None
    if not 0 < value <= 60:  # also refuses nan
        raise UserError(f"--min-time {text}: must be > 0 and <= 60 s")
    return value


_REPEATS = 30  # windows per figure, the best kept: on a shared host most 10 ms windows are disturbed


def _cpu_per_call_ns(fn, min_time_s: float, repeats: int = _REPEATS) -> float:
    """Best-of-``repeats`` CPU time of this thread per call of ``fn`` [ns]."""
    n, spent = 1, 0
    while spent < min_time_s * 1e9 / repeats and n < 1 << 24:
        n *= 2
        t0 = time.thread_time_ns()
        for _ in range(n):
            fn()
        spent = time.thread_time_ns() - t0
    best = spent / n
    for _ in range(repeats - 1):
        t0 = time.thread_time_ns()
        for _ in range(n):
            fn()
        best = min(best, (time.thread_time_ns() - t0) / n)
    return best


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--k", type=_fleet_size, default=10_000, help="vehicles in the batched benchmark (default 10000)")
    parser.add_argument("--min-time", type=_measure_seconds, default=0.3, dest="min_time_s",
                        help="seconds spent on each measurement (default 0.3; longer is steadier)")


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    k = getattr(args, "k", 10_000)
    min_time_s = getattr(args, "min_time_s", 0.3)

    def per_call_ns(fn) -> float:
        return time_per_call_ns(fn, min_time_s=min_time_s, repeats=_REPEATS)

    params = load_vehicle()
    rows = []

    progress("floors")  # first, so that every figure can be put in units of this machine's speed now
    timer = timeit.Timer("x * y + z", globals={"x": 1.1, "y": 2.2, "z": 3.3})
    n = max(1000, round(min_time_s / 5 / 30e-9))
    float_ns = min(timer.repeat(5, n)) / n * 1e9
    a = np.random.default_rng(0).random(k)
    out = np.empty(k)
    element_ns = per_call_ns(lambda: np.multiply(a, a, out=out)) / k

    def in_floats(us_value: float) -> str:
        return f"= {us_value * 1e3 / float_ns:.0f} Python multiply-adds"

    progress("reference: Fossen's REMUS 100 step")
    remus_us, remus_step_us, remus_cpu_us = _remus_us(per_call_ns, min_time_s)

    progress("decoupled model + sensors")
    vehicle = Vehicle(params, "decoupled", still_water(), eta0=(0.0, 0.0, 3.0, 0.0, 0.0, 0.0))
    suite = SensorSuite(load(CONFIG_DIR / "sensors" / "default.yaml", SensorParams), seed=1)
    produced = [0]

    def with_sensors() -> None:
        vehicle.step(DEMAND, _MS)
        produced[0] += len(suite.sample(vehicle.truth()))

    us = per_call_ns(with_sensors) / 1e3
    cpu_us = _cpu_per_call_ns(with_sensors, min_time_s) / 1e3
    per_step = produced[0] * _MS / max(1, vehicle.t_ns)
    rows.append(Row("decoupled: 1 ms step + truth + sensors at their rates", us, "us", "<= 10 us", us <= 10.0,
                    f"{in_floats(us)}; {per_step:.2f} samples per step; CPU {cpu_us:.2f} us"))
    bare = Vehicle(params, "decoupled", still_water(), eta0=(0.0, 0.0, 3.0, 0.0, 0.0, 0.0))
    us_bare = per_call_ns(lambda: bare.step(DEMAND, _MS)) / 1e3
    rows.append(Row("decoupled: 1 ms step alone", us_bare, "us", note=f"{in_floats(us_bare)}; RK4 + lag + surface"))

    progress("6-DOF model")
    six = Vehicle(params, "sixdof", still_water(), eta0=(0.0, 0.0, 3.0, 0.0, 0.0, 0.0))
    us6 = per_call_ns(lambda: six.step(DEMAND, _MS)) / 1e3
    cpu6_us = _cpu_per_call_ns(lambda: six.step(DEMAND, _MS), min_time_s) / 1e3
    rows.append(Row("6-DOF: 1 ms step", us6, "us", "<= 30 us", us6 <= 30.0,
                    f"{in_floats(us6)}; couplings and Coriolis on; CPU {cpu6_us:.2f} us"))
    rows.append(Row("reference: Fossen's PVS REMUS 100 dynamics() step, this run", remus_us, "us",
                    note=f"the issue's ~85 us; with attitudeEuler (his main loop's step) {remus_step_us:.1f} us; "
                         f"{in_floats(remus_us)}; CPU {remus_cpu_us:.1f} us"))
    # in CPU time: the two figures are taken seconds apart, and on a shared host the wall
    # time of each swings with the other jobs far more than the CPU time does
    for label, cpu, wall, target_us in (("decoupled + sensors", cpu_us, us, 10.0), ("6-DOF step", cpu6_us, us6, 30.0)):
        ratio = cpu / remus_cpu_us
        rows.append(Row(f"{label} / REMUS 100 step, CPU time", ratio, "x", f"<= {target_us / _REMUS_US:.3f} "
                        f"({target_us:.0f}/85)", ratio <= target_us / _REMUS_US,
                        f"= {ratio * _REMUS_US:.1f} us on an 85 us host; in wall time {wall / remus_us:.3f}"))

    progress(f"batched, K = {k}")
    eta0 = np.zeros((6, k))
    eta0[2] = 3.0
    demand = np.tile(np.array(DEMAND).reshape(6, 1), (1, k))
    fleet = BatchedDecoupled(params, eta0, np.zeros((6, k)), current=False)
    ns = per_call_ns(lambda: fleet.step(demand, _MS)) / k
    cpu = _cpu_per_call_ns(lambda: fleet.step(demand, _MS), min_time_s) / k
    rows.append(Row(f"batched decoupled, still water: per vehicle-step (K = {k})", ns, "ns", "<= 60 ns", ns <= 60.0,
                    f"= {ns / element_ns:.0f} passes of a numpy multiply; CPU {cpu:.1f} ns"))
    drifting = BatchedDecoupled(params, eta0, np.zeros((6, k)), current=True)
    current = np.tile(np.array([[0.15], [0.05], [0.0]]), (1, k))
    ns_c = per_call_ns(lambda: drifting.step(demand, _MS, current)) / k
    cpu_c = _cpu_per_call_ns(lambda: drifting.step(demand, _MS, current), min_time_s) / k
    rows.append(Row(f"batched decoupled, per-vehicle current: per vehicle-step (K = {k})", ns_c, "ns",
                    note=f"= {ns_c / element_ns:.0f} passes; CPU {cpu_c:.1f} ns; adds the sway DOF and the "
                         "water-relative velocity"))

    rows.append(Row(f"floor: one numpy multiply over K = {k}, per element", element_ns, "ns"))
    rows.append(Row("floor: one Python float multiply-add", float_ns, "ns"))
    return rows


def _remus_us(per_call_ns, min_time_s: float) -> tuple[float, float, float]:
    """µs per ``dynamics()`` call, per main-loop step (with ``attitudeEuler``), and CPU µs per ``dynamics()``.

    A turning, diving run at full propeller speed (his ``stepInput``: rudder 5°, stern
    plane -5°, 1525 rpm) at his default 0.02 s sample time; the state is carried on, so
    every call works on a moving vehicle.
    """
    remus = Remus100()
    state = [np.zeros(6), np.zeros(6), np.array([0.0, 0.0, 1000.0])]
    control = np.array([math.radians(5.0), math.radians(-5.0), 1525.0])

    def dynamics() -> None:
        state[1], state[2] = remus.dynamics(state[0], state[1], state[2], control, 0.02)

    def step() -> None:
        state[0], state[1], state[2] = remus.step(state[0], state[1], state[2], control, 0.02)

    return per_call_ns(dynamics) / 1e3, per_call_ns(step) / 1e3, _cpu_per_call_ns(dynamics, min_time_s) / 1e3
