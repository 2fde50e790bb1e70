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
from dataclasses import dataclass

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


def float16_bits(value: float) -> int:
    """IEEE half bits of ``value`` exactly as libcanard/libuavcan/pydronecan compute them.

    ``value`` is first rounded to float32 (nearest-even). The half conversion is
    libcanard's ``canardConvertNativeFloatToFloat16`` (F. Giesen's "fast3"): it rounds
    ties away from zero, gives 0x7C00 for overflow and infinity and 0x7FFF for NaN, with
    the sign bit kept. No saturation here: that is the DSDL cast (:func:`float16_saturated`).
    """
    u = struct.unpack("<I", struct.pack("<f", value))[0]
    sign = u & 0x8000_0000
    u ^= sign
    if u >= 0x7F80_0000:
        out = 0x7FFF if u > 0x7F80_0000 else 0x7C00
    else:
        u &= 0xFFFF_F000
        scaled = struct.unpack("<f", struct.pack("<I", u))[0] * 2.0**-112  # exact in float64
        u = (struct.unpack("<I", struct.pack("<f", scaled))[0] + 0x1000) & 0xFFFF_FFFF  # float32 rounding as C
        out = (min(u, 0x0F80_0000) >> 13) & 0xFFFF
    return out | (sign >> 16)


def float16_saturated(value: float) -> int:
    """DSDL ``float16`` (saturated cast): finite values beyond ±65504, and ±inf, become ±65504."""
    if value > FLOAT16_MAX:
        value = FLOAT16_MAX
    elif value < -FLOAT16_MAX:
        value = -FLOAT16_MAX
    return float16_bits(value)


def float16_value(bits: int) -> float:
    """The float of half ``bits`` (libcanard's ``canardConvertFloat16ToNativeFloat``)."""
    u = (bits & 0x7FFF) << 13
    f = struct.unpack("<f", struct.pack("<I", u))[0] * 2.0**112
    u = struct.unpack("<I", struct.pack("<f", f))[0]
    if f >= 65536.0:
        u |= 0x7F80_0000
    u |= (bits & 0x8000) << 16
    return struct.unpack("<f", struct.pack("<I", u))[0]


# --------------------------------------------------------------------------- bit packing


def _field_bits(value: int, bitlen: int) -> int:
    """An unsigned field in stream order: its bytes little-endian, the partial byte last."""
    out = 0
    while bitlen > 8:
        out = (out << 8) | (value & 0xFF)
        value >>= 8
        bitlen -= 8
    return (out << bitlen) | value


def _field_value(stream: int, bitlen: int) -> int:
    full, rem = divmod(bitlen, 8)
    if rem == 0:
        full, rem = full - 1, 8
    value = stream & ((1 << rem) - 1)
    stream >>= rem
    for _ in range(full):
        value = (value << 8) | (stream & 0xFF)
        stream >>= 8
    return value


class _Writer:
    __slots__ = ("acc", "nbits")

    def __init__(self) -> None:
        self.acc = 0
        self.nbits = 0

    def put(self, value: int, bitlen: int) -> None:
        self.acc = (self.acc << bitlen) | _field_bits(value & ((1 << bitlen) - 1), bitlen)
        self.nbits += bitlen

    def to_bytes(self) -> bytes:
        n_bytes = (self.nbits + 7) // 8
        return (self.acc << (8 * n_bytes - self.nbits)).to_bytes(n_bytes, "big")


class _Reader:
    __slots__ = ("acc", "left")

    def __init__(self, payload: bytes) -> None:
        self.acc = int.from_bytes(payload, "big")
        self.left = 8 * len(payload)

    def unsigned(self, bitlen: int) -> int:
        self.left -= bitlen
        return _field_value((self.acc >> self.left) & ((1 << bitlen) - 1), bitlen)

    def signed(self, bitlen: int) -> int:
        value = self.unsigned(bitlen)
        return value - (1 << bitlen) if value >> (bitlen - 1) else value


def _clamp(value: int, low: int, high: int) -> int:
    return low if value < low else high if value > high else value


# --------------------------------------------------------------------------- messages


@dataclass(frozen=True)
class RawCommand:
    """``uavcan.equipment.esc.RawCommand``: int14 per ESC, ±8191 ↔ ±100 % duty."""

    cmd: tuple[int, ...]


@dataclass(frozen=True)
class EscStatus:
    """``uavcan.equipment.esc.Status``; the floats hold what float16 carried."""

    error_count: int
    voltage: float  # V
    current: float  # A
    temperature: float  # K
    rpm: int
    power_rating_pct: int
    esc_index: int


@dataclass(frozen=True)
class NodeStatus:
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


def decode_raw_command(payload: bytes) -> RawCommand:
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
    w = _Writer()
    w.put(_clamp(status.error_count, 0, 0xFFFF_FFFF), 32)
    w.put(float16_saturated(status.voltage), 16)
    w.put(float16_saturated(status.current), 16)
    w.put(float16_saturated(status.temperature), 16)
    w.put(_clamp(status.rpm, INT18_MIN, INT18_MAX), 18)
    w.put(_clamp(status.power_rating_pct, 0, 127), 7)
    w.put(_clamp(status.esc_index, 0, 31), 5)
    return w.to_bytes()


def decode_esc_status(payload: bytes) -> EscStatus:
    if len(payload) != 14:
        raise ValueError(f"esc.Status payload of {len(payload)} bytes, not 14")
    r = _Reader(payload)
    return EscStatus(
        error_count=r.unsigned(32),
        voltage=float16_value(r.unsigned(16)),
        current=float16_value(r.unsigned(16)),
        temperature=float16_value(r.unsigned(16)),
        rpm=r.signed(18),
        power_rating_pct=r.unsigned(7),
        esc_index=r.unsigned(5),
    )


def encode_node_status(status: NodeStatus) -> bytes:
    w = _Writer()
    w.put(_clamp(status.uptime_sec, 0, 0xFFFF_FFFF), 32)
    w.put(_clamp(status.health, 0, 3), 2)
    w.put(_clamp(status.mode, 0, 7), 3)
    w.put(_clamp(status.sub_mode, 0, 7), 3)
    w.put(_clamp(status.vendor_specific_status_code, 0, 0xFFFF), 16)
    return w.to_bytes()


def decode_node_status(payload: bytes) -> NodeStatus:
    if len(payload) != 7:
        raise ValueError(f"NodeStatus payload of {len(payload)} bytes, not 7")
    r = _Reader(payload)
    return NodeStatus(r.unsigned(32), r.unsigned(2), r.unsigned(3), r.unsigned(3), r.unsigned(16))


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
