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

A link may ask for the attributes of its messages nobody on the hot path reads to be set
lazily (``lazy_rest``: the header, ``_msgbuf`` and the fields at once, the rest as below), and
for some messages to be parsed lazily as a whole (``lazy_ids``, :data:`LAZY_MESSAGE_IDS`):
the object is made with its header and ``_msgbuf`` only (what the link's source check, the
dispatch on ``get_msgId()`` and the tap read), and the class gets a ``__getattr__`` that sets the
rest (``_payload``, ``_crc``, ``_type``, ..., the fields) from ``_msgbuf`` at the first read of
any (``to_dict``, ``str``, ``==``, ``pack`` all read them; a message with a field named as
a class attribute, RAW_IMU's ``id``, is always decoded at once). Until then ``vars()`` of it lacks the
fields and holds the marker ``_cuv_undecoded``; afterwards it is the object ``decode`` makes.

Messages with ``char`` fields get no generated code (:func:`spec_for` refuses them): pymavlink
2.4 keeps such a field twice (``_<name>_raw`` bytes, packed; ``<name>`` a decoded str), and
how differs between its versions. No hot message has one. ``tests/test_codec_differential.py``
checks every message of the dialect the generator takes against pymavlink.
"""

from __future__ import annotations

import struct
from typing import Callable, Iterable

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before any mavutil import)
from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink import esc_status

MAGIC_V2 = 0xFD
HEADER_LEN = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
FRAME_OVERHEAD = HEADER_LEN + 2  # + CRC
_FRAME_HEAD = struct.Struct("<7B3s")  # magic, len, incompat, compat, seq, sysid, compid; msgid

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
# The hot messages a link decodes only when read: the plant's truth reaches the autopilot every
# tick but steers it only with perfect sensors (the tap logs its bytes, not its fields).
LAZY_MESSAGE_IDS: tuple[int, ...] = (mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,)
# The hot messages a link hands on with their unpacked wire tuple (``_cuv_fields``, wire order) and
# lazy fields: the autopilot's tick reads HIL_SENSOR's fields from the tuple, nobody else reads
# them (the tap its bytes and ``time_usec``, set at once with the fields a class attribute shadows).
TUPLE_MESSAGE_IDS: tuple[int, ...] = (mavlink2.MAVLINK_MSG_ID_HIL_SENSOR,)
_EAGER_FIELDS = ("time_usec",)  # read by the link tap's clock (``telemetry.hil_sensor_time_ns``)

Packer = Callable[[object, int, int, int], bytes]  # (message, seq, sysid, compid) -> frame
Decoder = Callable[[bytes, int, int], object]  # (frame, payload length, CRC) -> message


class MessageSpec:
    """One message's generated packer and builder (from its pymavlink class)."""

    __slots__ = ("msg_id", "cls", "size", "crc_extra", "unpack", "pad", "pack_frame", "decode", "decode_lazy",
                 "decode_fields", "fill", "lazy_ok", "frame_payload",
                 "decode_tuple")

    def __init__(self, cls: type) -> None:
        self.msg_id = cls.id
        self.cls = cls
        self.size = cls.unpacker.size
        self.crc_extra = bytes((cls.crc_extra,))
        self.unpack = cls.unpacker.unpack
        self.pad = bytes(self.size)
        (self.pack_frame, self.decode, self.decode_lazy, self.decode_fields, self.fill, self.frame_payload,
         self.decode_tuple) = _generate(cls)
        # a field named as a class attribute (RAW_IMU's ``id``) would read the class's until decoded
        self.lazy_ok = not any(hasattr(cls, name) for name in cls.fieldnames)
        assert not any(hasattr(cls, name) for name in _LATER_ATTRIBUTES), cls.msgname  # pymavlink sets them per object


def _wire_fields(cls: type) -> list[tuple[str, int, bool]]:
    """(name, count, is_char) per wire field, in wire order (``ordered_fieldnames``)."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    return [
        (name, length, types[name] == "char")
        for name, length in zip(cls.ordered_fieldnames, cls.lengths)
    ]


# What pymavlink's decode sets besides the header, the bytes and the fields, as a lazy message
# gets it at its first read: from the message's own bytes, or the class's constants.
_LATER_ATTRIBUTES = {
    "_payload": "msgbuf[6:-2]", "_crc": "msgbuf[-2] | msgbuf[-1] << 8", "_fieldnames": "FIELDNAMES",
    "_type": "NAME", "_signed": "False", "_link_id": "None", "_instances": "None",
    "_instance_field": "INSTANCE_FIELD", "_instance_offset": "INSTANCE_OFFSET",
}


def _generate(cls: type) -> tuple[Packer, Decoder, Decoder, Decoder, Callable[[object], None], Callable, Decoder]:
    """Source for the packer, the decoders and the lazy filler, compiled once (as mavgen writes pymavlink's)."""
    values: list[str] = []  # the packer's struct arguments, as pymavlink's generated pack() passes them
    fields: dict[str, str] = {}  # each field's value in the decoder, as pymavlink's decode() makes it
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
    # Attributes set one by one in the order pymavlink's __init__s set them (the header's too):
    # CPython then keeps them inline with the class's shared keys (a whole __dict__ is twice as slow).
    field_lines = "".join(f"\n    m.{name} = {fields[name]}" for name in cls.fieldnames)
    # the tuple decoder's fields set at once: those a class attribute would shadow (RAW_IMU's and
    # HIL_SENSOR's ``id``) and those the tap reads
    eager_lines = "".join(f"\n    m.{name} = {fields[name]}" for name in cls.fieldnames
                          if hasattr(cls, name) or name in _EAGER_FIELDS)
    fill_lines = "".join(f"\n    if {name!r} not in d:\n        m.{name} = {fields[name]}" for name in cls.fieldnames)
    # pymavlink's decode: the header from the frame, the payload zero-padded to the message's size
    meta = """
    msgbuf = bytearray(frame)
    h = NEW(HEADER)
    h.mlen = mlen
    h.seq = frame[4]
    h.srcSystem = frame[5]
    h.srcComponent = frame[6]
    h.msgId = ID
    h.incompat_flags = 0
    h.compat_flags = frame[3]
    m = NEW(CLS)
    m._header = h
    m._payload = msgbuf[6:-2]
    m._msgbuf = msgbuf
    m._crc = crc
    m._fieldnames = FIELDNAMES
    m._type = NAME
    m._signed = False
    m._link_id = None
    m._instances = None
    m._instance_field = INSTANCE_FIELD
    m._instance_offset = INSTANCE_OFFSET"""
    # a lazy message gets its header (the link's source check, get_msgId) and its bytes (the tap's)
    # at once, the rest of what pymavlink's decode sets (``meta`` after them) at the first read
    header = meta[: meta.index("    m._payload")].replace("    msgbuf = bytearray(frame)\n", "")
    meta_fill_lines = "".join(f"\n    if {name!r} not in d:\n        m.{name} = {value}" for name, value in _LATER_ATTRIBUTES.items())
    source = f"""
def pack_frame(m, seq, sysid, compid):
    p = PACK({", ".join(values)}).rstrip(b"\\x00") or b"\\x00"
    frame = FRAME_HEAD(0xFD, len(p), 0, 0, seq, sysid, compid, ID_BYTES) + p
    return frame + CRC(EXTRA, CRC(frame[1:])).to_bytes(2, "little")

def frame_payload(p, seq, sysid, compid):
    frame = FRAME_HEAD(0xFD, len(p), 0, 0, seq, sysid, compid, ID_BYTES) + p
    return frame + CRC(EXTRA, CRC(frame[1:])).to_bytes(2, "little")

def decode(frame, mlen, crc):
    t = UNPACK_FROM(frame, 10) if mlen == SIZE else UNPACK(frame[10:-2] + PAD[mlen:]){meta}{field_lines}
    return m

def decode_lazy(frame, mlen, crc):{header}
    m._msgbuf = bytearray(frame)
    m._cuv_undecoded = True
    return m

def decode_fields(frame, mlen, crc):
    t = UNPACK_FROM(frame, 10) if mlen == SIZE else UNPACK(frame[10:-2] + PAD[mlen:]){header}
    m._msgbuf = bytearray(frame){field_lines}
    m._cuv_undecoded = True
    return m

def decode_tuple(frame, mlen, crc):
    t = UNPACK_FROM(frame, 10) if mlen == SIZE else UNPACK(frame[10:-2] + PAD[mlen:]){header}
    m._msgbuf = bytearray(frame){eager_lines}
    m._cuv_fields = t
    m._cuv_undecoded = True
    return m

def fill(m):
    msgbuf, mlen, d = m._msgbuf, m._header.mlen, m.__dict__
    d.pop("_cuv_fields", None){meta_fill_lines}
    t = UNPACK(bytes(msgbuf[10:10 + mlen]) + PAD[mlen:]){fill_lines}
"""
    namespace = {
        "PACK": cls.unpacker.pack,
        "UNPACK": cls.unpacker.unpack,
        "UNPACK_FROM": cls.unpacker.unpack_from,
        "SIZE": cls.unpacker.size,
        "PAD": bytes(cls.unpacker.size),
        "CRC": mcrf4xx,
        "EXTRA": bytes((cls.crc_extra,)),
        "ID_BYTES": id_bytes,
        "FRAME_HEAD": _FRAME_HEAD.pack,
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
    return (namespace["pack_frame"], namespace["decode"], namespace["decode_lazy"], namespace["decode_fields"],
            namespace["fill"], namespace["frame_payload"], namespace["decode_tuple"])


def _install_decode_on_read(spec: MessageSpec) -> None:
    """Give ``spec.cls`` a ``__getattr__`` that decodes a lazily parsed message's fields at the first read.

    Python calls ``__getattr__`` only for an attribute the instance lacks: a message pymavlink
    made (or one already decoded) never gets here but for a name it does not have, which raises
    AttributeError as before. A lazy message (``decode_lazy``: its header and bytes, and the
    marker ``_cuv_undecoded``) gets the rest from its own ``_msgbuf`` then, except what was set
    since, and is from then on the object ``decode`` makes."""
    cls, fill = spec.cls, spec.fill
    if cls.__dict__.get("__getattr__") is not None:
        return

    def __getattr__(self, name: str):
        d = self.__dict__
        if d.pop("_cuv_undecoded", None) is not None:
            fill(self)
            if name in d:
                return d[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    cls.__getattr__ = __getattr__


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

    def __init__(
        self,
        mav: mavlink2.MAVLink,
        message_ids: Iterable[int] = HOT_MESSAGE_IDS,
        lazy_ids: Iterable[int] = (),
        lazy_rest: bool = False,
        tuple_ids: Iterable[int] = (),
    ) -> None:
        self._mav = mav
        specs = [spec_for(i) for i in message_ids]
        lazy = {i for i in lazy_ids if spec_for(i).lazy_ok}  # the others' fields are decoded at once
        self._by_class = {s.cls: s.pack_frame for s in specs}
        self._framers = {s.msg_id: s.frame_payload for s in specs}
        # id -> (decoder, the message's size, its CRC_EXTRA): a lazy message's fields wait for a read;
        # with ``lazy_rest``, every message's attributes but its header, bytes and fields do too
        # ``tuple_ids``: the header, bytes, wire tuple and the fields that cannot wait at once, the rest at a read
        tuples = set(tuple_ids)
        self._decoders = {
            s.msg_id: (s.decode_tuple if s.msg_id in tuples else s.decode_lazy if s.msg_id in lazy
                       else s.decode_fields if lazy_rest else s.decode, s.size, s.crc_extra)
            for s in specs
        }
        for s in specs:
            if s.msg_id in lazy or s.msg_id in tuples or lazy_rest:
                _install_decode_on_read(s)
        self._skipping = self._decoders  # the table of ``parse(skip=True)`` (``set_unread``)
        self.skipped: list[tuple[int, int]] = []  # the (system, component) of the frames the last skipping parse left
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

    def framer(self, msg_id: int) -> Callable[[bytes, int, int, int], bytes] | None:
        """``pack_payload``'s framing of ``msg_id`` as a function ``(payload, seq, sysid, compid) -> frame``
        for a link's hot answer (the caller checks ``mav.signing.sign_outgoing``); None if not a hot message."""
        return self._framers.get(msg_id)

    def pack_payload(self, msg_id: int, payload: bytes) -> bytes | None:
        """The frame of a hot message whose payload is packed and truncated already (``pack`` of the
        message with these fields gives the same bytes), with ``mav.seq``; ``None`` when the
        message must go through ``pack`` (signing, or not a hot message)."""
        mav = self._mav
        frame_payload = self._framers.get(msg_id)
        if frame_payload is None or mav.signing.sign_outgoing:
            return None
        return frame_payload(payload, mav.seq, mav.srcSystem, mav.srcComponent)

    def set_unread(self, msg_ids: Iterable[int]) -> None:
        """Messages nobody reads unless a tap logs them (the truth of an autopilot that steers by
        its sensors): ``parse(skip=True)`` checks their frames but makes no object of them, and
        leaves their senders in ``skipped`` for the link's counts."""
        unread = set(msg_ids)
        self._skipping = {i: (None, e[1], e[2]) if i in unread else e for i, e in self._decoders.items()}

    def parse(self, data: bytes, skip: bool = False) -> list | None:
        """The messages of a buffer of whole hot frames, or ``None``: then pymavlink parses it all.

        ``skip``: the frames of the ``set_unread`` messages are checked as any, and their
        (system, component) put in ``skipped`` instead of a message in the answer."""
        if not self._parse_enabled or self._mav.signing.secret_key is not None:
            return None
        if type(data) is not bytes:  # a bytearray or memoryview: the decoders slice and concatenate bytes
            data = bytes(data)
        if skip:
            decoders = self._skipping
            skipped = self.skipped = []
        else:
            decoders = self._decoders
        out = []
        pos = 0
        n = len(data)
        while pos < n:
            if n - pos < FRAME_OVERHEAD or data[pos] != MAGIC_V2 or data[pos + 2]:
                return None  # a cut frame, garbage or MAVLink 1, incompat flags (signed)
            mlen = data[pos + 1]
            end = pos + FRAME_OVERHEAD + mlen
            entry = decoders.get(data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16)
            if end > n or entry is None or mlen > entry[1]:
                return None
            frame = data[pos:end]
            crc = frame[-2] | frame[-1] << 8
            if mcrf4xx(entry[2], mcrf4xx(frame[1:-2])) != crc:
                return None
            decode = entry[0]
            if decode is not None:
                out.append(decode(frame, mlen, crc))
            else:
                skipped.append((frame[5], frame[6]))
            pos = end
        return out
