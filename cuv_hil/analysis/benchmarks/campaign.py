"""`cuv-hil bench campaign`: campaign throughput, 1 vs 2 local workers, and the batched open-loop path.

- closed loop: the ellipse mission (``configs/missions/ellipse.yaml``, optionally cut to
  ``--duration`` s and then judged by "no failsafe" only, so that a cut run passes as a full
  lap does and costs what a passed run costs) in lockstep, ``--runs`` seeds, on a local pool of 1 and then 2 worker
  processes; missions per minute and the scaling (target >= 1.8x on 2 cores; the pools'
  start-up is part of the figure, as it is of a campaign);
- open loop: the surge step response over +-20 % Table 2 draws on the batched plant,
  runs per minute with 1 worker.
The 1-minute load average is reported with each row: on a shared host it moves the figures.
So is the CPU the workers used per second of wall time per worker ("busy"): near 100 % the
runs had their cores to themselves and the scaling is the code's; well below, the host was
shared (a worker waiting for a core) and the scaling says little about the code.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from pathlib import Path

from cuv_hil.analysis.benchmarks import Progress, Row
from cuv_hil.paths import CONFIG_DIR

HELP = "campaign throughput: ellipse missions/min with 1 and 2 workers (lockstep), batched open-loop runs/min"


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 1")
    return value


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=_positive_int, default=8,
                   help="closed-loop missions per pool size (default 8: with 4, the last run of unequal length leaves a worker idle)")
    p.add_argument("--duration", type=_positive, help="cut the ellipse mission to this many simulated s (default: all of it)")
    p.add_argument("--open-loop-draws", type=_positive_int, default=4, help="parameter draws of the open-loop campaign (x 20 seeds)")
    p.add_argument("--own-sessions", action="store_true",
                   help="each worker in its own session (its own autogroup share on a loaded Linux host)")


def _load() -> str:
    return f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's workers, once reaped
    return usage.ru_utime + usage.ru_stime


def _timed(campaign, base, workers: int, out: Path, own_sessions: bool = False) -> tuple[float, int, int, float]:
    """(wall s, runs, runs with an error, busy: worker CPU / (wall x workers))."""
    from cuv_hil.mission.campaign import run_campaign
    from cuv_hil.mission.executors import LocalPool

    cpu0, start = _children_cpu_s(), time.monotonic()
    rows = run_campaign(campaign, base, LocalPool(workers, own_sessions=own_sessions), out)
    wall = time.monotonic() - start
    return wall, len(rows), sum(bool(r.error) for r in rows), (_children_cpu_s() - cpu0) / (wall * workers)


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    import tempfile

    from cuv_hil.mission.campaign import Campaign, OpenLoop, Scale, Seeds
    from cuv_hil.mission.mission_file import Criteria, load_mission
    from cuv_hil.system import load_run_config

    runs = getattr(args, "runs", 4)
    duration = getattr(args, "duration", None)
    draws = getattr(args, "open_loop_draws", 4)
    own = getattr(args, "own_sessions", False)
    pools = " (each worker its own session)" if own else ""
    base = load_run_config()
    mission = load_mission(CONFIG_DIR / "missions" / "ellipse.yaml")
    if duration is not None:  # a cut lap cannot meet the lap's criteria: judged by no failsafe only, like a full lap
        mission = mission.model_copy(update={"duration_s": duration, "criteria": Criteria()})
    closed = Campaign(name="bench", mission=mission, seeds=Seeds(start=1, count=runs))
    rows: list[Row] = []
    per_minute = {}
    with tempfile.TemporaryDirectory(prefix="cuv-hil-bench-campaign-") as tmp:
        for workers in (1, 2):
            progress(f"{runs} ellipse missions ({mission.duration_s:g} s simulated each), {workers} worker(s)")
            load0 = os.getloadavg()[0]
            wall, n, errors, busy = _timed(closed, base, workers, Path(tmp) / f"w{workers}", own)
            per_minute[workers] = 60.0 * n / wall
            rows.append(Row(f"ellipse missions, lockstep, {workers} worker(s){pools}", per_minute[workers], "missions/min",
                            note=f"{n} runs in {wall:.0f} s, {errors} errors; busy {100 * busy:.0f} %; "
                                 f"load {load0:.1f} -> {_load()}"))
        scaling = per_minute[2] / per_minute[1]
        rows.append(Row("scaling, 2 workers vs 1", scaling, "x", ">= 1.8x", scaling >= 1.8, _load()))
        open_loop = Campaign(
            name="bench_open_loop", kind="open_loop", seeds=Seeds(start=1, count=20), draws=draws,
            open_loop=OpenLoop(duty_pct=100.0, duration_s=15.0),
            perturbations=(Scale(kind="scale", field="vehicle.hydrodynamics.surge.mass_kg", spread_pct=20),
                           Scale(kind="scale", field="vehicle.hydrodynamics.surge.drag_linear_kg_s", spread_pct=20)),
        )
        progress(f"open-loop step responses on the batched plant: {draws} draws x 20 seeds, 1 worker")
        wall, n, errors, _ = _timed(open_loop, base, 1, Path(tmp) / "ol")
        rows.append(Row("open-loop step responses (15 s), batched plant, 1 worker", 60.0 * n / wall, "runs/min",
                        note=f"{n} runs in {wall:.0f} s, {errors} errors; {_load()}"))
    return rows
