"""Taps that log what crosses a link: MAVLink datagrams and CAN frames, as compact records.

A :class:`MavlinkTap` is set as ``Link.tap`` (``cuv_hil.mavlink.connection``): for every
write and every read it appends the datagram's bytes to a compact channel ``<prefix>``
(:meth:`Recorder.link_channel`) and nothing else -- no base64, no JSON, no decoding in
the loop. The finished log gets, from those bytes (:mod:`cuv_hil.log.expand`), the raw
``cuv_hil.LinkBytes`` messages on ``<prefix>`` (what replay and the tlog export read) and
each message the link counted as sent or received on ``<prefix>/tx/<NAME>`` /
``<prefix>/rx/<NAME>`` (one topic per message type, its fields as JSON), so the log's
message counts equal the link's ``sent``/``received``. Which packets were counted is
known exactly, cheaply: a write's bytes are its messages' frames (``Link.send_many``
joins them); a read is the datagram alone when the counted messages' own bytes
(``_msgbuf``, set by pymavlink's parser and the link's codec) joined are the datagram --
a healthy peer -- and otherwise (garbage, another sender, a stream read that splits a
packet) the counted packets follow the datagram in the record. A link whose fast parser
took the whole read as its peer's good frames says so (``received_whole``): then no message
is looked at but for the time, and the unread ones are not even made. Each record also carries
how many messages were counted (its MCAP sequence field), which the expansion checks.
Read messages without their bytes (another parser) are logged decoded at once, as before.

A :class:`CanTap` does the same for a CAN node's frames (``EscGateway.tap``): the
identifier and the data bytes of each frame.

Messages are duck-typed (pymavlink's ``fieldnames``/``get_type``/``_msgbuf``): this
package imports nothing of ``cuv_hil.mavlink`` here.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from operator import attrgetter
from typing import Any, Protocol

from cuv_hil.log.errors import LogSchemaError

Now = Callable[[], int]
_U32 = struct.Struct("<I")
_MAX_CACHED_IDS = 256


class RecorderLike(Protocol):
    """What the taps and the processes' telemetry need of a :class:`~cuv_hil.log.Recorder`."""

    def write(self, topic: str, t_ns: int, message: dict, **kwargs: Any) -> object: ...
    def write_raw(self, topic: str, t_ns: int, data: bytes, **kwargs: Any) -> object: ...
    def channel(self, topic: str, schema_name: str, json_schema: dict | None = None) -> None: ...
    def link_channel(self, topic: str, *, protocol: str, link: str, direction: str, payload: str) -> int: ...
    def append(self, channel_id: int, t_ns: int, data: bytes) -> object: ...
    def append_many(self, records: Sequence[tuple[int, int, bytes, int]]) -> object: ...
    def stage(self, channel_id: int, t_ns: int, data: bytes, count: int = 0) -> None: ...
    def packed_channel(self, topic: str, schema_name: str, json_schema: dict | None, layouts: Sequence) -> int: ...
    def packed_channel_like(self, topic: str, message: dict, *, schema_name: str | None = None) -> tuple: ...


def _plain(value: Any) -> Any:
    """bytes (uint8 arrays some pymavlink versions hand out) as a list of ints for JSON."""
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


class MavlinkTap:
    """Logs a MAVLink link's datagrams in both directions (decoded after the flight).

    ``now`` gives the log time (simulated ns); ``rx_time`` may give a read's time from its
    messages instead (the autopilot learns the new time from the HIL_SENSOR it receives).
    """

    def __init__(
        self,
        recorder: RecorderLike,
        prefix: str,
        link: str,
        now: Now,
        rx_time: Callable[[Sequence], int | None] | None = None,
    ) -> None:
        self._rec = recorder
        self._append = recorder.stage  # the lock-free path: put in the chunk with the tick's telemetry
        self._prefix = prefix
        self._link = link
        self._now = now
        self._rx_time = rx_time
        self._channels: dict[tuple[str, str], int] = {}
        self._tx = self._channel("tx", "mavlink")
        self._rx = self._channel("rx", "mavlink")
        self._topics: dict[tuple[str, str], str] = {}
        self._getters: dict[str, tuple[tuple[str, ...], Callable]] = {}

    def _channel(self, direction: str, payload: str) -> int:
        channel_id = self._channels.get((direction, payload))
        if channel_id is None:
            channel_id = self._channels[(direction, payload)] = self._rec.link_channel(
                self._prefix, protocol="mavlink", link=self._link, direction=direction, payload=payload
            )
        return channel_id

    def sent(self, data: bytes, msgs: Sequence) -> None:
        # a write's bytes are its messages' frames and nothing else (Link.send_many joins
        # them): the whole datagram decodes to exactly the messages counted as sent
        self._append(self._tx, self._now(), data, len(msgs))

    def received(self, data: bytes, msgs: Sequence) -> None:
        t_ns = self._rx_time(msgs) if self._rx_time is not None else None
        if t_ns is None:
            t_ns = self._now()
        try:
            if len(msgs) == 1:
                if msgs[0]._msgbuf == data:
                    self._append(self._rx, t_ns, data, 1)
                    return
                packets = bytes(msgs[0]._msgbuf)
            else:
                packets = b"".join([m._msgbuf for m in msgs])
                if packets == data:
                    self._append(self._rx, t_ns, data, len(msgs))
                    return
        except AttributeError:  # parsed messages that do not carry their bytes: decode them now
            self._append(self._channel("rx", "bytes"), t_ns, data)
            self._log_decoded("rx", t_ns, msgs)
            return
        # garbage, another sender's messages or a split stream packet in the read: the
        # counted messages' own bytes follow the datagram
        self._append(self._channel("rx", "mavlink-listed"), t_ns, _U32.pack(len(data)) + data + packets, len(msgs))

    def received_whole(self, data: bytes, count: int, msgs: Sequence) -> None:
        """A read the link parsed as ``count`` whole good frames from its peer and nothing else
        (``Link`` calls this instead of :meth:`received`): the datagram alone, no join to check;
        ``msgs`` (the frames made into messages) only give the time."""
        t_ns = self._rx_time(msgs) if self._rx_time is not None else None
        self._append(self._rx, self._now() if t_ns is None else t_ns, data, count)

    def _log_decoded(self, direction: str, t_ns: int, msgs: Sequence) -> None:
        rec = self._rec
        for msg in msgs:
            name = msg.get_type()
            topic = self._topics.get((direction, name))
            if topic is None:
                topic = self._topics[(direction, name)] = f"{self._prefix}/{direction}/{name}"
            fields = self._fields(name, msg)
            try:
                rec.write(topic, t_ns, fields)
            except LogSchemaError:  # a field orjson cannot take: log it in plain types
                rec.write(topic, t_ns, {k: _plain(v) for k, v in fields.items()})

    def _fields(self, name: str, msg: Any) -> dict:
        getter = self._getters.get(name)
        if getter is None:
            names = tuple(msg.fieldnames)
            getter = self._getters[name] = (names, attrgetter(*names) if len(names) > 1 else _one(names[0]))
        names, get = getter
        return dict(zip(names, get(msg)))


def _one(name: str) -> Callable:
    get = attrgetter(name)
    return lambda msg: (get(msg),)


class CanTap:
    """Logs one CAN node's frames on ``topic`` (compact: identifier and data; ``cuv_hil.LinkBytes``
    with the identifier in ``ids`` in the finished log)."""

    def __init__(self, recorder: RecorderLike, topic: str, link: str, now: Now) -> None:
        self._append = recorder.stage
        self._now = now
        self._tx = recorder.link_channel(topic, protocol="can", link=link, direction="tx", payload="can")
        self._rx = recorder.link_channel(topic, protocol="can", link=link, direction="rx", payload="can")
        # the identifier as SocketCAN gives it (extended flag in bit 31: the expansion splits it),
        # packed once per identifier: a node sends and takes a handful of them
        self._ids: dict[int, bytes] = {}

    def sent(self, can_id: int, data: bytes) -> None:
        self._append(self._tx, self._now(), self._id_bytes(can_id) + data)

    def received(self, can_id: int, data: bytes) -> None:
        self._append(self._rx, self._now(), self._id_bytes(can_id) + data)

    def sent_frames(self, frames: Sequence[tuple[int, bytes]]) -> None:
        """:meth:`sent` of each of ``frames`` (a transfer's, sent at once: one time for them all)."""
        self._frames(self._tx, frames)

    def received_frames(self, frames: Sequence[tuple[int, bytes]]) -> None:
        """:meth:`received` of each of ``frames`` (taken in one poll)."""
        self._frames(self._rx, frames)

    def _frames(self, channel_id: int, frames: Sequence[tuple[int, bytes]]) -> None:
        t_ns = self._now()
        append, ids = self._append, self._ids
        for can_id, data in frames:
            prefix = ids.get(can_id)
            if prefix is None:
                prefix = self._id_bytes(can_id)
            append(channel_id, t_ns, prefix + data)

    def _id_bytes(self, can_id: int) -> bytes:
        prefix = self._ids.get(can_id)
        if prefix is None:
            prefix = _U32.pack(can_id)
            if len(self._ids) < _MAX_CACHED_IDS:  # a bus full of strangers' identifiers: packed each time
                self._ids[can_id] = prefix
        return prefix
