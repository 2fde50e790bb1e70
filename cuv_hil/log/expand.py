"""Expand a segment's compact link channels into the flight log's JSON channels.

In flight, the link taps (:mod:`cuv_hil.log.link_tap`) append only the bytes that crossed
a link (:meth:`Recorder.link_channel`, encoding ``cuv-hil.link``). After the flight --
when the recorder closes, when ``merge`` combines segments, when ``recover`` mends a
killed one -- each such record becomes what the log promises:

- one ``cuv_hil.LinkBytes`` JSON message on the channel's topic (base64 bytes, ``ids``
  with the CAN identifier), exactly as :meth:`Recorder.write_raw` writes it;
- for MAVLink, one JSON message per message the link counted, on
  ``<topic>/<direction>/<NAME>`` with its fields, decoded from the bytes by pymavlink's
  parser (common dialect and ESC_STATUS, as the links parse), the schema inferred from
  the first one. The tap guaranteed which packets were counted: a ``mavlink`` record is
  a datagram made of exactly those packets; a ``mavlink-listed`` one carries them after
  the datagram (the datagram held garbage, another sender's messages, part of a stream).

Decoded from the wire, a sent message's floats are the float32 values that crossed the
link (the sender's own double values are not on the wire).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import attrgetter
from typing import Any

import orjson
from mcap.records import Channel

from functools import lru_cache

from cuv_hil.log.packed import PackedFormat
from cuv_hil.log.recorder import COMPACT_LINK_ENCODING, PACKED_ENCODING, link_bytes
from cuv_hil.log.schemas import infer_schema, schema_bytes

_U32 = struct.Struct("<I")
_CAN_EFF_FLAG = 0x80000000  # SocketCAN's extended-frame flag, as the CAN tap stores identifiers

# (topic, schema name, schema data) -> output channel id, registered by the caller
OutputChannel = Callable[[str, str, bytes], int]


def is_compact(channel: Channel) -> bool:
    """A channel of a segment that is expanded into JSON: compact link bytes or packed telemetry."""
    return channel.message_encoding in (COMPACT_LINK_ENCODING, PACKED_ENCODING)


@lru_cache(maxsize=256)
def _packed_format(layouts: str) -> PackedFormat:
    return PackedFormat.from_metadata(layouts)


def packed_format(channel: Channel) -> PackedFormat:
    """The layouts of a packed channel (``ValueError`` if its metadata does not give them)."""
    return _packed_format(channel.metadata.get("layouts", ""))


def _split(payload: str, data: bytes) -> tuple[bytes, bytes, dict[str, int]]:
    """(the bytes that crossed the link, the MAVLink packets to decode, ids) of one record."""
    if payload == "mavlink":
        return data, data, {}
    if payload == "mavlink-listed":
        (n,) = _U32.unpack_from(data)
        return data[4 : 4 + n], data[4 + n :], {}
    if payload == "can":
        (can_id,) = _U32.unpack_from(data)
        return data[4:], b"", {"can_id": can_id & 0x1FFFFFFF, "extended": 1 if can_id & _CAN_EFF_FLAG else 0}
    if payload == "bytes":
        return data, b"", {}
    raise ValueError(f"unknown compact payload {payload!r}")


def link_message(channel: Channel, data: bytes) -> dict:
    """The message of one compact record (what a reader of a segment sees): for a link
    channel its ``cuv_hil.LinkBytes`` message, for a packed one the message it packs, as
    the finished log's JSON reads back."""
    if channel.message_encoding == PACKED_ENCODING:
        return orjson.loads(packed_format(channel).json(data))
    meta = channel.metadata
    raw, _, ids = _split(meta.get("payload", ""), data)
    return link_bytes(meta.get("protocol", ""), meta.get("link", ""), meta.get("direction", ""), raw, ids)


_FAST_IDS: tuple[int, ...] | None = None


def _fast_ids(mavlink2) -> tuple[int, ...]:
    """The HIL link's messages and the GCS telemetry stream's: parsed by the links' codec."""
    global _FAST_IDS
    if _FAST_IDS is None:
        from cuv_hil.mavlink.codec import HOT_MESSAGE_IDS, spec_for

        ids = list(HOT_MESSAGE_IDS)
        for name in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD",
                     "BATTERY_STATUS", "EXTENDED_SYS_STATE", "MISSION_CURRENT", "HOME_POSITION"):
            msg_id = getattr(mavlink2, f"MAVLINK_MSG_ID_{name}", None)
            try:
                spec_for(msg_id)
            except Exception:  # a message the generator cannot take stays with pymavlink
                continue
            ids.append(msg_id)
        _FAST_IDS = tuple(ids)
    return _FAST_IDS


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, (bytes, bytearray)) else value


class Expansion:
    """The output channels of one input file's compact channels (shared by its channels, so a
    decoded topic gets one inferred schema), and the bytes that did not decode."""

    def __init__(self, output_channel: OutputChannel) -> None:
        self._output_channel = output_channel
        self._decoded: dict[str, int] = {}  # decoded topic -> output channel
        self._getters: dict[str, tuple[tuple[str, ...], Callable]] = {}
        self.undecoded = 0  # records whose packets did not all decode, or not to the counted number

    def expander(self, channel: Channel, schema: tuple[str, str, bytes]) -> Callable[[bytes, int], list[tuple[int, bytes]]]:
        """A function from one compact record (its bytes, and its MCAP sequence: the number of
        messages the link counted, 0 if not given) to its ``(output channel, JSON)`` messages."""
        from cuv_hil.mavlink.codec import FrameCodec  # the links' own fast parser (pymavlink's objects)
        from cuv_hil.mavlink.esc_status import mavlink2  # the links' dialect, with ESC_STATUS

        name, _, data = schema
        link_id = self._output_channel(channel.topic, name, data)
        if channel.message_encoding == PACKED_ENCODING:  # the message the record packs, on its own topic
            to_json = packed_format(channel).json
            return lambda record, counted=0: [(link_id, to_json(record))]
        meta = dict(channel.metadata)
        payload, protocol, link, direction = meta.get("payload", ""), meta.get("protocol", ""), meta.get("link", ""), meta.get("direction", "")
        prefix = f"{channel.topic}/{direction}/"
        decode = payload in ("mavlink", "mavlink-listed")
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        fast = FrameCodec(parser, _fast_ids(mavlink2)).parse
        bad_types = (mavlink2.MAVLink_bad_data, mavlink2.MAVLink_unknown)

        def expand(record: bytes, counted: int = 0) -> list[tuple[int, bytes]]:
            raw, packets, ids = _split(payload, record)
            out = [(link_id, orjson.dumps(link_bytes(protocol, link, direction, raw, ids)))]
            if decode and packets:
                whole = True
                msgs = fast(packets)  # None unless every byte is a whole, CRC-good frame it knows
                if msgs is None:
                    try:
                        msgs = parser.parse_buffer(packets) or ()
                    except Exception:  # pymavlink raises on some malformed headers even when robust
                        msgs, whole = (), False
                if parser.buf_len() > 0:  # a torn packet: drop it, as a datagram link does
                    whole = False
                    parser.buf, parser.buf_index = bytearray(), 0
                    parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
                for msg in msgs:
                    if isinstance(msg, bad_types):
                        whole = False
                    else:
                        out.append(self._decoded_message(prefix, msg))
                if not whole or (counted and len(out) - 1 != counted):
                    self.undecoded += 1
            return out

        return expand

    def _decoded_message(self, prefix: str, msg: Any) -> tuple[int, bytes]:
        msg_name = msg.get_type()
        getter = self._getters.get(msg_name)
        if getter is None:
            names = tuple(msg.get_fieldnames())
            get = attrgetter(*names) if len(names) > 1 else (lambda m, a=attrgetter(names[0]): (a(m),))
            getter = self._getters[msg_name] = (names, get)
        names, get = getter
        fields = dict(zip(names, get(msg)))
        try:
            data = orjson.dumps(fields)
        except TypeError:  # bytes fields: as a list of numbers
            fields = {k: _plain(v) for k, v in fields.items()}
            data = orjson.dumps(fields)
        topic = prefix + msg_name
        out_id = self._decoded.get(topic)
        if out_id is None:
            title = "cuv_hil.inferred" + topic.replace("/", ".")
            out_id = self._decoded[topic] = self._output_channel(topic, title, schema_bytes(infer_schema(fields, title=title)))
        return out_id, data
