"""Fast MAVLink 2 pack and parse of the HIL link's hot messages, byte for byte pymavlink's.

pymavlink's generic ``MAVLink_message._pack`` and ``MAVLink.decode`` cost ~10-25 µs a
message (a header object, bytearray copies, a CRC object, a field loop that re-sums the
length map per field, the message's ``__init__``): most of a lockstep tick's link time.
Here each hot message gets, once, a function generated from its pymavlink class's own
metadata (``ordered_fieldnames``, ``lengths``, ``unpacker``, ``crc_extra``), as mavgen
generates pymavlink's: a packer that builds the frame in one go, and a builder that makes
the same message object pymavlink's decoder makes (same class, same attributes: header,
``_msgbuf``, ``_payload``, ``_crc``, fields; arrays as lists).

What it does exactly as pymavlink: MAVLink 2 framing, the trailing-zero truncation of the
payload (at least one byte kept) and zero padding on parse, CRC-16/MCRF4XX (fastcrc, which
pymavlink itself uses) over header, payload and the message's CRC_EXTRA, the sender's
sequence number. What it leaves to pymavlink, so behaviour there is unchanged: every
message not in the table, signing (outgoing or a secret key installed), pymavlink's
``MAVLINK_IGNORE_CRC`` mode, any message a packer cannot pack (pymavlink then raises its
own error, or packs what it can), and any datagram holding anything but complete, unsigned,
CRC-good MAVLink 2 frames of hot messages (garbage, a MAVLink 1 frame, incompat flags, an
unknown id, a cut frame, a bad CRC, a payload longer than the message):
:meth:`FrameCodec.parse` then answers ``None`` and the caller hands the whole datagram to
pymavlink's parser.

Messages with ``char`` fields get no generated code (:func:`spec_for` refuses them): pymavlink
2.4 keeps such a field twice (``_<name>_raw`` bytes, packed; ``<name>`` a decoded str), and
how differs between its versions. No hot message has one. ``tests/test_codec_differential.py``
checks every message of the dialect the generator takes against pymavlink.
"""

from __future__ import annotations

from typing import Callable, Iterable

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before any mavutil import)
from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink import esc_status

MAGIC_V2 = 0xFD
HEADER_LEN = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
FRAME_OVERHEAD = HEADER_LEN + 2  # + CRC

# The HIL link's messages (docs/hil.md), both directions, and the sticks a pilot may send on it.
HOT_MESSAGE_IDS: tuple[int, ...] = (
    mavlink2.MAVLINK_MSG_ID_HIL_SENSOR,
    mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
    mavlink2.MAVLINK_MSG_ID_HIL_GPS,
    mavlink2.MAVLINK_MSG_ID_VISION_SPEED_ESTIMATE,
    esc_status.MAVLINK_MSG_ID_ESC_STATUS,
    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    mavlink2.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS,
    mavlink2.MAVLINK_MSG_ID_MANUAL_CONTROL,
)

Packer = Callable[[object, int, int, int], bytes]  # (message, seq, sysid, compid) -> frame
Builder = Callable[..., object]


class MessageSpec:
    """One message's generated packer and builder (from its pymavlink class)."""

    __slots__ = ("msg_id", "cls", "size", "crc_extra", "unpack", "pad", "pack_frame", "build")

    def __init__(self, cls: type) -> None:
        self.msg_id = cls.id
        self.cls = cls
        self.size = cls.unpacker.size
        self.crc_extra = bytes((cls.crc_extra,))
        self.unpack = cls.unpacker.unpack
        self.pad = bytes(self.size)
        self.pack_frame, self.build = _generate(cls)


def _wire_fields(cls: type) -> list[tuple[str, int, bool]]:
    """(name, count, is_char) per wire field, in wire order (``ordered_fieldnames``)."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    return [
        (name, length, types[name] == "char")
        for name, length in zip(cls.ordered_fieldnames, cls.lengths)
    ]


def _generate(cls: type) -> tuple[Packer, Builder]:
    """Source for the packer and builder, compiled once (as mavgen writes pymavlink's)."""
    values: list[str] = []  # the packer's struct arguments, as pymavlink's generated pack() passes them
    fields: dict[str, str] = {}  # each field's value in the builder, as pymavlink's decode() makes it
    i = 0
    for name, count, is_char in _wire_fields(cls):
        if is_char:  # pymavlink packs _<name>_raw and decodes <name> to a str (2.4; older: bytes)
            raise ValueError(f"{cls.msgname}: char field {name!r} is left to pymavlink")
        if count == 1:  # a scalar, or an array of one (pymavlink's decode makes it a scalar too)
            values.append(f"m.{name}" if cls.array_lengths[cls.ordered_fieldnames.index(name)] == 0 else f"m.{name}[0]")
            fields[name] = f"t[{i}]"
            i += 1
        else:
            values.extend(f"m.{name}[{k}]" for k in range(count))
            fields[name] = f"list(t[{i}:{i + count}])"
            i += count
    msg_id = cls.id
    id_bytes = bytes((msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16))
    # Attributes set one by one in the order pymavlink's __init__ sets them: CPython then keeps
    # them inline with the class's shared keys (assigning a whole __dict__ is twice as slow).
    field_lines = "".join(f"\n    m.{name} = {fields[name]}" for name in cls.fieldnames)
    source = f"""
def pack_frame(m, seq, sysid, compid):
    p = PACK({", ".join(values)}).rstrip(b"\\x00") or b"\\x00"
    body = bytes((len(p), 0, 0, seq, sysid, compid)) + ID_BYTES + p
    return b"\\xfd" + body + CRC(body + EXTRA).to_bytes(2, "little")

def build(t, msgbuf, mlen, compat, seq, sysid, compid, crc):
    m = NEW(CLS)
    m._header = HEADER(ID, 0, compat, mlen, seq, sysid, compid)
    m._payload = msgbuf[6:-2]
    m._msgbuf = msgbuf
    m._crc = crc
    m._fieldnames = FIELDNAMES
    m._type = NAME
    m._signed = False
    m._link_id = None
    m._instances = None
    m._instance_field = INSTANCE_FIELD
    m._instance_offset = INSTANCE_OFFSET{field_lines}
    return m
"""
    namespace = {
        "PACK": cls.unpacker.pack,
        "CRC": mcrf4xx,
        "EXTRA": bytes((cls.crc_extra,)),
        "ID_BYTES": id_bytes,
        "NEW": object.__new__,
        "CLS": cls,
        "HEADER": mavlink2.MAVLink_header,
        "ID": msg_id,
        "FIELDNAMES": cls.fieldnames,
        "NAME": cls.msgname,
        "INSTANCE_FIELD": cls.instance_field,
        "INSTANCE_OFFSET": cls.instance_offset,
    }
    exec(compile(source, f"<cuv_hil generated MAVLink codec {cls.msgname}>", "exec"), namespace)  # noqa: S102
    return namespace["pack_frame"], namespace["build"]


_SPECS: dict[int, MessageSpec] = {}


def spec_for(msg_id: int) -> MessageSpec:
    """The (cached) spec of a message of the v2 ``common`` dialect (ESC_STATUS included).

    ValueError for a message with a ``char`` field (pymavlink keeps those); KeyError for an unknown id."""
    spec = _SPECS.get(msg_id)
    if spec is None:
        spec = _SPECS[msg_id] = MessageSpec(mavlink2.mavlink_map[msg_id])
    return spec


class FrameCodec:
    """Packs and parses the hot messages of one link with ``mav``'s sequence and identity.

    ``mav`` is the link's pymavlink ``MAVLink`` object: its ``seq``, ``srcSystem``,
    ``srcComponent`` and ``signing`` state are read on every call, so both paths share
    one sequence and one identity.
    """

    def __init__(self, mav: mavlink2.MAVLink, message_ids: Iterable[int] = HOT_MESSAGE_IDS) -> None:
        self._mav = mav
        specs = [spec_for(i) for i in message_ids]
        self._by_class = {s.cls: s.pack_frame for s in specs}
        self._by_id = {s.msg_id: s for s in specs}
        # pymavlink skips the CRC check when its flag (MAV_IGNORE_CRC at its import) is set:
        # leave such a process to pymavlink
        self._parse_enabled = not mavlink2.MAVLINK_IGNORE_CRC

    def pack(self, msg) -> bytes:
        """The frame of ``msg`` with ``mav.seq``, exactly as ``msg.pack(mav)`` (the sequence is the caller's)."""
        mav = self._mav
        pack_frame = self._by_class.get(type(msg))
        if pack_frame is None or mav.signing.sign_outgoing:
            return msg.pack(mav)
        try:
            return pack_frame(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        except Exception:  # a value out of range, a short array, an id > 255: pymavlink's own error (or frame)
            return msg.pack(mav)

    def parse(self, data: bytes) -> list | None:
        """The messages of a buffer of whole hot frames, or ``None``: then pymavlink parses it all."""
        if not self._parse_enabled or self._mav.signing.secret_key is not None:
            return None
        by_id = self._by_id
        out = []
        pos = 0
        n = len(data)
        view = memoryview(data)
        while pos < n:
            if n - pos < FRAME_OVERHEAD or data[pos] != MAGIC_V2 or data[pos + 2]:
                return None  # a cut frame, garbage or MAVLink 1, incompat flags (signed)
            mlen = data[pos + 1]
            end = pos + FRAME_OVERHEAD + mlen
            spec = by_id.get(data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16)
            if end > n or spec is None or mlen > spec.size:
                return None
            crc = data[end - 2] | data[end - 1] << 8
            if mcrf4xx(spec.crc_extra, mcrf4xx(view[pos + 1 : end - 2])) != crc:
                return None
            msgbuf = bytearray(view[pos:end])
            payload = view[pos + HEADER_LEN : end - 2]
            values = spec.unpack(payload if mlen == spec.size else bytes(payload) + spec.pad[mlen:])
            out.append(spec.build(values, msgbuf, mlen, data[pos + 3], data[pos + 4], data[pos + 5], data[pos + 6], crc))
            pos = end
        return out

