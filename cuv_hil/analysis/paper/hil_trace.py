"""One lockstep HIL run, both sides in this process (``launch.run_single_process``), traced.

The plant and the autopilot exchange the same MAVLink bytes over the same UDP socket
pair as in two processes (docs/hil.md); the trace reads, after each tick's answer,
the plant's truth and the autopilot's demand and estimate, and (``keep_measurements``)
every measurement the autopilot decoded from the link, for estimators run beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cuv_hil.autopilot.measurements import Measurement
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load, with_overrides
from cuv_hil.launch import run_single_process
from cuv_hil.paths import CONFIG_DIR
from cuv_hil.system import RunConfig

CONFIGS = CONFIG_DIR  # this module's name for it (the paper's runs import it)
SCENARIOS = CONFIGS / "scenarios"
TUNED_Q = CONFIGS / "autopilot" / "tuned_q.yaml"


def scenario(name: str, overrides: dict[str, Any] | None = None) -> RunConfig:
    """``configs/scenarios/<name>.yaml`` with ``overrides`` ({"a.b": value})."""
    config = load(SCENARIOS / f"{name}.yaml", RunConfig)
    return with_overrides(config, overrides) if overrides else config


class _Tee:
    """The autopilot's navigator, with every measurement it is fed also kept."""

    def __init__(self, inner, sink: list) -> None:
        self._inner = inner
        self._sink = sink

    def update(self, measurement: Measurement) -> None:
        self._sink.append(measurement)
        self._inner.update(measurement)

    def inputs(self, t_ns: int):
        return self._inner.inputs(t_ns)

    def thrust_demand_n(self, mode, t_ns: int):
        return self._inner.thrust_demand_n(mode, t_ns)

    @property
    def last_snapshot(self) -> dict:
        return self._inner.last_snapshot


@dataclass
class Trace:
    """Per tick (after the autopilot answered): truth, the estimate, the thrust demand."""

    t_s: list[float] = field(default_factory=list)
    truth: list[tuple[float, ...]] = field(default_factory=list)  # north, east, depth, heading, u (m, m, m, rad, m/s)
    estimate: list[tuple[float, ...]] = field(default_factory=list)  # north, east, heading (nan before one exists)
    thrust_n: list[tuple[float, ...]] = field(default_factory=list)  # the six demands
    mode: list[str] = field(default_factory=list)
    measurements: list[Measurement] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "t_s": np.asarray(self.t_s),
            "truth": np.asarray(self.truth),
            "estimate": np.asarray(self.estimate),
            "thrust_n": np.asarray(self.thrust_n),
        }


class _Recorder:
    def __init__(self, trace: Trace, keep_measurements: bool) -> None:
        self.trace = trace
        self.keep = keep_measurements

    def start(self, bridge, process) -> None:
        self.estimator = process.navigator.estimator
        if self.keep:
            process.navigator = _Tee(process.navigator, self.trace.measurements)

    def tick(self, bridge, process) -> None:
        truth = bridge.vehicle.truth()
        x, y, z, _, _, psi = truth.eta
        tr = self.trace
        tr.t_s.append(truth.t_ns * 1e-9)
        tr.truth.append((x, y, z, psi, truth.nu[0]))
        est = self.estimator.estimate()
        tr.estimate.append((est.north_m, est.east_m, est.heading_rad) if est is not None else (np.nan,) * 3)
        tr.thrust_n.append(process.thrust_n)
        tr.mode.append(process.mode.name)


def run_traced(config: RunConfig, *, keep_measurements: bool = False) -> Trace:
    """Run ``config`` in lockstep, one process; the trace (its ``summary`` is the run's)."""
    if config.timing != "lockstep":
        raise ValueError("a traced run is lockstep")
    trace = Trace()
    summary = run_single_process(config, should_stop=lambda: False, observer=_Recorder(trace, keep_measurements))
    trace.summary = summary
    if not summary.get("ok", False):
        raise RuntimeError(f"HIL run failed: {summary.get('failed')} {summary['plant'].get('error', '')}")
    return trace


def with_navigation(config: RunConfig, path: Path) -> RunConfig:
    """``config`` with the autopilot's navigation parameters from another file (e.g. tuned_q.yaml)."""
    nav = load(path, NavigationParams)
    return config.model_copy(update={"autopilot": config.autopilot.model_copy(update={"navigation": nav})})
