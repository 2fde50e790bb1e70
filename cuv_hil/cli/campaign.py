"""`cuv-hil campaign FILE`: many runs of a mission (seeds × perturbations), locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cuv_hil.cli._output import print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="many runs (seeds x parameter perturbations) on a local process pool or a Dask cluster",
        description="Run every run of a campaign file; write results.csv, summary.json, plots, the failed runs' logs.",
    )
    p.add_argument("file", help="campaign YAML (configs/campaigns/)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="an existing Dask scheduler (default: local processes)")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/campaign-<name>)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(handler=_campaign)


def _campaign(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from cuv_hil.mission.campaign import load_campaign, plan_runs, run_campaign
    from cuv_hil.mission.executors import make_executor
    from cuv_hil.mission.results import write_plots, write_summary, write_table

    campaign, base = load_campaign(args.file)
    total = len(plan_runs(campaign, base))  # a bad perturbation is refused before any worker starts
    executor = make_executor(args.scheduler, args.workers)
    out = Path(args.out or Path("runs") / f"campaign-{campaign.name}")
    start = time.monotonic()
    try:
        with Progress(disable=args.json, transient=True) as bar:
            task = bar.add_task(f"{campaign.name}: {executor.description}", total=total)
            rows = run_campaign(campaign, base, executor, out, progress=lambda done, n: bar.update(task, completed=done))
    finally:
        executor.close()
    wall_s = time.monotonic() - start
    files = write_table(rows, out) + write_plots(rows, out)
    doc = write_summary(rows, out, {"campaign": campaign.name, "kind": campaign.kind, "executor": executor.description,
                                    "wall_time_s": wall_s, "runs_per_minute": 60.0 * len(rows) / wall_s if wall_s else None,
                                    "files": files})
    if args.json:
        print_json(doc)
    else:
        rows_out = [("runs", doc["runs"], ""), ("passed", doc["passed"], f"{doc['pass_rate']:.0%}" if doc["runs"] else ""),
                    ("errors (crashed runs)", doc["errors"], ""), ("wall time", f"{wall_s:.1f}", "s"),
                    ("runs per minute", f"{doc['runs_per_minute']:.1f}", executor.description)]
        for k, pct in doc["percentiles"].items():
            rows_out.append((k, " / ".join(f"{v:.3g}" for v in pct.values()), "p5 / p50 / p95 / max"))
        for w in doc["worst"]:
            rows_out.append((f"worst: run {w['index']}", f"seed {w['seed']}", "passed" if w["passed"] else (w["error"] or "failed")))
        print_table(f"campaign {campaign.name}", ["", "value", ""], rows_out)
        print(f"  wrote {', '.join(files + [str(out / 'summary.json')])}")
    return 0 if doc["passed"] == doc["runs"] else 1
