"""`cuv-hil bench [WHAT] [--json]`: the benchmarks behind the README's performance table.

A group's module is imported only when it runs (some import filterpy/scipy, which
takes seconds), so the parser is built in two steps: the group's name first, then
the group's own options.
"""

from __future__ import annotations

import argparse
import sys

from cuv_hil.cli._output import print_json, print_table
from cuv_hil.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    from cuv_hil.analysis import benchmarks

    lines = "\n".join(f"  {name:<10} {benchmarks.help_line(name)}" for name in benchmarks.names())
    parser = sub.add_parser(
        "bench",
        help="run the benchmarks behind the README's performance table",
        description=(
            "Run benchmarks; every ratio is measured within one run, so a noisy machine shifts both sides.\n"
            "Without WHAT, every group runs. `cuv-hil bench WHAT --help` lists a group's options.\n\n"
            f"groups:\n{lines}"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    parser.add_argument("what", nargs="?", metavar="WHAT", help="one group (default: all)")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(handler=_handle)


def _handle(args: argparse.Namespace) -> int:
    from cuv_hil.analysis import benchmarks

    names = benchmarks.names()
    rest = list(args.rest)
    if args.what is not None and args.what not in names:
        raise UserError(f"bench: unknown group {args.what!r}; choose from {', '.join(names)}")
    chosen = [args.what] if args.what else names
    modules = {name: benchmarks.load(name) for name in chosen}
    from cuv_hil.cli import _Parser  # raises UserError: one line, exit 2

    group_parser = _Parser(
        prog=f"cuv-hil bench {args.what or ''}".strip(),
        description=benchmarks.help_line(args.what) if args.what else "all benchmark groups",
    )
    group_parser.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    if args.what and hasattr(modules[args.what], "add_arguments"):
        modules[args.what].add_arguments(group_parser)
    try:
        options = group_parser.parse_args(rest)
    except SystemExit:  # --help printed the group's help
        return 0
    if not args.what:  # all groups: each with its own defaults
        defaults = {}
        for module in modules.values():
            if hasattr(module, "add_arguments"):
                p = argparse.ArgumentParser()
                module.add_arguments(p)
                defaults.update(vars(p.parse_args([])))
        options = argparse.Namespace(**{**defaults, **vars(options)})
    options.json = options.json or args.json
    return _run_all(options, modules)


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
