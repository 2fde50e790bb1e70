"""QGC WPL 110 text missions (QGroundControl, MAVProxy ``wp save``), import and export.

Line 1 ``QGC WPL 110``; then one item a line, tab-separated:
``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``. Our missions have no
home item: seq 0 is the first real item (the GCS link's convention). On import a line 0
with current = 1 and frame 0 (MAV_FRAME_GLOBAL, the home that QGC and MAVProxy write) is
taken as home and skipped.
"""

from __future__ import annotations

import math
from pathlib import Path

from cuv_hil.errors import UserError
from cuv_hil.geo import GeoOrigin
from cuv_hil.mission.items import Item, load_items_file, to_items
from cuv_hil.mission.mission_file import Mission

HEADER = "QGC WPL 110"
_FIELDS = ("seq", "current", "frame", "command", "p1", "p2", "p3", "p4", "lat", "lon", "alt", "autocontinue")
_FRAME_GLOBAL = 0


def _fmt(value: float) -> str:
    return "nan" if math.isnan(value) else repr(float(value))


def export_wpl(mission: Mission, run_origin: GeoOrigin) -> str:
    lines = [HEADER]
    for seq, it in enumerate(to_items(mission, run_origin)):
        fields = [str(seq), "0", str(it.frame), str(it.command), *(_fmt(p) for p in it.params),
                  _fmt(it.lat_deg), _fmt(it.lon_deg), _fmt(it.alt_m), "1" if it.autocontinue else "0"]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def parse_wpl(text: str, source: str) -> list[Item]:
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        got = lines[0].strip()[:40] if lines else ""
        raise UserError(f"{source}: line 1 = {got!r}: a WPL file starts with {HEADER!r}")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.strip().split("\t")
        if len(parts) != len(_FIELDS):
            raise UserError(f"{source}: line {n}: {len(parts)} tab-separated fields, expected {len(_FIELDS)} ({' '.join(_FIELDS)})")
        values = []
        for name, text_value in zip(_FIELDS, parts):
            try:
                values.append(int(text_value) if name in ("seq", "current", "frame", "command", "autocontinue") else float(text_value))
            except ValueError:
                raise UserError(f"{source}: line {n}: {name} = {text_value!r}: not a number") from None
        seq, current, frame, command, p1, p2, p3, p4, lat, lon, alt, auto = values
        if seq == 0 and current == 1 and frame == _FRAME_GLOBAL and not items:
            continue  # the home item of QGC and MAVProxy
        items.append(Item(command, frame, (p1, p2, p3, p4), lat, lon, alt, bool(auto)))
    return items


def load_wpl(path: str | Path, run_origin: GeoOrigin) -> Mission:
    return load_items_file(path, parse_wpl, run_origin)
