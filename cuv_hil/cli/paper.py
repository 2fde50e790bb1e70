"""`cuv-hil paper fig4|fig5|fig7|consistency|nees_model|surfacing|current|all --out DIR`: the paper's experiments.

Each runs through the HIL loop in lockstep, both sides in one process (``--single-process``:
the same MAVLink bytes over the same UDP socket pair), writes its PNGs and merges its numbers
into DIR/metrics.json; the runs of the experiments go to ``--jobs`` worker processes.
"""

from __future__ import annotations

import argparse
import os
import threading
from pathlib import Path

from cuv_hil.cli._output import print_table
from cuv_hil.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    from cuv_hil.analysis.paper.report import EXPERIMENTS

    p = sub.add_parser("paper", help="the paper's experiments through the HIL loop: figures and metrics.json",
                       description=__doc__.split("\n\n", 1)[1])
    p.add_argument("what", choices=(*EXPERIMENTS, "all"), help="one experiment, or all of them")
    p.add_argument("--out", required=True, metavar="DIR", help="where the PNGs and metrics.json go (created)")
    p.add_argument("--quick", action="store_true", help="shorter runs, fewer seeds (what the tests run)")
    p.add_argument("--jobs", type=int, default=2, metavar="N", help="worker processes for the runs (default 2)")
    p.add_argument("--update-doc", metavar="FILE",
                   help="rewrite the verdict table of this page (docs/paper.md): the full runs' one, or with --quick the quick runs'")
    p.set_defaults(handler=_handle)


def check_out_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {path}: is a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot create it ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UserError(f"--out {path}: not writable")
    return out


def _handle(args: argparse.Namespace) -> int:
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from cuv_hil.analysis.paper.report import EXPERIMENTS, merge_metrics, summary_rows, update_doc
    from cuv_hil.analysis.paper.runner import run_experiments

    if args.jobs < 1:
        raise UserError(f"--jobs {args.jobs}: must be at least 1")
    if args.update_doc is not None and not Path(args.update_doc).is_file():
        raise UserError(f"--update-doc {args.update_doc}: no such file")
    out = check_out_dir(args.out)
    names = EXPERIMENTS if args.what == "all" else (args.what,)
    lock = threading.Lock()
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn()) as bar:
        tasks = {name: bar.add_task(f"{name}: waiting", total=None) for name in names}

        def progress(name: str):
            return lambda text: bar.update(tasks[name], description=text)

        def done(name: str, result: dict) -> None:
            with lock:
                merge_metrics(out / "metrics.json", {name: result})
            bar.update(tasks[name], description=f"{name}: done", total=1, completed=1)

        results = run_experiments(names, out, quick=args.quick, jobs=args.jobs, progress=progress, done=done)
    metrics = merge_metrics(out / "metrics.json", {})
    if args.update_doc is not None:
        update_doc(Path(args.update_doc), metrics, "verdicts-quick" if args.quick else "verdicts")
    print_table(f"paper experiments ({out / 'metrics.json'})", ("experiment", "numbers", "verdict"),
                summary_rows({k: v for k, v in metrics.items() if k in results}))
    return 0
