"""`cuv-hil bench [WHAT] [--json]`: the benchmarks behind the README's performance table."""

from __future__ import annotations

import argparse
import sys

from cuv_hil.cli._output import print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    from cuv_hil.analysis import benchmarks

    parser = sub.add_parser(
        "bench",
        help="run the benchmarks behind the README's performance table",
        description="Run benchmarks; every ratio is measured within one run, so a noisy machine shifts both sides.",
    )
    parser.set_defaults(handler=lambda args: _run_all(args, benchmarks.groups()))
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    inner = parser.add_subparsers(dest="bench_group", metavar="WHAT")
    for name, module in benchmarks.groups().items():
        p = inner.add_parser(name, help=module.HELP, description=module.HELP)
        p.add_argument("--json", action="store_true", help="print the rows as one JSON object")
        if hasattr(module, "add_arguments"):
            module.add_arguments(p)
        p.set_defaults(handler=lambda args, name=name, module=module: _run_all(args, {name: module}))


def _run_all(args: argparse.Namespace, groups: dict) -> int:
    def progress(text: str) -> None:
        if not args.json:
            print(f"  {text}", file=sys.stderr, flush=True)

    results = {}
    for name, module in groups.items():
        if not args.json:
            print(f"bench {name}", file=sys.stderr, flush=True)
        results[name] = module.run(args, progress)
    if args.json:
        print_json({name: [row.as_dict() for row in rows] for name, rows in results.items()})
    else:
        for name, rows in results.items():
            print_table(
                f"cuv-hil bench {name}",
                ["measurement", "value", "unit", "target", "ok", "note"],
                [(r.name, r.value, r.unit, r.target, "" if r.ok is None else ("yes" if r.ok else "NO"), r.note) for r in rows],
            )
    failed = [r for rows in results.values() for r in rows if r.ok is False]
    return 1 if failed else 0
