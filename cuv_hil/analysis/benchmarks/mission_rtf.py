"""`cuv-hil bench mission_rtf`: lockstep real-time factor of Fig. 5's ellipse mission, full autopilot in the loop.

``configs/scenarios/paper_fig5.yaml`` (AUTO on the ellipse at 2 m, EKF, the paper's noise) for
``--duration`` simulated seconds, two processes (``cuv-hil run``) and one (``--single-process``),
measured alternately in the same run. The factor is the plant's: simulated time over the wall
time from the autopilot's first answer to the end (start-up excluded).
"""

from __future__ import annotations

import argparse

from cuv_hil.analysis.benchmarks import Progress, Row
from cuv_hil.analysis.paper.hil_trace import scenario
from cuv_hil.launch import launch_run, run_single_process

HELP = "real-time factor of the Fig. 5 ellipse mission in lockstep (EKF, guidance, control), 2 processes and 1"
_TARGET = 10.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run (default 30)")


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    config = scenario("paper_fig5", {"duration_s": args.duration})
    ways = {"two processes": lambda: launch_run(config, should_stop=lambda: False),
            "one process (--single-process)": lambda: run_single_process(config, should_stop=lambda: False)}
    rows = []
    for name, fn in ways.items():
        progress(f"ellipse mission, {name}, {args.duration:g} s simulated")
        summary = fn()
        if not summary.get("ok"):
            raise RuntimeError(f"ellipse mission ({name}) failed: {summary.get('failed')}")
        rtf = summary["plant"]["real_time_factor"]
        rows.append(Row(f"ellipse mission RTF, {name}", rtf, "x real time", f">= {_TARGET:g}x", rtf >= _TARGET,
                        note=f"autopilot in {summary['autopilot'].get('mode', '?')}"))
    return rows
