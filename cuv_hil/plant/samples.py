"""Sensor samples the plant produces, one type per sensor.

A sensor returns one of these when it is due and ``None`` otherwise. The bridge
turns them into MAVLink (HIL_SENSOR, VISION_SPEED_ESTIMATE, HIL_GPS); the flight
log records them as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

from cuv_hil.plant.state import Vec3


@dataclass(frozen=True, slots=True)
class ImuSample:
    t_ns: int
    accel_mps2: Vec3  # specific force in body FRD (what an accelerometer reads: at rest ~ (0, 0, -9.81))
    gyro_rads: Vec3  # body rates p, q, r


@dataclass(frozen=True, slots=True)
class MagSample:
    t_ns: int
    field_gauss: Vec3  # body FRD; level heading = atan2(-my, mx)


@dataclass(frozen=True, slots=True)
class PressureSample:
    t_ns: int
    abs_pressure_hpa: float  # absolute, atmosphere included
    temperature_degc: float


@dataclass(frozen=True, slots=True)
class DvlSample:
    t_ns: int
    velocity_body_mps: Vec3  # over ground, body FRD


@dataclass(frozen=True, slots=True)
class GpsSample:
    t_ns: int
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level (0 at the surface)
    vel_ned_mps: Vec3
    eph_m: float  # horizontal accuracy (1 sigma)
    satellites: int


Sample = ImuSample | MagSample | PressureSample | DvlSample | GpsSample
