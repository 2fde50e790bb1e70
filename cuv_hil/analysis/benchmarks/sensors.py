"""The plant's sensors: what they add to a 1 ms physics step (whose budget is 10 us in all).

``sensor_rows(progress)`` is also what the plant benchmark calls to show the
sensors beside the integrator.
"""

from __future__ import annotations

import argparse
import time

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.config import load, with_overrides
from cuv_hil.paths import CONFIG_DIR
from cuv_hil.plant.sensor_params import SensorParams
from cuv_hil.plant.sensors import SensorSuite
from cuv_hil.plant.state import Truth

HELP = "sensor suite: cost of a sample() call with nothing due, per sample of each sensor, per 1 ms step"

DEFAULT_CONFIG = CONFIG_DIR / "sensors" / "default.yaml"
_NAMES = ("imu", "mag", "pressure", "dvl", "gps")
_STEP_NS = 1_000_000
_REPEATS = 5
# Budget of the amortised per-step cost in units of the floor (a bare method call), so that the
# verdict holds on a loaded machine: ~2 us, a fifth of the plant's 10 us step, at ~50 ns per floor.
_STEP_FLOORS = 40


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sensors", default=str(DEFAULT_CONFIG), help="sensor config (default: %(default)s)")
    parser.add_argument("--steps", type=_steps, default=10_000,
                        help="1 ms steps per timed run (default: %(default)s; each sensor alone gets twice as many samples)")


def _steps(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--steps {text}: must be a whole number") from None
    if not 1 <= value <= 1_000_000:
        raise argparse.ArgumentTypeError(f"--steps {text}: must be between 1 and 1000000")
    return value


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    return sensor_rows(progress, load(args.sensors, SensorParams), steps=args.steps)


def sensor_rows(progress: Progress, params: SensorParams | None = None, *, steps: int = 10_000) -> list[Row]:
    params = params or load(DEFAULT_CONFIG, SensorParams)
    # A moving, tilted, surfaced vehicle, so every branch of every sensor runs.
    eta = (12.0, -3.0, 0.1, 0.05, -0.04, 1.0)
    nu = (0.5, 0.05, 0.01, 0.01, 0.02, 0.2)
    nu_dot = (0.1, 0.0, 0.0, 0.0, 0.0, 0.01)

    def truths(step_ns: int, n: int) -> list[Truth]:
        return [Truth(k * step_ns, eta, nu, nu_dot, (0.0,) * 6, (0.0, 0.0, 0.0)) for k in range(n)]

    progress("sample() with nothing due")
    suite = SensorSuite(params, 0)
    suite.sample(truths(1, 1)[0])
    idle = Truth(1, eta, nu, nu_dot, (0.0,) * 6, (0.0, 0.0, 0.0))
    idle_ns = time_per_call_ns(lambda: suite.sample(idle))
    floor_ns = time_per_call_ns(_Floor().sample)
    rows = [
        Row("sample(), nothing due", idle_ns, "ns", "<= 3x floor", idle_ns <= 3 * floor_ns,
            f"floor (a method returning []): {floor_ns:.0f} ns"),
    ]

    for name in _NAMES:
        progress(f"{name} sample")
        alone = with_overrides(params, {f"{other}.enabled": other == name for other in _NAMES})
        period_ns = round(1e9 / getattr(params, name).rate_hz)
        samples_ns = _best_loop_ns(lambda: SensorSuite(alone, 0), truths(period_ns, 2 * steps))
        rows.append(Row(f"{name} sample (due every call)", samples_ns / 1000, "us", note="suite with this sensor alone"))

    progress(f"{steps} steps of 1 ms, all sensors at their rates")
    step_ns = _best_loop_ns(lambda: SensorSuite(params, 0), truths(_STEP_NS, steps))
    rows.append(
        Row("sensors per 1 ms step (amortised)", step_ns / 1000, "us", f"<= {_STEP_FLOORS}x floor",
            step_ns <= _STEP_FLOORS * floor_ns, "~2 us on an idle core: a fifth of the 10 us step budget")
    )
    return rows


class _Floor:
    def sample(self) -> list:
        return []


def _best_loop_ns(make_suite, truths: list[Truth]) -> float:
    """Best-of-repeats ns per ``sample`` over ``truths`` in order, each run on a fresh suite."""
    best = float("inf")
    for _ in range(_REPEATS):
        suite = make_suite()
        sample = suite.sample
        t0 = time.perf_counter_ns()
        for truth in truths:
            sample(truth)
        best = min(best, (time.perf_counter_ns() - t0) / len(truths))
    return best
