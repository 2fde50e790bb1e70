"""Local NED <-> latitude/longitude about an origin, angle wrapping, heading from a magnetometer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cuv_hil.geo import GeoOrigin, heading_from_mag, lat_lon_to_ned, ned_to_lat_lon, wrap_pi

LYTTELTON = GeoOrigin(-43.615, 172.730)


def test_round_trip_within_a_millimetre_over_ten_kilometres():
    # GIVEN points on a 10 km disc around the Lyttelton origin
    rng = np.random.default_rng(1)
    radius = 10_000.0 * np.sqrt(rng.uniform(0, 1, 2000))
    bearing = rng.uniform(-math.pi, math.pi, 2000)
    for north, east in zip((radius * np.cos(bearing)).tolist(), (radius * np.sin(bearing)).tolist()):
        # WHEN converted to latitude/longitude and back
        lat, lon = ned_to_lat_lon(north, east, LYTTELTON)
        back_n, back_e = lat_lon_to_ned(lat, lon, LYTTELTON)
        # THEN the point comes back within 1 mm
        assert math.hypot(back_n - north, back_e - east) < 1e-3


def test_metres_per_degree_match_the_wgs84_ellipsoid_at_45_degrees():
    # GIVEN an origin at 45 deg N, where the WGS84 series give 111,131.75 m per degree of latitude
    # (111132.92 - 559.82 cos 2phi + 1.175 cos 4phi) and 78,846.8 m per degree of longitude
    # (111412.84 cos phi - 93.5 cos 3phi + 0.118 cos 5phi), the standard series
    origin = GeoOrigin(45.0, 0.0)
    # WHEN one degree north and one degree east are mapped
    north, _ = lat_lon_to_ned(46.0, 0.0, origin)
    _, east = lat_lon_to_ned(45.0, 1.0, origin)
    # THEN the lengths are those of the ellipsoid at the origin (flat-earth: local radii)
    assert north == pytest.approx(111_131.75, abs=0.5)
    assert east == pytest.approx(78_846.8, abs=0.5)


def test_north_is_latitude_and_east_is_longitude_in_the_southern_hemisphere():
    lat, lon = ned_to_lat_lon(1000.0, 0.0, LYTTELTON)
    assert lat > LYTTELTON.lat_deg and lon == pytest.approx(LYTTELTON.lon_deg, abs=1e-12)
    lat, lon = ned_to_lat_lon(0.0, 1000.0, LYTTELTON)
    assert lon > LYTTELTON.lon_deg and lat == pytest.approx(LYTTELTON.lat_deg, abs=1e-12)


def test_longitude_wraps_across_the_antimeridian():
    # GIVEN an origin 0.001 deg west of the antimeridian
    origin = GeoOrigin(-43.0, 179.999)
    # WHEN a point 1 km east is mapped
    lat, lon = ned_to_lat_lon(0.0, 1000.0, origin)
    # THEN its longitude is on the other side (negative), and it maps back to 1 km east, not 40,000 km west
    assert -180.0 <= lon < -179.9
    north, east = lat_lon_to_ned(lat, lon, origin)
    assert east == pytest.approx(1000.0, abs=1e-6) and abs(north) < 1e-6


@pytest.mark.parametrize("lat, lon", [(90.0, 0.0), (-89.5, 0.0), (0.0, 181.0), (float("nan"), 0.0)])
def test_bad_origin_refused(lat, lon):
    with pytest.raises(ValueError, match="origin"):
        GeoOrigin(lat, lon)


@pytest.mark.parametrize(
    "angle, wrapped",
    [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi), (1.5 * math.pi, -0.5 * math.pi), (-7.0, -7.0 + math.tau)],
)
def test_wrap_pi_lands_in_minus_pi_exclusive_to_pi_inclusive(angle, wrapped):
    assert wrap_pi(angle) == pytest.approx(wrapped, abs=1e-12)


def _body_field(psi: float, theta: float, phi: float, declination: float, dip: float, total: float = 0.55) -> tuple:
    """The field in body FRD by an explicit rotation matrix R = Rz(psi) Ry(theta) Rx(phi) (body -> NED)."""
    horizontal = total * math.cos(dip)
    field_ned = np.array([horizontal * math.cos(declination), horizontal * math.sin(declination), total * math.sin(dip)])
    cz, sz, cy, sy, cx, sx = math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return tuple((rz @ ry @ rx).T @ field_ned)


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0, math.pi - 0.01, -math.pi + 0.01])
def test_heading_from_mag_level_is_true_heading_with_declination_added(psi):
    # GIVEN a level vehicle at true heading psi in a field 24 deg east of true north, dipping -69 deg
    declination = math.radians(24.0)
    field = _body_field(psi, 0.0, 0.0, declination, math.radians(-69.0))
    # WHEN the heading is computed from the field
    # THEN it is psi; without the declination it is the magnetic heading psi - 24 deg
    assert heading_from_mag(field, declination) == pytest.approx(psi, abs=1e-12)
    assert heading_from_mag(field, 0.0) == pytest.approx(wrap_pi(psi - declination), abs=1e-12)


@pytest.mark.parametrize("psi, theta, phi", [(1.0, 0.3, -0.2), (-2.5, -0.4, 0.5), (0.0, 0.1, 0.1)])
def test_heading_from_mag_tilt_compensated_with_roll_and_pitch(psi, theta, phi):
    # GIVEN a tilted vehicle (the level formula would be off by degrees with a -69 deg dip)
    declination = math.radians(24.0)
    field = _body_field(psi, theta, phi, declination, math.radians(-69.0))
    assert abs(wrap_pi(heading_from_mag(field, declination) - psi)) > 0.01
    # WHEN roll and pitch are given THEN the true heading comes back
    assert heading_from_mag(field, declination, roll_rad=phi, pitch_rad=theta) == pytest.approx(psi, abs=1e-12)
