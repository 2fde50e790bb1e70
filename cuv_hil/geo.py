"""Local NED <-> WGS84 latitude/longitude, and heading from a magnetometer.

Pure functions shared by the plant (which makes GPS fixes and magnetometer
readings from the truth) and the autopilot (which turns them back into local
metres and a heading); neither may import the other, so they meet here.

Flat earth (equirectangular) about an origin: metres per radian of latitude is
the WGS84 meridian radius of curvature at the origin, metres per radian of
longitude the prime-vertical radius times cos(origin latitude). The mapping is
linear, so a round trip is exact to rounding; against a true geodesic it is off
by a part in ~1e4 at 10 km from the origin (curvature terms dropped), which is
below GPS noise for a harbour-sized work area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]

WGS84_A_M = 6378137.0  # semi-major axis (WGS84 definition)
WGS84_F = 1.0 / 298.257223563  # flattening (WGS84 definition)
_E2 = WGS84_F * (2.0 - WGS84_F)


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """The point where local north = east = 0, with its metres per degree."""

    lat_deg: float
    lon_deg: float
    m_per_deg_lat: float = field(init=False, repr=False)
    m_per_deg_lon: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -89.0 <= self.lat_deg <= 89.0):
            # At the poles a degree of longitude has no length: the flat map breaks down.
            raise ValueError(f"origin latitude {self.lat_deg!r} deg: must be within [-89, 89]")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin longitude {self.lon_deg!r} deg: must be within [-180, 180]")
        lat = math.radians(self.lat_deg)
        w = 1.0 - _E2 * math.sin(lat) ** 2
        meridian_m = WGS84_A_M * (1.0 - _E2) / w**1.5
        prime_vertical_m = WGS84_A_M / math.sqrt(w)
        object.__setattr__(self, "m_per_deg_lat", math.radians(meridian_m))
        object.__setattr__(self, "m_per_deg_lon", math.radians(prime_vertical_m * math.cos(lat)))


def ned_to_lat_lon(north_m: float, east_m: float, origin: GeoOrigin) -> tuple[float, float]:
    """Latitude and longitude (deg) of a local point; longitude wrapped to [-180, 180)."""
    lat = origin.lat_deg + north_m / origin.m_per_deg_lat
    lon = origin.lon_deg + east_m / origin.m_per_deg_lon
    return lat, _wrap_180(lon)


def lat_lon_to_ned(lat_deg: float, lon_deg: float, origin: GeoOrigin) -> tuple[float, float]:
    """Local north and east (m) of a latitude/longitude, the short way round in longitude."""
    north = (lat_deg - origin.lat_deg) * origin.m_per_deg_lat
    east = _wrap_180(lon_deg - origin.lon_deg) * origin.m_per_deg_lon
    return north, east


def wrap_pi(angle_rad: float) -> float:
    """``angle_rad`` wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, math.tau)  # in [-pi, pi]
    return math.pi if wrapped == -math.pi else wrapped


def heading_from_mag(
    field_gauss: Vec3,
    declination_rad: float,
    roll_rad: float = 0.0,
    pitch_rad: float = 0.0,
) -> float:
    """True heading psi (rad, (-pi, pi]) from a body-frame (FRD) magnetometer reading.

    The body field is levelled with the vehicle's roll and pitch (zero: the level
    formula ``atan2(-my, mx)``), which gives the magnetic heading; adding the
    declination (east positive) gives the true heading.
    """
    mx, my, mz = field_gauss
    sin_r, cos_r = math.sin(roll_rad), math.cos(roll_rad)
    sin_p, cos_p = math.sin(pitch_rad), math.cos(pitch_rad)
    level_x = cos_p * mx + sin_p * (sin_r * my + cos_r * mz)
    level_y = cos_r * my - sin_r * mz
    return wrap_pi(math.atan2(-level_y, level_x) + declination_rad)


def _wrap_180(angle_deg: float) -> float:
    return (angle_deg + 180.0) % 360.0 - 180.0
