"""Export one topic of a flight log as CSV: nested fields flattened into columns, time in s.

Columns are the union of every message's fields in order of first appearance (a first
pass collects them), so a field that appears late still gets its column; a message that
lacks a field leaves the cell empty. ``{"pos": {"x": 1}, "q": [1, 0]}`` gives the columns
``pos.x, q.0, q.1``. Booleans are written 1/0.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator, Mapping
from typing import Any, TextIO

from cuv_hil.errors import UserError
from cuv_hil.log.reader import FlightLog
from cuv_hil.log.scan import Progress

_REPORT_EVERY = 5000


def flatten(value: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(column, scalar) pairs of a decoded JSON message."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            yield from flatten(item, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from flatten(item, f"{prefix}.{i}" if prefix else str(i))
    else:
        yield prefix or "value", value


def _cell(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    return "" if value is None else value


def require_topic(log: FlightLog, topic: str) -> None:
    topics = sorted({c.topic for c in log.channels.values()})
    if topic not in topics:
        raise UserError(f"{log.path} has no topic {topic!r}; topics: {', '.join(topics) or 'none'}")


def export_csv(log: FlightLog, topic: str, out: TextIO, *, progress: Progress | None = None) -> int:
    """Write ``topic`` as CSV (first column ``t_s``) to a text stream; returns the number of rows.

    A damaged log exports what it can read, then raises :class:`DamagedLogError`.
    """
    require_topic(log, topic)
    columns: dict[str, None] = {}
    total = 0
    for message in log.messages(topic, allow_damaged=True):
        for name, _ in flatten(message.data):
            columns.setdefault(name)
        total += 1
    rows = 0
    writer = csv.writer(out)
    writer.writerow(["t_s", *columns])
    for message in log.messages(topic, allow_damaged=True):
        cells = dict(flatten(message.data))
        writer.writerow([f"{message.t_ns / 1e9:.9f}", *(_cell(cells.get(c)) for c in columns)])
        rows += 1
        if progress is not None and rows % _REPORT_EVERY == 0:
            progress(rows, total)
    error = log.damage_error()
    if error is not None:
        raise error
    return rows
