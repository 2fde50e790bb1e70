"""HIL messages: pure builders and parsers, SI units in, MAVLink units on the wire.

Plant → autopilot: HIL_SENSOR (IMU, magnetometer, absolute pressure, temperature,
``fields_updated`` naming only the fields fresh this tick), VISION_SPEED_ESTIMATE
(the DVL, as BlueOS feeds ArduSub), HIL_GPS (only when surfaced), and
HIL_STATE_QUATERNION (ground truth). Autopilot → plant: SERVO_OUTPUT_RAW (PWM µs,
the default) or PX4's HIL_ACTUATOR_CONTROLS (−1…1, ``flags`` bit 0 = lockstep,
``mode`` bit 128 = armed).

Lockstep pairing: an actuator message answers the HIL_SENSOR whose ``time_usec``
it carries. SERVO_OUTPUT_RAW has only a 32-bit ``time_usec``, so answers are
compared modulo 2**32 (it wraps after 71 minutes of simulated time).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Callable, Sequence

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before any mavutil import)
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink.esc_status import ESCS_PER_MESSAGE, MAVLINK_MSG_ID_ESC_STATUS, MAVLink_esc_status_message  # noqa: F401

Vec3 = tuple[float, float, float]

# HIL_SENSOR.fields_updated bits (MAVLink common, HIL_SENSOR_UPDATED_FLAGS).
ACCEL_BITS = 0x7
GYRO_BITS = 0x38
MAG_BITS = 0x1C0
ABS_PRESSURE_BIT = 0x200
TEMPERATURE_BIT = 0x1000

HIL_ACTUATOR_ARMED_MODE = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED  # 128
HIL_ACTUATOR_LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
SERVO_CHANNELS = 16
_U32 = 1 << 32
_INT16_MAX = 32767
_GPS_FIX_3D = 3

ID_HIL_SENSOR = mavlink2.MAVLINK_MSG_ID_HIL_SENSOR
ID_HIL_GPS = mavlink2.MAVLINK_MSG_ID_HIL_GPS
ID_HIL_STATE_QUATERNION = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
ID_VISION_SPEED_ESTIMATE = mavlink2.MAVLINK_MSG_ID_VISION_SPEED_ESTIMATE
ID_SERVO_OUTPUT_RAW = mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
ID_HIL_ACTUATOR_CONTROLS = mavlink2.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
ID_MANUAL_CONTROL = mavlink2.MAVLINK_MSG_ID_MANUAL_CONTROL
ID_ESC_STATUS = MAVLINK_MSG_ID_ESC_STATUS


def t_ns_to_usec(t_ns: int) -> int:
    return t_ns // 1000


def usec_to_t_ns(time_usec: int) -> int:
    return time_usec * 1000


# ---------------------------------------------------------------- plant → autopilot


def hil_sensor(
    time_usec: int,
    *,
    accel_mps2: Vec3 | None = None,
    gyro_rads: Vec3 | None = None,
    mag_gauss: Vec3 | None = None,
    abs_pressure_hpa: float | None = None,
    temperature_degc: float | None = None,
    sensor_id: int = 0,
) -> mavlink2.MAVLink_hil_sensor_message:
    """HIL_SENSOR with ``fields_updated`` naming exactly the fields given (the rest are 0)."""
    fields = 0
    ax = ay = az = gx = gy = gz = mx = my = mz = 0.0
    if accel_mps2 is not None:
        ax, ay, az = accel_mps2
        fields |= ACCEL_BITS
    if gyro_rads is not None:
        gx, gy, gz = gyro_rads
        fields |= GYRO_BITS
    if mag_gauss is not None:
        mx, my, mz = mag_gauss
        fields |= MAG_BITS
    pressure = 0.0
    if abs_pressure_hpa is not None:
        pressure = abs_pressure_hpa
        fields |= ABS_PRESSURE_BIT
    temperature = 0.0
    if temperature_degc is not None:
        temperature = temperature_degc
        fields |= TEMPERATURE_BIT
    return mavlink2.MAVLink_hil_sensor_message(
        time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, pressure, 0.0, 0.0, temperature, fields, sensor_id
    )


def vision_speed_estimate(
    time_usec: int, velocity_mps: Vec3, variance_m2ps2: float
) -> mavlink2.MAVLink_vision_speed_estimate_message:
    """The DVL's velocity with a diagonal covariance (row-major 3×3)."""
    v = variance_m2ps2
    covariance = (v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v)
    return mavlink2.MAVLink_vision_speed_estimate_message(
        time_usec, velocity_mps[0], velocity_mps[1], velocity_mps[2], covariance, 0
    )


def hil_gps(
    time_usec: int,
    *,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    vel_ned_mps: Vec3,
    eph_m: float,
    satellites: int,
) -> mavlink2.MAVLink_hil_gps_message:
    vn, ve, vd = vel_ned_mps
    ground_speed = math.hypot(vn, ve)
    cog_cdeg = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000
    return mavlink2.MAVLink_hil_gps_message(
        time_usec,
        _GPS_FIX_3D,
        int(round(lat_deg * 1e7)),
        int(round(lon_deg * 1e7)),
        int(round(alt_m * 1000.0)),
        min(int(round(eph_m * 100.0)), 65534),
        65535,  # epv unknown
        min(int(round(ground_speed * 100.0)), 65534),
        _clamp_i16(vn * 100.0),
        _clamp_i16(ve * 100.0),
        _clamp_i16(vd * 100.0),
        cog_cdeg,
        satellites,
    )


def hil_state_quaternion(
    time_usec: int,
    *,
    euler_rad: Vec3,
    rates_rads: Vec3,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    vel_ned_mps: Vec3,
    accel_body_mps2: Vec3,
) -> mavlink2.MAVLink_hil_state_quaternion_message:
    """Ground truth: attitude quaternion (w, x, y, z), position, velocity (cm/s), accel (mG)."""
    mg = 1000.0 / 9.80665
    return mavlink2.MAVLink_hil_state_quaternion_message(
        time_usec,
        quaternion_from_euler(*euler_rad),
        rates_rads[0],
        rates_rads[1],
        rates_rads[2],
        int(round(lat_deg * 1e7)),
        int(round(lon_deg * 1e7)),
        int(round(alt_m * 1000.0)),
        _clamp_i16(vel_ned_mps[0] * 100.0),
        _clamp_i16(vel_ned_mps[1] * 100.0),
        _clamp_i16(vel_ned_mps[2] * 100.0),
        0,
        0,
        _clamp_i16(accel_body_mps2[0] * mg),
        _clamp_i16(accel_body_mps2[1] * mg),
        _clamp_i16(accel_body_mps2[2] * mg),
    )


def quaternion_from_euler(phi_rad: float, theta_rad: float, psi_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX (yaw, pitch, roll) rotation body → NED."""
    cr, sr = math.cos(phi_rad / 2), math.sin(phi_rad / 2)
    cp, sp = math.cos(theta_rad / 2), math.sin(theta_rad / 2)
    cy, sy = math.cos(psi_rad / 2), math.sin(psi_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _clamp_i16(value: float) -> int:
    v = round(value)  # an int (round of a float without digits); NaN/inf raise as int() would
    return v if -_INT16_MAX <= v <= _INT16_MAX else (_INT16_MAX if v > 0 else -_INT16_MAX)


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """A HIL_SENSOR read back: only the fields its ``fields_updated`` names, others ``None``."""

    time_usec: int
    sensor_id: int
    accel_mps2: Vec3 | None
    gyro_rads: Vec3 | None
    mag_gauss: Vec3 | None
    abs_pressure_hpa: float | None
    temperature_degc: float | None


def parse_hil_sensor(msg: mavlink2.MAVLink_hil_sensor_message) -> SensorFrame:
    f = msg.fields_updated
    return SensorFrame(
        time_usec=msg.time_usec,
        sensor_id=msg.id,
        accel_mps2=(msg.xacc, msg.yacc, msg.zacc) if f & ACCEL_BITS == ACCEL_BITS else None,
        gyro_rads=(msg.xgyro, msg.ygyro, msg.zgyro) if f & GYRO_BITS == GYRO_BITS else None,
        mag_gauss=(msg.xmag, msg.ymag, msg.zmag) if f & MAG_BITS == MAG_BITS else None,
        abs_pressure_hpa=msg.abs_pressure if f & ABS_PRESSURE_BIT else None,
        temperature_degc=msg.temperature if f & TEMPERATURE_BIT else None,
    )


# ---------------------------------------------------------------- autopilot → plant


def servo_output_raw(time_usec: int, pwm_us: Sequence[int]) -> mavlink2.MAVLink_servo_output_raw_message:
    """SERVO_OUTPUT_RAW, channel 1 = ``pwm_us[0]``; unused channels 0 (no pulse)."""
    if len(pwm_us) > SERVO_CHANNELS:
        raise ValueError(f"SERVO_OUTPUT_RAW carries at most {SERVO_CHANNELS} channels, got {len(pwm_us)}")
    values = [int(v) for v in pwm_us] + [0] * (SERVO_CHANNELS - len(pwm_us))
    return mavlink2.MAVLink_servo_output_raw_message(time_usec % _U32, 0, *values)


def hil_actuator_controls(
    time_usec: int, controls: Sequence[float], *, armed: bool, lockstep: bool
) -> mavlink2.MAVLink_hil_actuator_controls_message:
    if len(controls) > SERVO_CHANNELS:
        raise ValueError(f"HIL_ACTUATOR_CONTROLS carries at most {SERVO_CHANNELS} controls, got {len(controls)}")
    values = [float(v) for v in controls] + [0.0] * (SERVO_CHANNELS - len(controls))
    mode = HIL_ACTUATOR_ARMED_MODE if armed else 0
    flags = HIL_ACTUATOR_LOCKSTEP_FLAG if lockstep else 0
    return mavlink2.MAVLink_hil_actuator_controls_message(time_usec, values, mode, flags)


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """One actuator message read back, channels in ``channels`` order (1-based on the wire)."""

    time_usec: int
    pwm_us: tuple[int, ...] | None  # SERVO_OUTPUT_RAW
    normalized: tuple[float, ...] | None  # HIL_ACTUATOR_CONTROLS, −1…1
    armed: bool

    def answers(self, sensor_time_usec: int) -> bool:
        """True when this is the answer to the HIL_SENSOR stamped ``sensor_time_usec``."""
        if self.pwm_us is not None:
            return self.time_usec == sensor_time_usec % _U32
        return self.time_usec == sensor_time_usec


def parse_actuators(msg: mavlink2.MAVLink_message, channels: Sequence[int]) -> ActuatorCommand | None:
    """The command in an actuator message, or ``None`` if ``msg`` is none."""
    msg_id = msg.get_msgId()
    if msg_id == ID_SERVO_OUTPUT_RAW:
        return ActuatorCommand(msg.time_usec, _servo_getter(tuple(channels))(msg), None, armed=True)
    if msg_id == ID_HIL_ACTUATOR_CONTROLS:
        controls = msg.controls
        return ActuatorCommand(
            msg.time_usec,
            None,
            tuple(controls[c - 1] for c in channels),
            armed=bool(msg.mode & HIL_ACTUATOR_ARMED_MODE),
        )
    return None


_SERVO_GETTERS: dict[tuple[int, ...], Callable] = {}


def _servo_getter(channels: tuple[int, ...]) -> Callable:
    """``msg -> (servo<c>_raw for c in channels)``, made once per channel map (a tick reads one)."""
    get = _SERVO_GETTERS.get(channels)
    if get is None:
        names = [f"servo{c}_raw" for c in channels]
        if len(names) > 1:
            get = operator.attrgetter(*names)
        elif names:
            one = operator.attrgetter(names[0])
            get = lambda msg: (one(msg),)  # noqa: E731
        else:
            get = lambda msg: ()  # noqa: E731
        _SERVO_GETTERS[channels] = get
    return get


@dataclass(frozen=True, slots=True)
class Sanitized:
    values: tuple[float, ...] | tuple[int, ...] | None  # None: the message is rejected
    clamped: int  # channels moved into range
    rejected: bool


def sanitize_pwm(pwm_us: Sequence[int], *, min_us: int, max_us: int) -> Sanitized:
    """Clamp PWM into ``[min_us, max_us]``; 0 ("no pulse": the output is off) passes unchanged."""
    out = []
    clamped = 0
    for v in pwm_us:
        if v != 0 and (v < min_us or v > max_us):
            out.append(min(max_us, max(min_us, v)))
            clamped += 1
        else:
            out.append(v)
    return Sanitized(tuple(out), clamped, False)


def sanitize_normalized(values: Sequence[float]) -> Sanitized:
    """Clamp into −1…1; a non-finite value rejects the whole message (no guessing a thrust)."""
    if not all(math.isfinite(v) for v in values):
        return Sanitized(None, 0, True)
    out = tuple(min(1.0, max(-1.0, v)) for v in values)
    clamped = sum(1 for a, b in zip(out, values) if a != b)
    return Sanitized(out, clamped, False)


@dataclass(frozen=True, slots=True)
class EscTelemetry:
    """One ESC's status as ESC_STATUS carries it; NaN voltage/current: no fresh status."""

    index: int
    rpm: int
    voltage_v: float
    current_a: float


def esc_status(time_usec: int, first_index: int, telemetry: Sequence[EscTelemetry | None]) -> MAVLink_esc_status_message:
    """ESC_STATUS for ESCs ``first_index`` .. +3; a missing one is rpm 0, NaN voltage and current."""
    slots = list(telemetry[:ESCS_PER_MESSAGE]) + [None] * (ESCS_PER_MESSAGE - len(telemetry[:ESCS_PER_MESSAGE]))
    return MAVLink_esc_status_message(
        first_index,
        time_usec,
        [t.rpm if t else 0 for t in slots],
        [t.voltage_v if t else math.nan for t in slots],
        [t.current_a if t else math.nan for t in slots],
    )


def parse_esc_status(msg: MAVLink_esc_status_message, n_esc: int) -> list[EscTelemetry]:
    """The ESCs of one ESC_STATUS below ``n_esc`` (the slots past the last ESC are padding)."""
    return [
        EscTelemetry(msg.index + i, int(msg.rpm[i]), float(msg.voltage[i]), float(msg.current[i]))
        for i in range(ESCS_PER_MESSAGE)
        if msg.index + i < n_esc
    ]
