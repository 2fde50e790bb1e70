"""cuv-hil report FILE --out DIR: plots and an HTML page for a flight."""

from __future__ import annotations

import argparse

from cuv_hil.cli._output import print_json, print_table
from cuv_hil.cli._progress import progress_bar


def register(subparsers) -> None:
    p = subparsers.add_parser("report", help="PNG plots, a table of the flight's figures and an HTML page")
    p.add_argument("file", help="flight log (.mcap) of a run")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for index.html and the PNGs")
    p.add_argument("--json", action="store_true", help="the figures as JSON")
    p.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    from cuv_hil.analysis.report import write_report
    from cuv_hil.errors import UserError

    with progress_bar(not args.json) as progress:
        figs = write_report(args.file, args.out, progress)
    if args.json:
        print_json(figs)
    else:
        rows = [(k, v) for k, v in figs.items() if k not in ("plots", "damaged")]
        print_table(f"flight {args.file}", ("figure", "value"), rows)
    if figs["damaged"]:  # the report holds what was readable; the damage is the user's to know
        raise UserError(f"report written from the readable part only: {figs['damaged']}")
    return 0
