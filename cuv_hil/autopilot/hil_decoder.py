"""HIL messages → the autopilot's measurements (SI units), with the autopilot's own constants.

The autopilot knows its sensors the way a real vehicle's autopilot would (its
own atmosphere, water density, declination and geodetic origin, from its own
config), never from the plant's config.
"""

from __future__ import annotations

import math

from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    Measurement,
    PositionFix,
    SensorSample,
    VelocityMeasurement,
    new_position_fix,
    new_velocity,
    sample_measurements,
)
from cuv_hil.autopilot.process_params import HilDecoderParams
from cuv_hil.geo import GeoOrigin, lat_lon_to_ned
from cuv_hil.mavlink import hil

_PA_PER_HPA = 100.0
_MG_TO_MPS2 = 9.80665 / 1000.0
_IMU_BITS = hil.ACCEL_BITS | hil.GYRO_BITS  # an IMU sample needs both
_MAG_BITS, _ABS_PRESSURE_BIT = hil.MAG_BITS, hil.ABS_PRESSURE_BIT
_atan2, _remainder, _PI, _TAU = math.atan2, math.remainder, math.pi, math.tau
# HIL_SENSOR's wire order, as ``sensor_sample_fields`` unpacks it (pymavlink's class says it)
_SENSOR_WIRE = ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag", "abs_pressure",
                "diff_pressure", "pressure_alt", "temperature", "fields_updated", "id")
if tuple(hil.mavlink2.MAVLink_hil_sensor_message.ordered_fieldnames) != _SENSOR_WIRE:
    raise ImportError("pymavlink's HIL_SENSOR wire order is not the one sensor_sample_fields reads")


class HilDecoder:
    def __init__(self, params: HilDecoderParams) -> None:
        self.params = params
        self._origin = GeoOrigin(params.origin_lat_deg, params.origin_lon_deg)
        self._declination_rad = math.radians(params.declination_deg)
        self._pa_per_m = params.water_density_kgpm3 * params.gravity_mps2
        self._atmosphere_hpa = params.atmosphere_hpa

    def sensor(self, msg) -> list[Measurement]:
        """HIL_SENSOR → IMU, heading and depth measurements, only for the fields it updated."""
        return sample_measurements(self.sensor_sample(msg))

    def sensor_sample(self, msg) -> SensorSample:
        """HIL_SENSOR → (t_ns, accel, gyro, heading, depth), None for a field it did not update.

        ``hil.parse_hil_sensor``'s reading of ``fields_updated`` (accel and gyro each need all
        three bits, the magnetometer too, the pressure its bit), straight from the message's
        fields: this runs every 250 Hz tick, and the intermediate frame cost as much as the rest.
        A message the link's codec handed on with its wire tuple (``_cuv_fields``, not yet read
        otherwise) is read from the tuple: the same values.
        """
        t = msg.__dict__.get("_cuv_fields")
        if t is not None:
            return self.sensor_sample_fields(t)
        f = msg.fields_updated
        if f & _IMU_BITS == _IMU_BITS:
            accel, gyro = (msg.xacc, msg.yacc, msg.zacc), (msg.xgyro, msg.ygyro, msg.zgyro)
        else:
            accel = gyro = None
        heading = None
        if f & _MAG_BITS == _MAG_BITS:  # _level_heading_rad written out (a call less per tick)
            mz = msg.zmag
            wrapped = _remainder(_atan2(-(msg.ymag - 0.0 * mz), msg.xmag + 0.0 * (0.0 * msg.ymag + mz))
                                 + self._declination_rad, _TAU)
            heading = _PI if wrapped == -_PI else wrapped
        depth = (msg.abs_pressure - self._atmosphere_hpa) * _PA_PER_HPA / self._pa_per_m if f & _ABS_PRESSURE_BIT else None
        return msg.time_usec * 1000, accel, gyro, heading, depth  # (t_ns: hil.usec_to_t_ns)

    def sensor_sample_fields(self, t: tuple) -> SensorSample:
        """:meth:`sensor_sample` of HIL_SENSOR's unpacked payload (wire order, ``_SENSOR_WIRE``)."""
        time_usec, xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag, abs_pressure, _, _, _, f, _ = t
        if f & _IMU_BITS == _IMU_BITS:
            accel, gyro = (xacc, yacc, zacc), (xgyro, ygyro, zgyro)
        else:
            accel = gyro = None
        heading = None
        if f & _MAG_BITS == _MAG_BITS:
            wrapped = _remainder(_atan2(-(ymag - 0.0 * zmag), xmag + 0.0 * (0.0 * ymag + zmag))
                                 + self._declination_rad, _TAU)
            heading = _PI if wrapped == -_PI else wrapped
        depth = (abs_pressure - self._atmosphere_hpa) * _PA_PER_HPA / self._pa_per_m if f & _ABS_PRESSURE_BIT else None
        return time_usec * 1000, accel, gyro, heading, depth

    def _level_heading_rad(self, mx: float, my: float, mz: float) -> float:
        """``geo.heading_from_mag`` of a level vehicle, the same floats: its roll and pitch terms with
        sin 0 = 0 and cos 0 = 1 written as constants (kept: they decide the sign of a zero and NaN/inf)."""
        level_x = mx + 0.0 * (0.0 * my + mz)
        level_y = my - 0.0 * mz
        wrapped = _remainder(_atan2(-level_y, level_x) + self._declination_rad, _TAU)  # geo.wrap_pi
        return _PI if wrapped == -_PI else wrapped

    def velocity(self, msg) -> VelocityMeasurement:
        """VISION_SPEED_ESTIMATE: the DVL's velocity over ground in body FRD (see docs/hil.md)."""
        return new_velocity(msg.usec * 1000, (msg.x, msg.y, msg.z))

    def position(self, msg) -> PositionFix:
        north_m, east_m = lat_lon_to_ned(msg.lat / 1e7, msg.lon / 1e7, self._origin)
        sigma_m = msg.eph / 100.0 if msg.eph != 65535 else self.params.gps_default_sigma_m
        return new_position_fix(msg.time_usec * 1000, north_m, east_m, sigma_m)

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
