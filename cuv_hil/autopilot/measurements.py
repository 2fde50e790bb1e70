"""What the autopilot learns from the HIL link, decoded from MAVLink, in SI units.

The autopilot never sees the plant's types: these are built by the autopilot's
HIL decoder from HIL_SENSOR, VISION_SPEED_ESTIMATE and HIL_GPS, so the same
estimator runs behind a real vehicle's sensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from cuv_hil.autopilot.frozen import fast_constructor

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ImuMeasurement:
    t_ns: int
    accel_mps2: Vec3  # specific force, body FRD
    gyro_rads: Vec3  # body rates


@dataclass(frozen=True, slots=True)
class HeadingMeasurement:
    t_ns: int
    heading_rad: float  # from the magnetometer, wrapped to (-pi, pi]


@dataclass(frozen=True, slots=True)
class DepthMeasurement:
    t_ns: int
    depth_m: float  # from absolute pressure, positive down


@dataclass(frozen=True, slots=True)
class VelocityMeasurement:
    t_ns: int
    velocity_body_mps: Vec3  # DVL, body FRD


@dataclass(frozen=True, slots=True)
class PositionFix:
    t_ns: int
    north_m: float  # local NED relative to the configured origin
    east_m: float
    sigma_m: float


Measurement = ImuMeasurement | HeadingMeasurement | DepthMeasurement | VelocityMeasurement | PositionFix

# The decoder makes three of these per 250 Hz tick: built through their slots (``frozen``), the same objects.
new_imu: Callable[[int, Vec3, Vec3], ImuMeasurement] = fast_constructor(ImuMeasurement)
new_heading: Callable[[int, float], HeadingMeasurement] = fast_constructor(HeadingMeasurement)
new_depth: Callable[[int, float], DepthMeasurement] = fast_constructor(DepthMeasurement)
new_velocity: Callable[[int, Vec3], VelocityMeasurement] = fast_constructor(VelocityMeasurement)
new_position_fix: Callable[[int, float, float, float], PositionFix] = fast_constructor(PositionFix)

# One HIL_SENSOR's content, as ``HilDecoder.sensor_sample`` decodes it: (t_ns, accel_mps2, gyro_rads,
# heading_rad, depth_m), None for what the message did not update (accel and gyro: both or neither).
# The 250 Hz tick hands this to an estimator whole (``on_sensor_sample``) instead of three objects.
SensorSample = tuple[int, "Vec3 | None", "Vec3 | None", "float | None", "float | None"]


def sample_measurements(sample: SensorSample) -> list[Measurement]:
    """The sample as the measurements it holds, in the order a tick folds them in: IMU, heading, depth."""
    t_ns, accel, gyro, heading, depth = sample
    out: list[Measurement] = []
    if accel is not None:
        out.append(new_imu(t_ns, accel, gyro))
    if heading is not None:
        out.append(new_heading(t_ns, heading))
    if depth is not None:
        out.append(new_depth(t_ns, depth))
    return out
