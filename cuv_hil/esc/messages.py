"""The three DroneCAN messages of the ESC bus: DSDL bit layout, encode and decode.

Serialisation is UAVCAN v0's: fields back to back with no alignment, each value
little-endian with its last partial byte's bits at the top, bytes filled MSB first;
the last field of a message, if it is a dynamic array of items >= 8 bits, has no
length prefix (tail array optimisation). Out-of-range values saturate, as DSDL's default
cast mode says. Encodings are byte-identical to the ``dronecan`` package's (tested).

Signatures are the ``dronecan`` package's DSDL data type signatures (1.0.27).
"""

from __future__ import annotations

import math
import struct
from functools import lru_cache
from typing import NamedTuple

from cuv_hil.esc.dronecan import DataType

RAW_COMMAND_MAX = 20
INT14_MIN, INT14_MAX = -8192, 8191
INT18_MIN, INT18_MAX = -131072, 131071
FLOAT16_MAX = 65504.0
_CMD_BITS = 14


def _raw_command_length_ok(n_bytes: int) -> bool:
    # Tail array: the items fill the payload but the last byte's padding (< 8 bits).
    return n_bytes <= 35 and (8 * n_bytes) % _CMD_BITS < 8


RAW_COMMAND = DataType(1030, "uavcan.equipment.esc.RawCommand", 0x217F5C87D7EC951D, 35, _raw_command_length_ok)
ESC_STATUS = DataType(1034, "uavcan.equipment.esc.Status", 0xA9AF28AEA2FBB254, 14, lambda n: n == 14)
NODE_STATUS = DataType(341, "uavcan.protocol.NodeStatus", 0x0F0868D0C1A7C6F1, 7, lambda n: n == 7)
DATA_TYPES = {t.data_type_id: t for t in (RAW_COMMAND, ESC_STATUS, NODE_STATUS)}


# --------------------------------------------------------------------------- float16


_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")


def float16_bits(value: float) -> int:
    """IEEE half bits of ``value`` exactly as libcanard/libuavcan/pydronecan compute them.

    ``value`` is first rounded to float32 (nearest-even). The half conversion is
    libcanard's ``canardConvertNativeFloatToFloat16`` (F. Giesen's "fast3"): it rounds
    ties away from zero, gives 0x7C00 for overflow and infinity and 0x7FFF for NaN, with
    the sign bit kept. No saturation here: that is the DSDL cast (:func:`float16_saturated`).
    """
    if value == 0.0:  # +0.0 == -0.0: the memo would hand one the other's sign bit
        return _float16_bits(value)
    return _float16_bits_memo(value)


def _float16_bits(value: float) -> int:
    u = _U32.unpack(_F32.pack(value))[0]
    sign = u & 0x8000_0000
    u ^= sign
    if 0x3880_0000 <= u < 0x7F80_0000:
        # |value| >= 2^-14 (a normal half, or overflow): the scaling below is exact there (a normal
        # float32 times 2^-112 stays normal), so it is the exponent shift done in integers.
        u = (u & 0xFFFF_F000) - (112 << 23) + 0x1000
        out = (min(u, 0x0F80_0000) >> 13) & 0xFFFF
    elif u >= 0x7F80_0000:
        out = 0x7FFF if u > 0x7F80_0000 else 0x7C00
    else:
        scaled = _F32.unpack(_U32.pack(u & 0xFFFF_F000))[0] * 2.0**-112  # exact in float64
        u = (_U32.unpack(_F32.pack(scaled))[0] + 0x1000) & 0xFFFF_FFFF  # rounded to float32 as C does
        out = (min(u, 0x0F80_0000) >> 13) & 0xFFFF
    return out | (sign >> 16)


# Pure: telemetry that does not change (voltage, current at a steady duty) repeats its values.
_float16_bits_memo = lru_cache(maxsize=1024)(_float16_bits)


def float16_saturated(value: float) -> int:
    """DSDL ``float16`` (saturated cast): finite values beyond ±65504, and ±inf, become ±65504."""
    if value == 0.0:  # see float16_bits
        return _float16_bits(value)
    return _float16_saturated_memo(value)


def _float16_saturated(value: float) -> int:
    if value > FLOAT16_MAX:
        value = FLOAT16_MAX
    elif value < -FLOAT16_MAX:
        value = -FLOAT16_MAX
    return _float16_bits(value)


_float16_saturated_memo = lru_cache(maxsize=1024)(_float16_saturated)


@lru_cache(maxsize=1024)  # pure; keyed on an int, so exact
def float16_value(bits: int) -> float:
    """The float of half ``bits`` (libcanard's ``canardConvertFloat16ToNativeFloat``)."""
    f = _F32.unpack(_U32.pack((bits & 0x7FFF) << 13))[0] * 2.0**112
    u = _U32.unpack(_F32.pack(f))[0]
    if f >= 65536.0:
        u |= 0x7F80_0000
    u |= (bits & 0x8000) << 16
    return _F32.unpack(_U32.pack(u))[0]


# --------------------------------------------------------------------------- bit packing
# Fields are serialised little-endian with a partial last byte's bits at the top, bytes
# filled MSB first. Where fields are whole bytes and byte-aligned that is plain
# little-endian (struct); the sub-byte fields at the ends are packed by hand below.

_STATUS_HEAD = struct.Struct("<IHHHBB")  # error_count, 3 x float16, rpm bits 0-7, rpm bits 8-15
_STATUS = struct.Struct("<IHHHBBBB")  # the head, then the last 16 bits (big-endian: stream order)
_NODE_STATUS = struct.Struct("<IBH")  # uptime, health(2) mode(3) sub_mode(3), vendor code


def _clamp(value: int, low: int, high: int) -> int:
    return low if value < low else high if value > high else value


# --------------------------------------------------------------------------- messages


class RawCommand(NamedTuple):
    """``uavcan.equipment.esc.RawCommand``: int14 per ESC, ±8191 ↔ ±100 % duty."""

    cmd: tuple[int, ...]


class EscStatus(NamedTuple):
    """``uavcan.equipment.esc.Status``; the floats hold what float16 carried."""

    error_count: int
    voltage: float  # V
    current: float  # A
    temperature: float  # K
    rpm: int
    power_rating_pct: int
    esc_index: int


class NodeStatus(NamedTuple):
    """``uavcan.protocol.NodeStatus``."""

    uptime_sec: int
    health: int
    mode: int
    sub_mode: int
    vendor_specific_status_code: int


HEALTH_OK, HEALTH_WARNING = 0, 1
MODE_OPERATIONAL = 0


def encode_raw_command(cmd: tuple[int, ...] | list[int]) -> bytes:
    """At most 20 commands (the DSDL array bound; more raise ValueError); values saturate to int14."""
    if len(cmd) > RAW_COMMAND_MAX:
        raise ValueError(f"RawCommand holds at most {RAW_COMMAND_MAX} commands, got {len(cmd)}")
    acc = 0
    n = 0
    for value in cmd:
        v = (INT14_MIN if value < INT14_MIN else INT14_MAX if value > INT14_MAX else value) & 0x3FFF
        acc = (acc << 14) | ((v & 0xFF) << 6) | (v >> 8)
        n += 1
    n_bytes = (14 * n + 7) // 8
    return (acc << (8 * n_bytes - 14 * n)).to_bytes(n_bytes, "big")


def decode_raw_command(payload: bytes | bytearray) -> RawCommand:
    """Raises ValueError for a payload length the type cannot have."""
    return _decode_raw_command(bytes(payload))


@lru_cache(maxsize=256)  # pure, immutable result: the six ESCs decode the same command
def _decode_raw_command(payload: bytes) -> RawCommand:
    if not _raw_command_length_ok(len(payload)):
        raise ValueError(f"RawCommand payload of {len(payload)} bytes")
    total = 8 * len(payload)
    count = total // _CMD_BITS
    acc = int.from_bytes(payload, "big") >> (total - _CMD_BITS * count)
    out = []
    for _ in range(count):
        field = acc & 0x3FFF
        acc >>= 14
        v = ((field & 0x3F) << 8) | (field >> 6)
        out.append(v - 0x4000 if v & 0x2000 else v)
    out.reverse()
    return RawCommand(tuple(out))


def encode_esc_status(status: EscStatus) -> bytes:
    return encode_esc_status_fields(*status)


def encode_esc_status_fields(error_count: int, voltage: float, current: float, temperature: float, rpm: int,
                             power_rating_pct: int, esc_index: int) -> bytes:
    """:func:`encode_esc_status` of the fields (in EscStatus order) without building the tuple: every
    ESC node publishes one per status period."""
    rpm = (INT18_MIN if rpm < INT18_MIN else INT18_MAX if rpm > INT18_MAX else rpm) & 0x3FFFF
    power = 0 if power_rating_pct < 0 else 127 if power_rating_pct > 127 else power_rating_pct
    index = 0 if esc_index < 0 else 31 if esc_index > 31 else esc_index
    # after the 80 aligned bits: rpm low byte, rpm middle byte, then 16 bits in stream order:
    # rpm bits 16-17 (2), power_rating_pct (7), esc_index (5), padding (2)
    tail = ((rpm >> 16) << 14) | (power << 7) | (index << 2)
    return _STATUS.pack(
        0 if error_count < 0 else 0xFFFF_FFFF if error_count > 0xFFFF_FFFF else error_count,
        # ±0.0 compare equal, so they skip the memo (which would hand one the other's sign bit)
        _float16_saturated_memo(voltage) if voltage else _float16_bits(voltage),
        _float16_saturated_memo(current) if current else _float16_bits(current),
        _float16_saturated_memo(temperature) if temperature else _float16_bits(temperature),
        rpm & 0xFF,
        (rpm >> 8) & 0xFF,
        tail >> 8,
        tail & 0xFF,
    )


def decode_esc_status(payload: bytes | bytearray) -> EscStatus:
    """Raises ValueError for a payload length the type cannot have."""
    return _decode_esc_status(bytes(payload))


@lru_cache(maxsize=256)  # pure, immutable result; steady telemetry repeats
def _decode_esc_status(payload: bytes) -> EscStatus:
    if len(payload) != 14:
        raise ValueError(f"esc.Status payload of {len(payload)} bytes, not 14")
    error_count, voltage, current, temperature, rpm_low, rpm_mid = _STATUS_HEAD.unpack_from(payload)
    tail = (payload[12] << 8) | payload[13]
    rpm = ((tail >> 14) << 16) | (rpm_mid << 8) | rpm_low
    return EscStatus(
        error_count=error_count,
        voltage=float16_value(voltage),
        current=float16_value(current),
        temperature=float16_value(temperature),
        rpm=rpm - (1 << 18) if rpm & (1 << 17) else rpm,
        power_rating_pct=(tail >> 7) & 0x7F,
        esc_index=(tail >> 2) & 0x1F,
    )


def encode_node_status(status: NodeStatus) -> bytes:
    packed = (_clamp(status.health, 0, 3) << 6) | (_clamp(status.mode, 0, 7) << 3) | _clamp(status.sub_mode, 0, 7)
    return _NODE_STATUS.pack(_clamp(status.uptime_sec, 0, 0xFFFF_FFFF), packed,
                             _clamp(status.vendor_specific_status_code, 0, 0xFFFF))


def decode_node_status(payload: bytes | bytearray) -> NodeStatus:
    """Raises ValueError for a payload length the type cannot have."""
    return _decode_node_status(bytes(payload))


@lru_cache(maxsize=256)  # pure, immutable result; steady telemetry repeats
def _decode_node_status(payload: bytes) -> NodeStatus:
    if len(payload) != 7:
        raise ValueError(f"NodeStatus payload of {len(payload)} bytes, not 7")
    uptime, packed, vendor = _NODE_STATUS.unpack(payload)
    return NodeStatus(uptime, packed >> 6, (packed >> 3) & 0x7, packed & 0x7, vendor)


DECODERS = {
    RAW_COMMAND.data_type_id: decode_raw_command,
    ESC_STATUS.data_type_id: decode_esc_status,
    NODE_STATUS.data_type_id: decode_node_status,
}


def float_repr(value: float) -> float | str:
    """JSON-safe float: non-finite values as "nan", "-nan" (sign bit set), "inf", "-inf"."""
    if math.isnan(value):
        return "-nan" if math.copysign(1.0, value) < 0 else "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value
