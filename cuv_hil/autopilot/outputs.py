"""Duty cycles → the actuator message of the HIL link (pure).

PWM: ``allocation.duty_pct_to_pwm_us`` (1100…1900 µs ↔ −100…+100 % with the shipped
map, sign flipped on reversed thrusters); HIL_ACTUATOR_CONTROLS: duty/100
in −1…1 with ``mode`` bit 128 set while armed. Thruster i goes to output channel
``channels[i]``; channels not driven are 0 (no pulse) / 0.0.

SERVO_OUTPUT_RAW is the default answer to every 250 Hz tick, so its encoder does the work of
``duty_pct_to_pwm_us``, ``by_channel`` and ``hil.servo_output_raw`` in one generated function per
(output, PWM) configuration (``_servo_plan``), and builds pymavlink's message object the
way its ``__init__`` does (same class, same attributes in the same order; tests compare both the
object and its packed bytes with ``hil.servo_output_raw``'s).
"""

from __future__ import annotations

import struct
from typing import Callable, Sequence

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before pymavlink's dialects are used)
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.autopilot.allocation import duty_pct_to_pwm_us
from cuv_hil.autopilot.params import PwmMapParams
from cuv_hil.autopilot.process_params import OutputParams
from cuv_hil.mavlink import hil


def by_channel(values: Sequence, channels: Sequence[int], fill) -> list:
    out = [fill] * max(channels)
    for v, c in zip(values, channels):
        out[c - 1] = v
    return out


_SERVO = mavlink2.MAVLink_servo_output_raw_message
_SERVO_ID, _SERVO_NAME, _SERVO_FIELDNAMES = _SERVO.id, _SERVO.msgname, _SERVO.fieldnames
_SERVO_INSTANCE_FIELD, _SERVO_INSTANCE_OFFSET = _SERVO.instance_field, _SERVO.instance_offset
_new, _Header = object.__new__, mavlink2.MAVLink_header
_U32 = 1 << 32
_OFF = (0.0,) * 6


def new_servo_output_raw(time_usec: int, pwm_us: Sequence[int]):
    """``hil.servo_output_raw(time_usec, pwm_us)`` for exactly 16 whole-µs values: the same object.

    pymavlink's ``__init__`` (and its base class's) set, in order: the header, payload, message
    buffer, CRC, field names, type, signing, link, instances, instance field and offset, then the
    fields; set here in that order (CPython then keeps them as it keeps a constructed message's).
    """
    m = _new(_SERVO)
    m._header = _Header(_SERVO_ID)
    m._payload = None
    m._msgbuf = bytearray(b"")
    m._crc = None
    m._fieldnames = _SERVO_FIELDNAMES
    m._type = _SERVO_NAME
    m._signed = False
    m._link_id = None
    m._instances = None
    m._instance_field = _SERVO_INSTANCE_FIELD
    m._instance_offset = _SERVO_INSTANCE_OFFSET
    m.time_usec = time_usec % _U32
    m.port = 0
    (m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw, m.servo5_raw, m.servo6_raw, m.servo7_raw,
     m.servo8_raw, m.servo9_raw, m.servo10_raw, m.servo11_raw, m.servo12_raw, m.servo13_raw, m.servo14_raw,
     m.servo15_raw, m.servo16_raw) = pwm_us
    return m


def _servo_plan(out: OutputParams, pwm: PwmMapParams) -> tuple[Callable, Callable]:
    """The SERVO_OUTPUT_RAW encoders of one (output, PWM) configuration: ``(time_usec, duty_pct) -> message``
    and ``(time_usec, duty_pct) -> payload`` (the message's packed, truncated payload, as the codec packs it).

    ``duty_pct_to_pwm_us`` per thruster, ``by_channel`` and :func:`new_servo_output_raw` written
    out as one generated function (the numbers of the configuration are its constants: a tick
    then runs no loop and no lookups): the same floats and the same message object. The payload
    encoder computes the same values and packs them without a message object (the link frames
    it, ``Link.send_packed``; the object is made only if someone reads it).
    """
    message = [
        "def encode(time_usec, duty):",
        "    h = NEW(HEADER)",  # MAVLink_header(ID), its __init__'s stores in its order
        "    h.mlen = 0",
        "    h.seq = 0",
        "    h.srcSystem = 0",
        "    h.srcComponent = 0",
        "    h.msgId = ID",
        "    h.incompat_flags = 0",
        "    h.compat_flags = 0",
        "    m = NEW(CLS)",
        "    m._header = h",
        "    m._payload = None",
        '    m._msgbuf = bytearray(b"")',
        "    m._crc = None",
        "    m._fieldnames = FIELDNAMES",
        "    m._type = NAME",
        "    m._signed = False",
        "    m._link_id = None",
        "    m._instances = None",
        "    m._instance_field = INSTANCE_FIELD",
        "    m._instance_offset = INSTANCE_OFFSET",
        "    m.time_usec = time_usec % U32",
        "    m.port = 0",
    ]
    values = ["def payload(time_usec, duty):"]
    # (thruster, 1-based servo field, reversed): six distinct channels in 1..16 (OutputParams checks)
    routes = {c: (i, rev) for i, (rev, c) in enumerate(zip(pwm.reversed, out.channels))}
    for channel in range(1, 17):
        if channel not in routes:
            message.append(f"    m.servo{channel}_raw = 0")
            values.append(f"    s{channel} = 0")
            continue
        i, rev = routes[channel]
        clip = [  # duty_pct_to_pwm_us: NaN -> neutral, clipped to +-100 %
            f"    d = {'-' if rev else ''}duty[{i}]",
            "    if d != d:",
            "        d = 0.0",
            "    elif d < -100.0:",
            "        d = -100.0",
            "    elif d > 100.0:",
            "        d = 100.0",
        ]
        message += clip + [f"    m.servo{channel}_raw = round(NEUTRAL + d / 100.0 * FULL_SCALE)"]
        values += clip + [f"    s{channel} = round(NEUTRAL + d / 100.0 * FULL_SCALE)"]
    message.append("    return m")
    # the codec's pack_frame arguments, in wire order (``ordered_fieldnames``), and its truncation
    wire = ", ".join("time_usec % U32" if name == "time_usec" else "0" if name == "port" else f"s{name[5:-4]}"
                     for name in _SERVO.ordered_fieldnames)
    values.append(f'    return PACK({wire}).rstrip(b"\\x00") or b"\\x00"')
    namespace = {
        "NEW": _new, "CLS": _SERVO, "HEADER": _Header, "ID": _SERVO_ID, "FIELDNAMES": _SERVO_FIELDNAMES,
        "NAME": _SERVO_NAME, "INSTANCE_FIELD": _SERVO_INSTANCE_FIELD, "INSTANCE_OFFSET": _SERVO_INSTANCE_OFFSET,
        "U32": _U32, "NEUTRAL": pwm.neutral_us, "FULL_SCALE": pwm.full_scale_us, "PACK": _SERVO.unpacker.pack,
    }
    source = "\n".join(message) + "\n\n" + "\n".join(values) + "\n"
    exec(compile(source, "<cuv_hil SERVO_OUTPUT_RAW encoder>", "exec"), namespace)  # noqa: S102
    return namespace["encode"], namespace["payload"]


class _ServoOutputRaw:
    """The SERVO_OUTPUT_RAW encoder: ``(time_usec, duty_pct, armed, out, pwm) -> message``.

    Keeps the encoder of the configuration it was last called with (a PARAM_SET gives the process
    new, equal-valued or changed params objects: a new one is made when they are not the same).
    """

    msg_id = _SERVO_ID

    def __init__(self) -> None:
        self._out: OutputParams | None = None
        self._pwm: PwmMapParams | None = None
        self._encode: Callable | None = None
        self._payload: Callable | None = None

    def __call__(self, time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
        if out is not self._out or pwm is not self._pwm:
            self._encode, self._payload = _servo_plan(out, pwm)
            self._out, self._pwm = out, pwm
        return self._encode(time_usec, duty_pct if armed else _OFF)

    def payload(self, time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
        """The packed payload of the message ``__call__`` makes (what the codec packs of it), or
        ``None`` if a value does not fit its field (the message then goes the way of pymavlink's pack)."""
        if out is not self._out or pwm is not self._pwm:
            self._encode, self._payload = _servo_plan(out, pwm)
            self._out, self._pwm = out, pwm
        try:
            return self._payload(time_usec, duty_pct if armed else _OFF)
        except struct.error:
            return None


def _servo_output_raw(time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
    """The plain composition the fast encoder stands for (tests hold them equal)."""
    duty = duty_pct if armed else (0.0,) * 6
    values = [duty_pct_to_pwm_us(d, pwm, rev) for d, rev in zip(duty, pwm.reversed)]
    return hil.servo_output_raw(time_usec, by_channel(values, out.channels, 0))


def _hil_actuator_controls(time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
    controls = [(-d if rev else d) / 100.0 if armed else 0.0 for d, rev in zip(duty_pct, pwm.reversed)]
    return hil.hil_actuator_controls(
        time_usec, by_channel(controls, out.channels, 0.0), armed=armed, lockstep=out.lockstep_flag
    )


ENCODERS: dict[str, Callable] = {
    "servo_output_raw": _ServoOutputRaw(),
    "hil_actuator_controls": _hil_actuator_controls,
}
