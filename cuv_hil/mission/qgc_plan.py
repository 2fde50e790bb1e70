"""QGroundControl ``.plan`` files (JSON), import and export.

The format as QGC writes it: ``{"fileType": "Plan", "version": 1, "groundStation": ...,
"mission": {"version": 2, "firmwareType", "vehicleType", "plannedHomePosition": [lat, lon, alt],
"items": [{"type": "SimpleItem", "command", "frame", "params": [p1..p4, lat, lon, alt],
"autoContinue", "doJumpId", ...}]}, "geoFence": ..., "rallyPoints": ...}``; a NaN parameter
is written as null. vehicleType 12 is MAV_TYPE_SUBMARINE; firmwareType 0 MAV_AUTOPILOT_GENERIC.
Only SimpleItems with the commands of :mod:`cuv_hil.mission.items` are taken; anything else
is a one-line error naming the file, the item, the field and the value.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from cuv_hil.errors import UserError
from cuv_hil.geo import GeoOrigin
from cuv_hil.mission.items import Item, load_items_file, to_items
from cuv_hil.mission.mission_file import Mission

MAV_TYPE_SUBMARINE = 12
MAV_AUTOPILOT_GENERIC = 0


def _param(value: float) -> float | None:
    return None if math.isnan(value) else value


def export_plan(mission: Mission, run_origin: GeoOrigin) -> str:
    home = mission.origin.geo if mission.origin is not None else run_origin
    items = []
    for i, it in enumerate(to_items(mission, run_origin)):
        items.append({
            "autoContinue": it.autocontinue,
            "command": it.command,
            "doJumpId": i + 1,
            "frame": it.frame,
            "params": [_param(p) for p in it.params] + [it.lat_deg, it.lon_deg, it.alt_m],
            "type": "SimpleItem",
        })
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "cuv-hil",
        "mission": {
            "cruiseSpeed": 0.5,
            "firmwareType": MAV_AUTOPILOT_GENERIC,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": 0.5,
            "items": items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, 0],
            "vehicleType": MAV_TYPE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(plan, indent=4)


def _number(value: object, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{where} = {value!r}: must be a number or null")
    return float(value)


def parse_plan(text: str, source: str) -> list[Item]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{source}: not JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        got = doc.get("fileType") if isinstance(doc, dict) else type(doc).__name__
        raise UserError(f"{source}: fileType = {got!r}: a QGroundControl plan has fileType 'Plan'")
    if doc.get("version") != 1:
        raise UserError(f"{source}: version = {doc.get('version')!r}: only plan version 1 is supported")
    mission = doc.get("mission")
    raw_items = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(raw_items, list):
        raise UserError(f"{source}: mission.items = {raw_items!r}: must be a list of items")
    items = []
    for i, raw in enumerate(raw_items):
        where = f"{source}: mission.items[{i}]"
        if not isinstance(raw, dict):
            raise UserError(f"{where} = {raw!r}: must be an object")
        if raw.get("type") != "SimpleItem":
            raise UserError(f"{where}.type = {raw.get('type')!r}: unsupported; only SimpleItem")
        params = raw.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise UserError(f"{where}.params = {params!r}: must be a list of 7 numbers")
        p = [_number(v, f"{where}.params[{k}]") for k, v in enumerate(params)]
        command, frame = raw.get("command"), raw.get("frame")
        for name, value in (("command", command), ("frame", frame)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise UserError(f"{where}.{name} = {value!r}: must be an integer")
        items.append(Item(command, frame, (p[0], p[1], p[2], p[3]), p[4], p[5], p[6], bool(raw.get("autoContinue", True))))
    return items


def load_plan(path: str | Path, run_origin: GeoOrigin) -> Mission:
    return load_items_file(path, parse_plan, run_origin)
