"""Mission waypoints as MAVLink mission items, and back (shared by the ground station, .plan and WPL).

Each waypoint is one MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL_RELATIVE_ALT (z = -depth_m, the
GCS link's convention): param1 = hold (s), param2 = acceptance radius (m, 0 = the autopilot's),
param4 = yaw (NaN: unchanged). A waypoint's speed is a MAV_CMD_DO_CHANGE_SPEED item before it
(param1 speed type 0 = airspeed, here speed through water; param2 m/s; param3 throttle -1).
Positions in degrees; MISSION_ITEM_INT scales them by 1e7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from cuv_hil.errors import UserError
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.mission.mission_file import Mission, Waypoint

NAV_WAYPOINT = 16
DO_CHANGE_SPEED = 178
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
SUPPORTED_COMMANDS = {NAV_WAYPOINT: "NAV_WAYPOINT", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
_DEG_DIGITS = 7  # MISSION_ITEM_INT's 1e-7 degree: what survives a round trip through a vehicle


@dataclass(frozen=True)
class Item:
    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    autocontinue: bool = True


def to_items(mission: Mission, run_origin: GeoOrigin) -> list[Item]:
    """The mission as items; metres are placed with the mission's origin, else ``run_origin``."""
    origin = mission.origin.geo if mission.origin is not None else run_origin
    out = []
    for wp in mission.waypoints:
        if wp.speed_mps is not None:
            out.append(Item(DO_CHANGE_SPEED, FRAME_MISSION, (0.0, wp.speed_mps, -1.0, 0.0), 0.0, 0.0, 0.0))
        if wp.lat_deg is not None:
            lat, lon = wp.lat_deg, wp.lon_deg
        else:
            lat, lon = ned_to_lat_lon(wp.north_m, wp.east_m, origin)
        out.append(
            Item(
                NAV_WAYPOINT,
                FRAME_GLOBAL_RELATIVE_ALT,
                (wp.hold_s, wp.accept_radius_m or 0.0, 0.0, math.nan),
                round(lat, _DEG_DIGITS),
                round(lon, _DEG_DIGITS),
                -wp.depth_m if wp.depth_m else 0.0,
            )
        )
    return out


def to_waypoints(items: list[Item], source: str) -> tuple[Waypoint, ...]:
    """Waypoints from items; an unsupported command, a bad frame or position is a UserError (one line)."""
    out: list[Waypoint] = []
    speed: float | None = None
    for i, item in enumerate(items):
        where = f"{source}: item {i}"
        if item.command not in SUPPORTED_COMMANDS:
            raise UserError(f"{where}: command = {item.command}: unsupported; supported: "
                            + ", ".join(f"{c} ({n})" for c, n in SUPPORTED_COMMANDS.items()))
        if item.command == DO_CHANGE_SPEED:
            if not (math.isfinite(item.params[1]) and item.params[1] > 0):
                raise UserError(f"{where}: param2 (speed) = {item.params[1]}: must be > 0 m/s")
            speed = item.params[1]
            continue
        if item.frame not in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            raise UserError(f"{where}: frame = {item.frame}: unsupported; waypoints need 3 (GLOBAL_RELATIVE_ALT)")
        for name, value, bound in (("lat", item.lat_deg, 90.0), ("lon", item.lon_deg, 180.0)):
            if not (math.isfinite(value) and -bound <= value <= bound):
                raise UserError(f"{where}: {name} = {value}: must be within [-{bound:g}, {bound:g}] deg")
        if not (math.isfinite(item.alt_m) and -100.0 <= item.alt_m <= 0.0):
            raise UserError(f"{where}: alt = {item.alt_m}: must be within [-100, 0] m (z = -depth, under water)")
        hold, accept = item.params[0], item.params[1]
        if not (math.isfinite(hold) and hold >= 0):
            raise UserError(f"{where}: param1 (hold) = {hold}: must be >= 0 s")
        if not (math.isfinite(accept) and accept >= 0):
            raise UserError(f"{where}: param2 (acceptance radius) = {accept}: must be >= 0 m")
        out.append(
            Waypoint(lat_deg=item.lat_deg, lon_deg=item.lon_deg, depth_m=-item.alt_m + 0.0, hold_s=hold,
                     accept_radius_m=accept or None, speed_mps=speed)
        )
        speed = None
    if not out:
        raise UserError(f"{source}: no waypoint (NAV_WAYPOINT) in the mission")
    return tuple(out)


def estimated_duration_s(waypoints: tuple[Waypoint, ...], origin: GeoOrigin, speed_mps: float = 0.3) -> float:
    """A run long enough for an imported mission: path length at a slow speed, holds, a minute's margin."""
    from cuv_hil.geo import lat_lon_to_ned

    points = [(0.0, 0.0)] + [wp.ned(origin) if wp.lat_deg is None else lat_lon_to_ned(wp.lat_deg, wp.lon_deg, origin)
                             for wp in waypoints]
    length = sum(math.dist(a, b) for a, b in zip(points, points[1:]))
    return math.ceil(length / speed_mps + sum(wp.hold_s for wp in waypoints) + 60.0)


def imported_mission(name: str, waypoints: tuple[Waypoint, ...], origin: GeoOrigin) -> Mission:
    return Mission(name=name, duration_s=estimated_duration_s(waypoints, origin), waypoints=waypoints)


def load_items_file(path: str | Path, parse: Callable[[str, str], list[Item]], run_origin: GeoOrigin) -> Mission:
    """A mission from a planner's file (.plan, WPL 110): read, parse to items, to waypoints."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read: {exc}") from None
    return imported_mission(path.stem, to_waypoints(parse(text, str(path)), str(path)), run_origin)
