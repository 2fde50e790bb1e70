"""A scripted mission: waypoints, an events timeline and pass/fail criteria (``configs/missions/*.yaml``).

Positions are local NED metres (``north_m``/``east_m``) or latitude/longitude (``lat_deg``/
``lon_deg``, converted with ``origin``); depth is positive down. A surfacing point is a
waypoint at ``depth_m: 0`` (for a GPS fix; give it a ``hold_s``). ``config`` holds dotted overrides
of the run config (``cuv_hil.system.RunConfig``), applied with ``cuv_hil.config.with_overrides``.
Loaded with :func:`load_mission` (``cuv_hil.config.load``): one-line errors naming file, field, value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import Field, model_validator

from cuv_hil.config import Model, load
from cuv_hil.geo import GeoOrigin, lat_lon_to_ned, ned_to_lat_lon

THRUSTERS = ("HL", "HR", "VFL", "VFR", "VBL", "VBR")  # ESC index order (DESIGN.md)
Thruster = Literal["HL", "HR", "VFL", "VFR", "VBL", "VBR"]


class Origin(Model):
    """Local NED (0, 0) of the waypoints given in metres."""

    lat_deg: float = Field(ge=-89, le=89)  # deg
    lon_deg: float = Field(ge=-180, le=180)  # deg

    @property
    def geo(self) -> GeoOrigin:
        return GeoOrigin(self.lat_deg, self.lon_deg)


class Waypoint(Model):
    north_m: float | None = None
    east_m: float | None = None
    lat_deg: float | None = Field(None, ge=-90, le=90)
    lon_deg: float | None = Field(None, ge=-180, le=180)
    depth_m: float = Field(0.0, ge=0, le=100)  # positive down; 100 m: the GCS's max_depth_m
    hold_s: float = Field(0.0, ge=0)  # wait this long once reached (NAV_WAYPOINT param1)
    accept_radius_m: float | None = Field(None, gt=0)  # None: the autopilot's acceptance radius
    speed_mps: float | None = Field(None, gt=0)  # from this waypoint on (DO_CHANGE_SPEED); None: unchanged

    @model_validator(mode="after")
    def _one_position(self) -> "Waypoint":
        local = self.north_m is not None and self.east_m is not None
        geo = self.lat_deg is not None and self.lon_deg is not None
        given = sum(v is not None for v in (self.north_m, self.east_m, self.lat_deg, self.lon_deg))
        if given % 2 or (given and not (local or geo)):
            raise ValueError("a position needs both of its coordinates (north_m and east_m, or lat_deg and lon_deg)")
        if local == geo:
            raise ValueError("give north_m and east_m, or lat_deg and lon_deg" + (" (not both)" if local else ""))
        return self

    @property
    def surface(self) -> bool:
        """A surfacing point (for a GPS fix) is a waypoint at depth 0."""
        return self.depth_m == 0.0

    def ned(self, origin: GeoOrigin) -> tuple[float, float]:
        if self.north_m is not None:
            return self.north_m, self.east_m
        return lat_lon_to_ned(self.lat_deg, self.lon_deg, origin)


class ThrusterFail(Model):
    at_s: float = Field(ge=0)
    kind: Literal["thruster_fail"]
    thruster: Thruster


class ThrusterWeaken(Model):
    at_s: float = Field(ge=0)
    kind: Literal["thruster_weaken"]
    thruster: Thruster
    thrust_scale: float = Field(ge=0, le=1)  # thrust multiplied by this (fouled propeller)


class CurrentChange(Model):
    at_s: float = Field(ge=0)
    kind: Literal["current"]
    mean_ned_mps: tuple[float, float, float]  # the current's new mean (the run's environment must have a current)


class DvlDropout(Model):
    at_s: float = Field(ge=0)
    kind: Literal["dvl_dropout"]
    duration_s: float | None = Field(None, gt=0)  # None: for the rest of the run


class GcsLoss(Model):
    at_s: float = Field(ge=0)
    kind: Literal["gcs_loss"]
    duration_s: float | None = Field(None, gt=0)  # the ground station falls silent (no heartbeats)


class ParamChange(Model):
    at_s: float = Field(ge=0)
    kind: Literal["param"]
    name: str = Field(min_length=1, max_length=16)  # a GCS parameter, set with PARAM_SET
    value: float


Event = Annotated[
    Union[ThrusterFail, ThrusterWeaken, CurrentChange, DvlDropout, GcsLoss, ParamChange], Field(discriminator="kind")
]


class Criteria(Model):
    """Pass/fail; a criterion left None is not checked."""

    all_reached_by_s: float | None = Field(None, gt=0)  # every waypoint reached by this simulated time
    max_cross_track_m: float | None = Field(None, gt=0)  # largest distance of the track from its leg
    max_final_error_m: float | None = Field(None, gt=0)  # horizontal distance to the last waypoint at the end
    max_energy_wh: float | None = Field(None, gt=0)  # thruster electrical energy over the run
    no_failsafe: bool = True  # no plant failsafe (zero thrust) and the autopilot never left AUTO for a failsafe
    expect: Literal["pass", "fail"] = "pass"  # a fault scenario may be shipped to fail its criteria


DEFAULT_CRITERIA = Criteria(max_final_error_m=3.0)


class Mission(Model):
    name: str = Field(min_length=1)
    description: str = ""
    origin: Origin | None = None  # None: the run's own origin (sensors.gps.origin, where the plant's NED is 0)
    duration_s: float = Field(gt=0)  # simulated time of the run
    seed: int = Field(1, ge=0, lt=1 << 63)
    config: dict[str, Any] = {}  # dotted overrides of the run config, e.g. {"environment.current.mean_ned_mps": [...]}
    waypoints: tuple[Waypoint, ...] = Field(min_length=1)
    events: tuple[Event, ...] = ()
    criteria: Criteria = DEFAULT_CRITERIA

    @model_validator(mode="after")
    def _checks(self) -> "Mission":
        times = [e.at_s for e in self.events]
        if times != sorted(times):
            raise ValueError(f"events at_s = {times}: must be in increasing order")
        late = [t for t in times if t >= self.duration_s]
        if late:
            raise ValueError(f"events at_s = {late[0]:g}: after the end of the run (duration_s = {self.duration_s:g})")
        return self

    def ned_waypoints(self, run_origin: GeoOrigin) -> tuple[tuple[float, float, float], ...]:
        """(north_m, east_m, depth_m) of each waypoint in the run's NED frame (origin ``run_origin``)."""
        out = []
        for wp in self.waypoints:
            if wp.lat_deg is None and self.origin is not None:  # metres from the mission's own origin
                lat, lon = ned_to_lat_lon(wp.north_m, wp.east_m, self.origin.geo)
                north, east = lat_lon_to_ned(lat, lon, run_origin)
            else:
                north, east = wp.ned(run_origin)
            out.append((north, east, wp.depth_m))
        return tuple(out)


def load_mission(path: str | Path) -> Mission:
    return load(path, Mission)
