"""HIL messages → the autopilot's measurements (SI units), with the autopilot's own constants.

The autopilot knows its sensors the way a real vehicle's autopilot would (its
own atmosphere, water density, declination and geodetic origin, from its own
config), never from the plant's config.
"""

from __future__ import annotations

from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    Measurement,
    PositionFix,
    VelocityMeasurement,
)
from cuv_hil.autopilot.process_params import HilDecoderParams
import math

from cuv_hil.geo import GeoOrigin, heading_from_mag, lat_lon_to_ned
from cuv_hil.mavlink import hil

_PA_PER_HPA = 100.0
_MG_TO_MPS2 = 9.80665 / 1000.0


class HilDecoder:
    def __init__(self, params: HilDecoderParams) -> None:
        self.params = params
        self._origin = GeoOrigin(params.origin_lat_deg, params.origin_lon_deg)
        self._declination_rad = math.radians(params.declination_deg)
        self._pa_per_m = params.water_density_kgpm3 * params.gravity_mps2

    def sensor(self, msg) -> list[Measurement]:
        """HIL_SENSOR → IMU, heading and depth measurements, only for the fields it updated."""
        frame = hil.parse_hil_sensor(msg)
        t_ns = hil.usec_to_t_ns(frame.time_usec)
        out: list[Measurement] = []
        if frame.accel_mps2 is not None and frame.gyro_rads is not None:
            out.append(ImuMeasurement(t_ns, frame.accel_mps2, frame.gyro_rads))
        if frame.mag_gauss is not None:
            out.append(HeadingMeasurement(t_ns, heading_from_mag(frame.mag_gauss, self._declination_rad)))
        if frame.abs_pressure_hpa is not None:
            depth_m = (frame.abs_pressure_hpa - self.params.atmosphere_hpa) * _PA_PER_HPA / self._pa_per_m
            out.append(DepthMeasurement(t_ns, depth_m))
        return out

    def velocity(self, msg) -> VelocityMeasurement:
        """VISION_SPEED_ESTIMATE: the DVL's velocity over ground in body FRD (see docs/hil.md)."""
        return VelocityMeasurement(hil.usec_to_t_ns(msg.usec), (msg.x, msg.y, msg.z))

    def position(self, msg) -> PositionFix:
        north_m, east_m = lat_lon_to_ned(msg.lat / 1e7, msg.lon / 1e7, self._origin)
        sigma_m = msg.eph / 100.0 if msg.eph != 65535 else self.params.gps_default_sigma_m
        return PositionFix(hil.usec_to_t_ns(msg.time_usec), north_m, east_m, sigma_m)

    def truth(self, msg) -> list[Measurement]:
        """HIL_STATE_QUATERNION as perfect sensors: heading, depth, position, body velocity, IMU.

        Only for a config that asks for perfect sensors; the accelerometer reading is
        the specific force (body acceleration minus gravity in the body frame).
        """
        t_ns = hil.usec_to_t_ns(msg.time_usec)
        w, x, y, z = msg.attitude_quaternion
        rot = _rotation_body_to_ned(w, x, y, z)
        heading = math.atan2(rot[1][0], rot[0][0])
        north_m, east_m = lat_lon_to_ned(msg.lat / 1e7, msg.lon / 1e7, self._origin)
        v_ned = (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
        g = self.params.gravity_mps2
        accel = tuple(a * _MG_TO_MPS2 - g * rot[2][i] for i, a in enumerate((msg.xacc, msg.yacc, msg.zacc)))
        return [
            ImuMeasurement(t_ns, accel, (msg.rollspeed, msg.pitchspeed, msg.yawspeed)),
            HeadingMeasurement(t_ns, heading),
            DepthMeasurement(t_ns, -msg.alt / 1000.0),
            VelocityMeasurement(t_ns, tuple(sum(rot[r][c] * v_ned[r] for r in range(3)) for c in range(3))),
            PositionFix(t_ns, north_m, east_m, self.params.perfect_sigma_m),
        ]


def _rotation_body_to_ned(w: float, x: float, y: float, z: float) -> tuple[tuple[float, float, float], ...]:
    """The rotation matrix of a unit quaternion (w, x, y, z): v_ned = R v_body."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
