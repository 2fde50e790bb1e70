"""Campaigns: one mission × seeds × parameter perturbations, each run independent (``configs/campaigns/*.yaml``).

The plan (:func:`plan_runs`) is made once, in the launching process: each run gets its seed
and its dotted overrides of the run config (``cuv_hil.config.with_overrides``), perturbations
drawn from ``numpy.random.default_rng(SeedSequence([campaign.seed, grid cell, draw]))``. So the same
campaign file gives the same runs, and the same results, on any executor. A run is a plain
function of (mission, base config, run spec): :func:`execute_run` (closed loop: the whole HIL
loop and a ground station, :mod:`cuv_hil.mission.runner`) or :func:`execute_open_loop` (``kind:
open_loop``: no autopilot; the batched plant, :class:`cuv_hil.plant.batched.BatchedDecoupled`,
flies the step response of every seed of one parameter draw at once).

A run that fails or raises is a row with its error, never the campaign's end; the flight log
of a failed closed-loop run is kept under ``OUT/failed/``.
"""

from __future__ import annotations

import itertools
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from cuv_hil.config import Model, load, with_overrides
from cuv_hil.mission.mission_file import Mission
from cuv_hil.system import RunConfig


class Scale(Model):
    """Multiply a field (a number, or each number of a list) by U(1 − spread, 1 + spread), drawn per run."""

    kind: Literal["scale"]
    field: str = Field(min_length=1)  # dotted name in the run config, e.g. vehicle.hydrodynamics.surge.mass_kg
    spread_pct: float = Field(gt=0, lt=100)


class Values(Model):
    """A grid axis: every run of the campaign is repeated for each value."""

    kind: Literal["values"]
    field: str = Field(min_length=1)
    values: tuple[Any, ...] = Field(min_length=1)


class Current(Model):
    """A grid of steady currents by strength and direction (towards, deg from north), at the surface plane."""

    kind: Literal["current"]
    speed_mps: tuple[float, ...] = Field(min_length=1)
    direction_deg: tuple[float, ...] = (0.0,)
    sigma_mps: float = Field(0.0, ge=0)  # Gauss-Markov variation on each horizontal axis


Perturbation = Annotated[Union[Scale, Values, Current], Field(discriminator="kind")]


class Seeds(Model):
    start: int = Field(1, ge=0)
    count: int = Field(ge=1, le=100_000)


class OpenLoop(Model):
    """The surge step response (both horizontal thrusters at ``duty_pct`` from rest, verticals holding depth)."""

    duty_pct: float = Field(100.0, ge=-100, le=100)
    duration_s: float = Field(30.0, gt=0)
    depth_m: float = Field(5.0, ge=0)  # m; *assumed*: deep enough that the surface never matters


class Campaign(Model):
    name: str = Field(min_length=1)
    kind: Literal["closed_loop", "open_loop"] = "closed_loop"
    seed: int = Field(0, ge=0)  # the perturbation draws' own seed (the runs' seeds are ``seeds``)
    mission: Mission | None = None  # closed loop: a mission file name (relative to this file) or inline
    config: str | None = None  # run config (relative to this file); None: configs/default.yaml
    seeds: Seeds
    draws: int = Field(1, ge=1, le=100_000)  # parameter draws (of the scale perturbations) per grid cell, each flown with every seed
    perturbations: tuple[Perturbation, ...] = ()
    open_loop: OpenLoop = OpenLoop()

    @model_validator(mode="after")
    def _mission_for_closed_loop(self) -> "Campaign":
        if self.kind == "closed_loop" and self.mission is None:
            raise ValueError("a closed_loop campaign needs a mission")
        return self


@dataclass(frozen=True)
class RunSpec:
    index: int
    seed: int
    overrides: dict  # dotted run-config overrides
    labels: dict  # the perturbation values, for the results table


def load_campaign(path: str | Path) -> tuple[Campaign, RunConfig]:
    """The campaign and its base run config (the campaign's ``config``, else the default one)."""
    from cuv_hil.system import load_run_config

    path = Path(path)
    campaign = load(path, Campaign)
    base = load_run_config(path.parent / campaign.config if campaign.config else None)
    return campaign, base


def _get(model: Model, dotted: str) -> Any:
    node: Any = model
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


def _grid_axes(campaign: Campaign) -> list[list[tuple[dict, dict]]]:
    axes = []
    for p in campaign.perturbations:
        if isinstance(p, Values):
            axes.append([({p.field: v}, {p.field: v}) for v in p.values])
        elif isinstance(p, Current):
            axis = []
            for speed, direction in itertools.product(p.speed_mps, p.direction_deg):
                a = math.radians(direction)
                mean = (speed * math.cos(a), speed * math.sin(a), 0.0)
                axis.append(({"environment.current.mean_ned_mps": mean,
                              "environment.current.sigma_ned_mps": (p.sigma_mps, p.sigma_mps, 0.0)},
                             {"current_speed_mps": speed, "current_direction_deg": direction}))
            axes.append(axis)
    return axes


def plan_runs(campaign: Campaign, base: RunConfig) -> list[RunSpec]:
    """Every run: the grid (Values, Current) × ``draws`` of the Scale perturbations × seeds."""
    scales = [p for p in campaign.perturbations if isinstance(p, Scale)]
    for p in scales:  # a wrong name is the user's mistake: say so before any run starts
        with_overrides(base, {p.field: _get_checked(base, p.field)}, source=f"campaign {campaign.name}: {p.field}")
    runs = []
    seeds = range(campaign.seeds.start, campaign.seeds.start + campaign.seeds.count)
    for cell_index, cells in enumerate(itertools.product(*_grid_axes(campaign))):
        grid_overrides, grid_labels = {}, {}
        for o, lab in cells:
            grid_overrides.update(o)
            grid_labels.update(lab)
        for draw in range(campaign.draws):
            rng = np.random.default_rng(np.random.SeedSequence([campaign.seed, cell_index, draw]))
            overrides, labels = dict(grid_overrides), {**grid_labels, "draw": draw}
            for p in scales:
                factor = float(rng.uniform(1.0 - p.spread_pct / 100.0, 1.0 + p.spread_pct / 100.0))
                value = _get(base, p.field)
                overrides[p.field] = tuple(v * factor for v in value) if isinstance(value, tuple) else value * factor
                labels[f"{p.field}_factor"] = factor
            for seed in seeds:
                runs.append(RunSpec(len(runs), seed, overrides, labels))
    if runs:
        with_overrides(base, runs[0].overrides, source=f"campaign {campaign.name}")
    return runs


def _get_checked(base: Model, dotted: str) -> Any:
    from cuv_hil.errors import UserError

    try:
        value = _get(base, dotted)
    except AttributeError:
        raise UserError(f"campaign: perturbation field = {dotted!r}: no such field in the run config") from None
    if not isinstance(value, (int, float, tuple)) or isinstance(value, bool):
        raise UserError(f"campaign: perturbation field = {dotted!r}: {value!r} is not a number or a list of numbers")
    return value


# ------------------------------------------------------------------ one run (in a worker)


@dataclass
class RunRow:
    index: int
    seed: int
    labels: dict
    passed: bool
    metrics: dict
    error: str | None = None
    wall_s: float = 0.0
    log: str | None = None
    track: list = field(default_factory=list)

    def table_row(self) -> dict:
        out = {"index": self.index, "seed": self.seed, **self.labels, "passed": self.passed}
        out.update({k: v for k, v in self.metrics.items() if not isinstance(v, (list, dict))})
        out["error"] = self.error or ""
        return out


def execute_run(mission: Mission, base: RunConfig, spec: RunSpec, out_dir: str) -> RunRow:
    """One closed-loop run; its flight log kept under ``out_dir/failed`` only if it failed.

    The log is recorded compact and expanded only if it is kept: expanding it (decoding
    every MAVLink message into the log's JSON channels, as a finished flight log has them)
    cost ~20 % of a run, and a passed run's log is thrown away.
    """
    import tempfile

    from cuv_hil.mission.runner import run_mission

    start = time.monotonic()
    tmp = Path(tempfile.mkdtemp(prefix="cuv-hil-campaign-"))
    log = tmp / f"run-{spec.index:05d}.mcap"
    try:
        config = with_overrides(base, spec.overrides, source=f"run {spec.index}") if spec.overrides else base
        result = run_mission(mission, config, seed=spec.seed, log_path=str(log), finalize_log=False)
        kept, error = None, result.error
        if not result.passed and log.exists():
            failed = Path(out_dir) / "failed"
            failed.mkdir(parents=True, exist_ok=True)
            kept = str(failed / log.name)
            note = _expand(log, Path(kept))
            if note:
                error = f"{error}; {note}" if error else note
        return RunRow(spec.index, spec.seed, spec.labels, result.passed, dict(result.metrics), error,
                      time.monotonic() - start, kept, result.track)
    except Exception as exc:  # a crashed run is a row, not the campaign's end
        return RunRow(spec.index, spec.seed, spec.labels, False, {}, f"{type(exc).__name__}: {exc}",
                      time.monotonic() - start)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _expand(segment: Path, out: Path) -> str | None:
    """The compact segment as a finished flight log at ``out``; if that fails, the segment itself
    is kept there (``cuv-hil log recover`` expands it later) and the reason returned."""
    from cuv_hil.errors import UserError
    from cuv_hil.log.merge import write_combined
    from cuv_hil.log.reader import open_log

    try:
        write_combined([open_log(segment)], out, progress=None, overwrite=True, note=None)
        return None
    except (OSError, UserError) as exc:
        shutil.copyfile(segment, out)
        return f"flight log kept as a compact segment (expanding it failed: {exc})"


def execute_open_loop(campaign: Campaign, base: RunConfig, specs: list[RunSpec]) -> list[RunRow]:
    """Specs sharing one parameter draw, flown at once on the batched plant (one column per seed)."""
    from cuv_hil.analysis.open_loop import terminal_surge_speed_mps
    from cuv_hil.plant.batched import BatchedDecoupled
    from cuv_hil.plant.environment import FleetEnvironment
    from cuv_hil.plant.thrusters import duty_to_thrust_n

    start = time.monotonic()
    spec0 = specs[0]
    try:
        config = with_overrides(base, spec0.overrides, source=f"run {spec0.index}") if spec0.overrides else base
        p, ol, k = config.vehicle, campaign.open_loop, len(specs)
        eta0 = np.zeros((6, k))
        eta0[2] = ol.depth_m
        env = FleetEnvironment(config.environment, np.random.default_rng(np.random.SeedSequence([s.seed for s in specs])), k)
        fleet = BatchedDecoupled(p, eta0, np.zeros((6, k)), current=env.has_current)
        thrust_n = duty_to_thrust_n(ol.duty_pct, p.thrusters.fit)
        hold = p.rigid_body.net_buoyancy_n / 4.0
        demand = np.array([thrust_n, thrust_n, hold, hold, hold, hold])
        u_inf = terminal_surge_speed_mps(p, 2.0 * thrust_n)
        tick_ns = 20_000_000  # the fleet takes its own 1 ms RK4 steps inside; t99 to 20 ms
        steps = round(ol.duration_s * 1e9 / tick_ns)
        t99 = np.full(k, np.nan)
        for i in range(1, steps + 1):
            fleet.step(demand, tick_ns, env.current_ned_mps if env.has_current else None)
            env.advance(tick_ns * 1e-9)
            _, nu = fleet.eta_nu()
            newly = np.isnan(t99) & (np.abs(nu[0]) >= 0.99 * abs(u_inf))
            t99[newly] = i * tick_ns * 1e-9
        eta, nu = fleet.eta_nu()
        wall = (time.monotonic() - start) / k
        rows = []
        for j, s in enumerate(specs):
            metrics = {"terminal_speed_mps": u_inf, "final_speed_mps": float(nu[0, j]),
                       "t99_s": None if np.isnan(t99[j]) else float(t99[j]), "distance_m": float(eta[0, j]),
                       "final_depth_m": float(eta[2, j])}
            rows.append(RunRow(s.index, s.seed, s.labels, not np.isnan(t99[j]), metrics, None, wall))
        return rows
    except Exception as exc:
        return [RunRow(s.index, s.seed, s.labels, False, {}, f"{type(exc).__name__}: {exc}") for s in specs]


def open_loop_groups(specs: list[RunSpec]) -> list[list[RunSpec]]:
    """Runs that differ only by seed share one batched fleet."""
    groups: dict[str, list[RunSpec]] = {}
    for s in specs:
        groups.setdefault(repr(sorted(s.overrides.items())), []).append(s)
    return list(groups.values())


# ------------------------------------------------------------------ the whole campaign


def jobs(campaign: Campaign, base: RunConfig, specs: list[RunSpec], out_dir: str) -> tuple[list, list[list[RunSpec]]]:
    """The executor's jobs, and the specs each job answers for."""
    if campaign.kind == "open_loop":
        groups = open_loop_groups(specs)
        return [(execute_open_loop, (campaign, base, g)) for g in groups], groups
    return [(execute_run, (campaign.mission, base, s, out_dir)) for s in specs], [[s] for s in specs]


def run_campaign(campaign: Campaign, base: RunConfig, executor, out_dir: str | Path, progress=None) -> list[RunRow]:
    """Every run on ``executor``; rows sorted by run index. ``progress(done, total)`` after each job."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = plan_runs(campaign, base)
    job_list, answers = jobs(campaign, base, specs, str(out_dir))
    rows: list[RunRow] = []
    done = 0
    for i, result in executor.run(job_list):
        if isinstance(result, BaseException):  # the worker raised or died: each of its runs failed
            result = [RunRow(s.index, s.seed, s.labels, False, {}, f"{type(result).__name__}: {result}") for s in answers[i]]
        rows += result if isinstance(result, list) else [result]
        done += len(answers[i])
        if progress is not None:
            progress(done, len(specs))
    return sorted(rows, key=lambda r: r.index)
