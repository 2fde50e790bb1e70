"""`cuv-hil log info|export|recover|merge`: look into, repair and combine flight logs.

A damaged or foreign file prints everything that can be read, then one error line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import orjson

from cuv_hil.cli._output import print_json, print_table
from cuv_hil.errors import UserError

if TYPE_CHECKING:  # the log package is imported by the handlers: building the parser loads none of it
    from cuv_hil.log.scan import Progress


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("log", help="look into, export, repair and merge flight logs (MCAP)")
    parser.set_defaults(handler=lambda args: parser.print_help() or 2)
    inner = parser.add_subparsers(dest="log_command", metavar="COMMAND")

    p = inner.add_parser("info", help="duration, topics, counts, rates, metadata of a flight log")
    p.add_argument("file", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_info)

    p = inner.add_parser("export", help="one topic as CSV, or the MAVLink traffic as a .tlog")
    p.add_argument("file", type=Path)
    p.add_argument("--topic", action="append", help="topic to export (CSV: exactly one; tlog: any raw topics)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--csv", type=Path, metavar="OUT", help="CSV file to write (default: stdout)")
    out.add_argument("--tlog", type=Path, metavar="OUT", help="write the raw MAVLink topics as a .tlog")
    p.set_defaults(handler=_export)

    p = inner.add_parser("recover", help="repair a truncated or corrupted log into a clean, indexed file")
    p.add_argument("in_file", type=Path, metavar="IN")
    p.add_argument("out_file", type=Path, metavar="OUT")
    p.add_argument("--force", action="store_true", help="overwrite OUT")
    p.set_defaults(handler=_recover)

    p = inner.add_parser("merge", help="merge process segments into one time-ordered log")
    p.add_argument("out_file", type=Path, metavar="OUT")
    p.add_argument("segments", type=Path, nargs="+", metavar="SEG")
    p.add_argument("--force", action="store_true", help="overwrite OUT")
    p.set_defaults(handler=_merge)


@contextlib.contextmanager
def _progress(description: str) -> Iterator[Progress | None]:
    """A rich progress bar on an interactive stderr; nothing otherwise."""
    if not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import Progress as Bar

    with Bar(console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=None)
        yield lambda done, total: bar.update(task, completed=done, total=total)


def _open(path: Path, description: str):
    from cuv_hil.log.reader import open_log

    with _progress(description) as progress:
        return open_log(path, progress)


def _decoded(value: str):
    try:
        return orjson.loads(value)
    except orjson.JSONDecodeError:
        return value


def _info(args: argparse.Namespace) -> int:
    log = _open(args.file, f"indexing {args.file.name}")
    summary = log.summary()
    if args.json:
        data = summary.as_dict()
        data["metadata"] = [{"name": n, "data": {k: _decoded(v) for k, v in d.items()}} for n, d in summary.metadata]
        print_json(data)
    else:
        print(f"{summary.path}: {summary.size_bytes} bytes, profile {summary.profile!r}, {summary.library}")
        print(
            f"duration {summary.duration_s:.3f} s ({summary.start_ns / 1e9:.3f} .. {summary.end_ns / 1e9:.3f} s), "
            f"{summary.message_count} messages, {'complete' if summary.complete else 'NOT closed'}"
        )
        print_table(
            "topics",
            ["topic", "schema", "messages", "rate Hz"],
            [(t.topic, t.schema_name, t.count, t.rate_hz) for t in summary.topics],
        )
        for name, data in summary.metadata:
            print(f"metadata {name}:")
            for key, value in data.items():
                print(f"  {key}: {value if len(value) <= 100 else value[:97] + '...'}")
        for name, media_type, size in summary.attachments:
            print(f"attachment {name} ({media_type}, {size} bytes)")
    error = log.damage_error()
    if error is not None:
        raise error
    if summary.foreign:
        from cuv_hil.log.errors import ForeignLogError

        raise ForeignLogError(f"{summary.path} is not a plain cuv-hil flight log: {'; '.join(summary.foreign)}")
    return 0


def _export(args: argparse.Namespace) -> int:
    log = _open(args.file, f"indexing {args.file.name}")
    if args.tlog is not None:
        from cuv_hil.log.tlog import export_tlog

        with _progress(f"writing {args.tlog.name}") as progress:
            report = export_tlog(log, args.tlog, topics=args.topic, progress=progress)
        print(
            f"{args.tlog}: {report.packets} MAVLink packets from {report.datagrams} datagrams "
            f"({report.bad_datagrams} with bytes that are not MAVLink, left out)",
            file=sys.stderr,
        )
        return 0
    from cuv_hil.log.export import export_csv

    if not args.topic or len(args.topic) != 1:
        raise UserError("CSV export needs exactly one --topic")
    if args.csv is None:
        export_csv(log, args.topic[0], sys.stdout)
        return 0
    try:
        out = open(args.csv, "w", newline="")
    except OSError as exc:
        raise UserError(f"cannot create {args.csv}: {exc.strerror or exc}") from exc
    with out, _progress(f"writing {args.csv.name}") as progress:
        rows = export_csv(log, args.topic[0], out, progress=progress)
    print(f"{args.csv}: {rows} rows of {args.topic[0]}", file=sys.stderr)
    return 0


def _recover(args: argparse.Namespace) -> int:
    from cuv_hil.log.recover import recover

    with _progress(f"recovering {args.in_file.name}") as progress:
        report = recover(args.in_file, args.out_file, progress=progress, overwrite=args.force)
    if report.damage:
        first = report.damage[0]
        print(f"{args.in_file}: damage begins at byte {first.offset}: {first.reason}", file=sys.stderr)
    else:
        print(f"{args.in_file}: no damage found", file=sys.stderr)
    print(f"{args.out_file}: {report.messages_saved} messages saved", file=sys.stderr)
    return 0


def _merge(args: argparse.Namespace) -> int:
    from cuv_hil.log.merge import merge

    with _progress(f"merging into {args.out_file.name}") as progress:
        report = merge(args.segments, args.out_file, progress=progress, overwrite=args.force)
    for segment in report.segments:
        for damage in segment.damage:
            print(f"warning: {segment.path} damaged at byte {damage.offset}: {damage.reason}", file=sys.stderr)
    for topic in report.conflicts:
        print(f"warning: topic {topic} carries several schemas in the segments", file=sys.stderr)
    print(f"{args.out_file}: {report.messages} messages from {len(report.segments)} segments", file=sys.stderr)
    return 0
