"""The flight recorder: one process, one MCAP segment, zstd chunks.

The hot path is an append to a list: every ``stage``/``append``/``append_many``/``write``
puts its record in the *pending* list, and every ``_GROUP_RECORDS`` records (a few ticks'
worth) the list is packed into the open chunk at once (:meth:`SegmentWriter.add_unindexed_many`:
one loop, one precompiled ``struct.pack`` of each record's header, the group's fixed costs
paid once), so the flush only packs the last few ticks, compresses and writes -- the packing
is spread over the ticks in small groups instead of bursting on the flush tick.
JSON channels hold what the caller wrote (orjson); the link taps write *compact* channels
instead (a datagram's bytes as they crossed the link, a CAN frame's identifier and bytes),
and the components' per-tick telemetry *packed* channels (:mod:`cuv_hil.log.packed`: one
``struct`` record of a message's values, no dict and no JSON on the tick). A component
appends its records of a tick at once (:meth:`Recorder.append_many`: one lock), and the
link taps :meth:`Recorder.stage` theirs without the lock (in call order with the others;
the flush check is made by the locked calls). The expensive
part -- base64 JSON of the raw bytes, decoding every MAVLink message into its fields, the
JSON of the packed messages -- happens after the flight, in :mod:`cuv_hil.log.expand`: at
:meth:`Recorder.close` (in place), in ``merge`` and in ``recover`` (a killed process's
segment).

Durability: every ``flush_period_ns`` of the injected clock (checked on each locked call --
``append``, ``append_many``, ``write``, :meth:`Recorder.poll` -- and by ``stage`` once a
record's own time reaches the due time) and whenever ``chunk_size`` bytes are queued, the queue is written
as a chunk with its message indexes (:class:`SegmentWriter`, the same layout as
``mcap.writer.Writer`` with a cheaper per-message path). The file object has no
user-space buffer, so those bytes are in the kernel at once and survive a SIGKILL of the
process; there is no fsync, so a power cut may lose more. After a failed write the file
is cut back to the end of the last whole chunk, so the written/dropped counters are exact.

Failure: a file that cannot be created or written at start is a :class:`UserError`
naming the path and the reason. A write error in flight (disk full, I/O error) never
raises into the caller's loop: the recorder turns *degraded*, stops writing, keeps what
was already flushed (a truncated segment that ``cuv-hil log recover`` repairs) and counts
every message it drops from then on, including those of the unflushed chunk.
"""

from __future__ import annotations

import base64
import struct
import operator
import os
import platform
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import orjson

from cuv_hil.clock import Clock, wall_time_ns
from cuv_hil.errors import UserError
from cuv_hil.log.errors import LogSchemaError
from cuv_hil.log.schemas import KNOWN_SCHEMAS, LINK_BYTES, JsonSchema, infer_schema, schema_bytes
from cuv_hil.log.packed import Layout, PackedFormat, layout_of
from cuv_hil.log.segment_writer import SegmentWriter, UnpackableRecord

PROFILE = "cuv-hil"
METADATA_NAME = "cuv-hil"
_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY
_VERSIONED = ("cuv-hil", "numpy", "pymavlink", "python-can", "mcap", "zstandard", "orjson")
_PROTOCOLS = frozenset({"mavlink", "can"})
_DIRECTIONS = frozenset({"rx", "tx"})
_TIME_END = 1 << 64
#: Pending records that a locked call packs into the open chunk (one add_records): ~9 ticks of
#: a single-process run, ~11 kB -- the fixed cost of a pack is shared by that many records.
_GROUP_RECORDS = 128
#: Pending records that make stage() itself take the lock, pack them and check the flush (a
#: producer that only stages; every loop of this project also makes a locked call a tick).
_PENDING_MAX = 2 * _GROUP_RECORDS
#: Message encoding of the compact link channels of a segment (expanded by merge/recover/close).
COMPACT_LINK_ENCODING = "cuv-hil.link"
COMPACT_PAYLOADS = frozenset({"mavlink", "mavlink-listed", "bytes", "can"})
#: Message encoding of a segment's packed telemetry channels (:mod:`cuv_hil.log.packed`).
PACKED_ENCODING = "cuv-hil.packed"
#: zstd level of a segment's chunks: compressed in the loop as the chunk grows, so a fast
#: level that still shrinks the data well. On a real run's records (a second's chunk, fed in
#: FEED_BYTES steps, minimum of 15) level 1 took 4.5 us a tick in 16 kB steps, ratio 4.35; -2
#: in 64 kB steps 2.4 us, ratio 4.09. The finished log is recompressed at MERGE_ZSTD_LEVEL.
SEGMENT_ZSTD_LEVEL = -2
#: The open chunk is compressed in steps of this many bytes as it grows (about every 40 ticks
#: of a single-process run, 6 times a lockstep chunk), so no tick compresses a whole flush
#: period's data at once; fewer, larger steps cost less (each ends a zstd block).
FEED_BYTES = 64 * 1024


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a flight depends on, for the metadata record."""
    found = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found


def run_metadata(*, config: Any, seed: int, argv: list[str] | tuple[str, ...], segment: str, **extra: Any) -> dict:
    """The metadata a flight's segment carries: config (a dict or a pydantic model), seed,
    command line and segment name (``plant``, ``autopilot``, ...). Versions and the wall-clock
    start are added by :class:`Recorder`.
    """
    if hasattr(config, "model_dump"):
        config = config.model_dump(mode="json")
    return {"config": config, "seed": seed, "command_line": list(argv), "segment": segment, **extra}


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else orjson.dumps(value, option=_ORJSON_OPTIONS).decode()


class _DirectFile:
    """A file with no user-space buffer: each write reaches the kernel or raises, so the
    file can be cut back to the end of the last whole chunk after a failed write, and a
    SIGKILL loses nothing that was written. The writer writes once per chunk."""

    def __init__(self, path: Path, *, overwrite: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        self._fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0), 0o644)
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self._pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._pos

    def cut(self, size: int) -> None:
        """Drop the torn tail after a failed write (a device such as /dev/full cannot be cut)."""
        try:
            os.ftruncate(self._fd, size)
            os.lseek(self._fd, size, os.SEEK_SET)
            self._pos = size
        except OSError:
            pass

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass(frozen=True)
class _Channel:
    id: int
    schema_name: str


@dataclass(frozen=True)
class RecorderStats:
    """Counters for the run summary: messages in the file per topic, and those lost."""

    written: dict[str, int]
    dropped: dict[str, int]
    degraded: bool
    error: str | None = None
    chunks_flushed: int = 0
    warnings: tuple[str, ...] = field(default=())


class Recorder:
    """Write one MCAP segment. ``log_time`` of every message is the caller's ``t_ns``
    (simulated time); ``publish_time`` is the same unless given.

    The hot path appends each message to the pending records, packed into the open chunk
    a group at a time; the chunk is compressed as it grows and written at the flush, at
    most once per ``flush_period_ns``. Channels declared with
    :meth:`packed_channel` hold packed telemetry records, those declared
    with :meth:`link_channel` compact raw records (a datagram's bytes, a CAN frame's
    identifier and bytes) that :mod:`cuv_hil.log.expand` turns into the JSON channels of a
    flight log (``cuv_hil.LinkBytes`` and the decoded MAVLink messages); :meth:`close`
    does that in place (``finalize``), and ``merge``/``recover`` do it for a segment whose
    process was killed. After :meth:`close`, ``stats().written`` counts the finished file.
    ``zstd_level=None`` stores the segment's chunks uncompressed (CRC-checked all the same):
    no compression on the loop's thread, ~3.5 x the bytes on disk until the finishing step
    writes the flight log, which is always compressed.

    Usable as a context manager; :meth:`close` is idempotent. A lock makes every method
    safe to call from several threads (it costs ~0.1 us uncontended).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        metadata: Mapping[str, Any],
        clock: Clock,
        profile: str = PROFILE,
        flush_period_ns: int = 1_000_000_000,
        chunk_size: int = 1 << 20,
        overwrite: bool = False,
        zstd_level: int | None = SEGMENT_ZSTD_LEVEL,
        finalize: bool = True,
    ) -> None:
        if flush_period_ns <= 0:
            raise ValueError("flush_period_ns must be > 0")
        self.path = Path(path)
        self._clock = clock
        self._flush_period_ns = int(flush_period_ns)
        self._chunk_size = int(chunk_size)
        self.finalize = finalize  # expand in place at close(); a launcher that merges its children's segments sets False
        self._lock = threading.Lock()
        self._channels: dict[str, _Channel] = {}
        self._link_channels: dict[tuple, int] = {}
        self._topic_of: dict[int, str] = {}  # channel id -> topic
        self._schemas: dict[str, tuple[int, bytes]] = {}  # name -> (id, schema JSON)
        self._packed: dict[str, tuple[int, str]] = {}  # topic -> (channel id, schema name) of a packed channel
        # (channel id, t_ns, data, count) records not yet in the chunk, in call order: packed
        # there in groups (_pack) under the lock; stage() appends to it without the lock (a list's
        # append, and the slice and del that take a group, are atomic)
        self._pending: list[tuple[int, int, bytes, int]] = []
        self._written: Counter[str] = Counter()  # flushed to the file
        self._dropped: Counter[str] = Counter()
        self._chunks_flushed = 0
        self._error: str | None = None
        self._warnings: list[str] = []
        self._closed = False
        try:
            self._file = _DirectFile(self.path, overwrite=overwrite)
        except OSError as exc:
            raise UserError(f"cannot create flight log {self.path}: {exc.strerror or exc}") from exc
        self._writer = SegmentWriter(self._file, zstd_level=zstd_level, feed_bytes=FEED_BYTES)
        self._add = self._writer.add_unindexed
        self._add_many = self._writer.add_unindexed_many
        self._size = 0  # the open chunk's bytes after the last pack
        self._last_flush_ns = clock.now_ns()
        self._flush_due_ns = self._last_flush_ns + self._flush_period_ns
        self._writing = True  # neither degraded nor closed: the hot path's one test
        versions = package_versions()
        record = {key: _as_text(value) for key, value in metadata.items()}
        record.setdefault("versions", _as_text(versions))
        record.setdefault("start_wall_ns", str(wall_time_ns()))
        try:  # unbuffered: a full disk or a dead device is an error here, at start
            self._writer.start(profile=profile, library=f"cuv-hil/{versions['cuv-hil']}")
            self._writer.add_metadata(METADATA_NAME, record)
        except OSError as exc:
            self._abandon_at_start()
            raise UserError(f"cannot write flight log {self.path}: {exc.strerror or exc}") from exc

    def _abandon_at_start(self) -> None:
        self._file.close()
        if self.path.is_file():  # never unlink a device such as /dev/full
            self.path.unlink(missing_ok=True)

    # -- channels ---------------------------------------------------------------------

    def channel(self, topic: str, schema_name: str, json_schema: JsonSchema | None = None) -> None:
        """Declare ``topic`` with a named JSON schema (a known one if ``json_schema`` is None).

        Declaring the same topic again with the same schema name is a no-op; with another,
        a :class:`LogSchemaError`.
        """
        with self._lock:
            if self._pending:
                self._pack()
            self._declare(topic, schema_name, json_schema)

    def _schema_id(self, schema_name: str, json_schema: JsonSchema | None) -> int:
        if json_schema is None:
            json_schema = KNOWN_SCHEMAS.get(schema_name)
            if json_schema is None:
                raise LogSchemaError(f"schema {schema_name!r} is not known: give its JSON schema")
        data = schema_bytes(json_schema)
        known = self._schemas.get(schema_name)
        if known is None:
            known = (self._writer.register_schema(schema_name, "jsonschema", data), data)
            self._schemas[schema_name] = known
        elif known[1] != data:
            raise LogSchemaError(f"schema {schema_name!r} is already registered with another layout")
        return known[0]

    def _declare(self, topic: str, schema_name: str, json_schema: JsonSchema | None) -> _Channel:
        if topic in self._packed:
            raise LogSchemaError(f"topic {topic!r} is a packed channel, not a JSON one")
        existing = self._channels.get(topic)
        if existing is not None:
            if existing.schema_name != schema_name:
                raise LogSchemaError(f"topic {topic!r} has schema {existing.schema_name!r}, not {schema_name!r}")
            return existing
        schema_id = self._schema_id(schema_name, json_schema)
        channel = _Channel(self._writer.register_channel(topic, "json", schema_id), schema_name)
        self._channels[topic] = channel
        self._registered(channel.id, topic)
        return channel

    def _registered(self, channel_id: int, topic: str) -> None:
        self._topic_of[channel_id] = topic

    def link_channel(self, topic: str, *, protocol: str, link: str, direction: str, payload: str) -> int:
        """A compact channel for the bytes one direction of a link moved; its id for :meth:`append`.

        ``payload`` says what each record holds and what the expansion makes of it
        (:mod:`cuv_hil.log.expand`): ``"mavlink"`` a datagram made exactly of the messages
        the link counted (all are decoded), ``"mavlink-listed"`` a datagram and, after it,
        the counted messages' own bytes (``<I`` datagram length first), ``"bytes"`` a
        datagram whose messages are logged apart (none decoded), ``"can"`` a CAN frame
        (``<I`` identifier, SocketCAN's extended flag in bit 31, then the data). The topic
        itself becomes one ``cuv_hil.LinkBytes`` JSON channel in the finished log.
        """
        if protocol not in _PROTOCOLS or direction not in _DIRECTIONS or payload not in COMPACT_PAYLOADS:
            raise LogSchemaError(
                f"link_channel: protocol {sorted(_PROTOCOLS)}, direction rx|tx, payload {sorted(COMPACT_PAYLOADS)}"
            )
        key = (topic, protocol, link, direction, payload)
        with self._lock:
            channel_id = self._link_channels.get(key)
            if channel_id is None:
                if self._pending:
                    self._pack()
                existing = self._channels.get(topic)
                if existing is not None:
                    raise LogSchemaError(f"topic {topic!r} is a JSON channel ({existing.schema_name!r}), not compact link bytes")
                metadata = {"protocol": protocol, "link": link, "direction": direction, "payload": payload}
                channel_id = self._writer.register_channel(
                    topic, COMPACT_LINK_ENCODING, self._schema_id(LINK_BYTES, None), metadata
                )
                self._link_channels[key] = channel_id
                self._registered(channel_id, topic)
            return channel_id

    def packed_channel(
        self, topic: str, schema_name: str, json_schema: JsonSchema | None, layouts: Sequence[Layout]
    ) -> int:
        """A packed channel (:mod:`cuv_hil.log.packed`) for ``topic``; its id for :meth:`append`.

        Each record is one message's values packed in one of ``layouts``; the finished log
        has a JSON channel on ``topic`` with ``schema_name`` (a known schema if ``json_schema``
        is None) and each record expanded to the message it packs. Declaring it again with
        the same schema name returns the same id (the layouts of the first declaration hold).
        """
        with self._lock:
            known = self._packed.get(topic)
            if known is not None:
                if known[1] != schema_name:
                    raise LogSchemaError(f"topic {topic!r} has schema {known[1]!r}, not {schema_name!r}")
                return known[0]
            if topic in self._channels or any(key[0] == topic for key in self._link_channels):
                raise LogSchemaError(f"topic {topic!r} is already declared, not as a packed channel")
            fmt = PackedFormat(layouts)
            if self._pending:
                self._pack()
            channel_id = self._writer.register_channel(
                topic, PACKED_ENCODING, self._schema_id(schema_name, json_schema), {"layouts": fmt.metadata()}
            )
            self._packed[topic] = (channel_id, schema_name)
            self._registered(channel_id, topic)
            return channel_id

    def packed_channel_like(
        self, topic: str, message: Mapping[str, Any], *, schema_name: str | None = None
    ) -> tuple[int, Layout]:
        """A packed channel whose one layout and schema are those of ``message`` (the first
        one), as :meth:`write` would have declared the topic: a known schema by
        ``schema_name``, or one inferred from ``message``. Returns the channel id and the
        layout, whose ``struct`` the caller packs the values with, in ``message``'s key order.
        """
        try:
            layout = Layout(layout_of(message))
        except TypeError as exc:
            raise LogSchemaError(f"message on {topic!r} does not pack: {exc}") from exc
        if schema_name is not None and schema_name in KNOWN_SCHEMAS:
            return self.packed_channel(topic, schema_name, None, [layout]), layout
        name = schema_name or "cuv_hil.inferred" + topic.replace("/", ".")
        try:
            inferred = infer_schema(message, title=name)
        except TypeError as exc:
            raise LogSchemaError(f"message on {topic!r}: {exc}") from exc
        return self.packed_channel(topic, name, inferred, [layout]), layout

    # -- writing ----------------------------------------------------------------------

    def write(
        self,
        topic: str,
        t_ns: int,
        message: Mapping[str, Any],
        *,
        schema_name: str | None = None,
        publish_ns: int | None = None,
    ) -> bool:
        """Log ``message`` (a JSON-able dict; numpy values allowed) at simulated ``t_ns``.

        An undeclared topic gets a known schema by ``schema_name``, or one inferred from
        this first message (named ``schema_name`` or after the topic). Returns False when
        the message was dropped (degraded recorder).
        """
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                if self._pending:  # the records so far before the new channel's record (as channel() does)
                    self._pack()
                if any(key[0] == topic for key in self._link_channels):
                    raise LogSchemaError(f"topic {topic!r} holds compact link bytes, not {schema_name or 'JSON'}")
                if topic in self._packed:
                    raise LogSchemaError(f"topic {topic!r} is a packed channel: append its packed records")
                channel = self._declare_first(topic, message, schema_name)
            elif schema_name is not None and schema_name != channel.schema_name:
                raise LogSchemaError(f"topic {topic!r} has schema {channel.schema_name!r}, not {schema_name!r}")
            try:
                data = orjson.dumps(message, option=_ORJSON_OPTIONS)
            except TypeError as exc:
                raise LogSchemaError(f"message on {topic!r} is not JSON-able: {exc}") from exc
            return self._queue_one(channel.id, t_ns, data, t_ns if publish_ns is None else publish_ns)

    def _declare_first(self, topic: str, message: Mapping[str, Any], schema_name: str | None) -> _Channel:
        if schema_name is not None and schema_name in KNOWN_SCHEMAS:
            return self._declare(topic, schema_name, None)
        name = schema_name or "cuv_hil.inferred" + topic.replace("/", ".")
        try:
            inferred = infer_schema(message, title=name)
        except TypeError as exc:
            raise LogSchemaError(f"message on {topic!r}: {exc}") from exc
        return self._declare(topic, name, inferred)

    def write_raw(
        self,
        topic: str,
        t_ns: int,
        data: bytes,
        *,
        protocol: str,
        link: str,
        direction: str,
        ids: Mapping[str, int] | None = None,
        publish_ns: int | None = None,
    ) -> bool:
        """Log bytes that crossed a link: one MAVLink datagram, or one CAN frame's payload
        (its identifier in ``ids``, e.g. ``{"can_id": 0x1401, "extended": 1}``).

        Stored as a ``cuv_hil.LinkBytes`` JSON message with the bytes in base64 (Foxglove
        shows it decoded; replay and ``--tlog`` export read it back exactly). The link taps
        use the cheaper :meth:`link_channel` / :meth:`append` instead.
        """
        if protocol not in _PROTOCOLS or direction not in _DIRECTIONS:
            raise LogSchemaError(f"write_raw: protocol must be one of {sorted(_PROTOCOLS)}, direction rx|tx")
        message = link_bytes(protocol, link, direction, data, ids)
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                if self._pending:  # the records so far before the new channel's record
                    self._pack()
                channel = self._declare(topic, LINK_BYTES, None)
            if channel.schema_name != LINK_BYTES:
                raise LogSchemaError(f"topic {topic!r} has schema {channel.schema_name!r}, not {LINK_BYTES!r}")
            return self._queue_one(channel.id, t_ns, orjson.dumps(message), t_ns if publish_ns is None else publish_ns)

    def append(self, channel_id: int, t_ns: int, data: bytes, count: int = 0) -> bool:
        """Add one record on a channel from :meth:`link_channel` or :meth:`packed_channel`
        (the taps' and the telemetry's hot path); ``count``: the messages the link counted for
        it (kept in the record's MCAP sequence field, so the expansion can check it decoded
        exactly that many; 0 for a packed record). ``data`` must be ``bytes`` (or not change
        after the call): the record is packed into the chunk with the next group."""
        with self._lock:  # _queue_one inlined for the common case
            if self._writing and t_ns.__class__ is int and 0 <= t_ns < _TIME_END:
                pending = self._pending
                pending.append((channel_id, t_ns, data, count))
                if len(pending) >= _GROUP_RECORDS:
                    self._pack()
                now_ns = self._clock.now_ns()
                if now_ns >= self._flush_due_ns or self._size >= self._chunk_size:
                    self._flush(now_ns)
                return self._error is None
            return self._queue_one(channel_id, t_ns, data, t_ns, count)

    def stage(self, channel_id: int, t_ns: int, data: bytes, count: int = 0) -> None:
        """:meth:`append` without taking the lock and without calling the clock (the link taps'
        path, ~8 records a tick): the record joins the pending ones, in call order, and the
        next call that takes the lock -- the component's telemetry of the tick, a flush, a
        poll, the close -- packs them and flushes what is due. This one takes the lock itself
        once its own time reaches the flush due time (a producer stamps its records with the
        clock's time, so a recorder that is only staged to still flushes each period) or
        ``_PENDING_MAX`` records wait. Its time is not checked here: a record that does not
        pack (a time not integer ns in [0, 2**64)) is counted as dropped when its group is
        packed, not raised (the caller may be another thread's)."""
        pending = self._pending
        pending.append((channel_id, t_ns, data, count))
        try:
            due = t_ns >= self._flush_due_ns
        except TypeError:  # not a number: its group's pack drops and counts it
            due = True
        if due or len(pending) >= _PENDING_MAX:
            with self._lock:
                self._pack()
                now_ns = self._clock.now_ns()
                if self._writing and (now_ns >= self._flush_due_ns or self._size >= self._chunk_size):
                    self._flush(now_ns)

    def _pack(self) -> None:
        """Put the pending records into the open chunk (under the lock; stage() appends meanwhile)."""
        pending = self._pending
        n = len(pending)
        group = pending[:n]
        del pending[:n]
        if not self._writing:
            for record in group:
                self._dropped[self._topic_name(record)] += 1
            return
        while True:
            try:
                self._size = self._add_many(group)
                return
            except UnpackableRecord as exc:  # rare: drop (and count) it, pack the rest
                self._dropped[self._topic_name(group[exc.index])] += 1
                group = group[exc.index + 1 :]

    def _topic_name(self, record: tuple) -> str:
        topic = self._topic_of.get(record[0]) if record else None
        return topic if topic is not None else f"(channel {record[0] if record else '?'})"

    def append_many(self, records: Sequence[tuple[int, int, bytes, int]]) -> bool:
        """:meth:`append` of several ``(channel id, t_ns, data, count)`` records at once (a
        component's records of one tick: one lock, one time check and one flush check for them
        all). A time that is not integer ns in [0, 2**64) is a :class:`LogSchemaError` naming
        the topic; the records before it are in."""
        with self._lock:
            if not self._writing:
                for channel_id, t_ns, data, count in records:
                    self._queue_one(channel_id, t_ns, data, t_ns, count)
                return False
            for record in records:  # a plain loop: cheaper here than min/max/map over the times
                t_ns = record[1]
                if t_ns.__class__ is not int or not 0 <= t_ns < _TIME_END:
                    self._check_times(records)
                    break
            pending = self._pending
            pending += records
            if len(pending) >= _GROUP_RECORDS:
                self._pack()
            now_ns = self._clock.now_ns()
            if now_ns >= self._flush_due_ns or self._size >= self._chunk_size:
                self._flush(now_ns)
            return self._error is None

    def _check_times(self, records: Sequence[tuple[int, int, bytes, int]]) -> None:
        """Raise for the first record whose time struct cannot pack, after queueing those before
        it (integer types other than int -- numpy's -- pack, as they always did here)."""
        for i, record in enumerate(records):
            try:
                value = operator.index(record[1])
            except TypeError:
                value = -1
            if not 0 <= value < _TIME_END:
                self._pending += records[:i]
                _checked_time(self._topic_name(record), record[1])

    def _queue_one(self, channel_id: int, t_ns: int, data: bytes, publish_ns: int, sequence: int = 0) -> bool:
        if self._error is not None or self._closed:
            self._dropped[self._topic_name((channel_id,))] += 1
            return False
        # refuse a time struct cannot pack with the caller's topic in the error
        if t_ns.__class__ is not int or publish_ns.__class__ is not int or not (0 <= t_ns < _TIME_END and 0 <= publish_ns < _TIME_END):
            t_ns, publish_ns = _checked_time(self._topic_of[channel_id], t_ns), _checked_time(self._topic_of[channel_id], publish_ns)
        pending = self._pending
        if publish_ns == t_ns:
            pending.append((channel_id, t_ns, data, sequence))
            if len(pending) >= _GROUP_RECORDS:
                self._pack()
        else:  # a publish time of its own: packed alone, after the pending records
            if pending:
                self._pack()
            self._size = self._add(channel_id, t_ns, data, publish_ns, sequence)
        now_ns = self._clock.now_ns()
        if now_ns >= self._flush_due_ns or self._size >= self._chunk_size:
            self._flush(now_ns)
        return self._error is None

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> bool:
        """Store a file (a config, a mission) in the log; False when dropped (degraded)."""
        with self._lock:
            if self._error is not None or self._closed:
                return False
            durable = self._file.tell()
            try:
                self._writer.add_attachment(wall_time_ns(), self._clock.now_ns(), name, media_type, bytes(data))
            except OSError as exc:
                self._file.cut(durable)
                self._degrade(exc)
                return False
            return True

    def attach_file(self, path: str | os.PathLike, name: str | None = None) -> bool:
        """Attach a text or binary file; YAML and JSON get their media type."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise UserError(f"cannot attach {path} to the flight log: {exc.strerror or exc}") from exc
        media_type = {".yaml": "application/yaml", ".yml": "application/yaml", ".json": "application/json"}.get(
            path.suffix.lower(), "application/octet-stream"
        )
        return self.attach(name or path.name, data, media_type)

    # -- durability -------------------------------------------------------------------

    def poll(self) -> None:
        """Flush if a period has passed; call it from a loop that may stop writing for a while."""
        with self._lock:
            if self._pending and not self._writing:
                self._pack()  # count what was staged after a degradation or the close
            now_ns = self._clock.now_ns()
            if self._error is None and not self._closed and now_ns - self._last_flush_ns >= self._flush_period_ns:
                self._flush(now_ns)

    def flush(self) -> None:
        """Close the chunk in progress and push it to the kernel now."""
        with self._lock:
            if self._pending and not self._writing:
                self._pack()
            if self._error is None and not self._closed:
                self._flush(self._clock.now_ns())

    def _per_topic(self, counts: list[int]) -> Counter[str]:
        """Messages per topic of per-channel-id counts (a link topic has a channel per direction)."""
        per_topic: Counter[str] = Counter()
        for cid, n in enumerate(counts):
            if n:
                per_topic[self._topic_of[cid]] += n
        return per_topic

    def _flush(self, now_ns: int) -> None:
        self._last_flush_ns = now_ns
        self._flush_due_ns = now_ns + self._flush_period_ns
        if self._pending:
            self._pack()
        pending = self._writer.open_counts
        if not any(pending):
            return
        durable = self._file.tell()
        try:
            self._writer.flush()
        except OSError as exc:
            self._file.cut(durable)
            self._degrade(exc)
            return
        self._written.update(self._per_topic(pending))
        self._chunks_flushed += 1
        self._size = 0

    def _degrade(self, exc: OSError) -> None:
        # the open chunk never reached the file whole: its messages are lost
        self._error = f"{self.path}: {exc.strerror or exc}"
        self._writing = False
        self._dropped.update(self._per_topic(self._writer.open_counts))
        self._writer.open_counts = [0] * len(self._writer.open_counts)

    # -- state ------------------------------------------------------------------------

    @property
    def degraded(self) -> bool:
        """True after a write error: the log stopped growing and messages are being dropped."""
        return self._error is not None

    @property
    def warning(self) -> str | None:
        """A loud one-line warning for the run summary, or None while healthy."""
        if self._error is None:
            return None
        lost = sum(self._dropped.values())
        return f"FLIGHT LOG DEGRADED: {self._error}; {lost} messages dropped (recover the segment with 'cuv-hil log recover')"

    def stats(self) -> RecorderStats:
        with self._lock:
            if self._pending:
                self._pack()
            warnings = tuple(self._warnings) if self.warning is None else (self.warning, *self._warnings)
            return RecorderStats(
                written=dict(self._written),
                dropped=dict(self._dropped),
                degraded=self._error is not None,
                error=self._error,
                chunks_flushed=self._chunks_flushed,
                warnings=warnings,
            )

    def close(self) -> RecorderStats:
        """Finish the file (summary and indexes) and, if it holds compact channels and
        ``finalize`` is set, expand it in place into the flight log's JSON channels;
        idempotent. Never raises on I/O errors."""
        with self._lock:
            if self._pending:
                self._pack()
            if not self._closed:
                if self._error is None:
                    durable = self._file.tell()
                    pending = self._writer.open_counts
                    try:
                        self._writer.finish()
                        self._written.update(self._per_topic(pending))
                    except OSError as exc:
                        self._file.cut(durable)
                        self._writer.open_counts = pending  # the last chunk went with the cut, written or not
                        self._degrade(exc)
                self._closed = True
                self._writing = False
                self._file.close()
                if self._error is None and self.finalize and (self._link_channels or self._packed):
                    self._expand_in_place()
        return self.stats()

    def _expand_in_place(self) -> None:
        """The finished segment, rewritten with its compact channels expanded (atomically: a
        process killed meanwhile leaves the complete segment, which merge/recover expand)."""
        from cuv_hil.log.merge import write_combined  # merge imports this module
        from cuv_hil.log.reader import open_log

        tmp = self.path.with_name(self.path.name + ".expanding")
        try:
            report = write_combined([open_log(self.path)], tmp, progress=None, overwrite=True, note=None)
            os.replace(tmp, self.path)
        except (OSError, UserError) as exc:
            tmp.unlink(missing_ok=True)
            self._warnings.append(
                f"flight log {self.path} kept as a compact segment (expanding it failed: {exc}); "
                f"'cuv-hil log recover {self.path} OUT' expands it"
            )
            return
        self._written = Counter(report.per_topic)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _checked_time(topic: str, t_ns: Any) -> int:
    try:
        value = operator.index(t_ns)
    except TypeError:
        value = -1
    if not 0 <= value < _TIME_END:
        raise LogSchemaError(f"message on {topic!r}: times must be integer ns in [0, 2**64), not {t_ns!r}")
    return value


def link_bytes(protocol: str, link: str, direction: str, data: bytes, ids: Mapping[str, int] | None) -> dict:
    """A ``cuv_hil.LinkBytes`` message (the bytes in base64)."""
    return {
        "protocol": protocol,
        "link": link,
        "direction": direction,
        "size": len(data),
        "data": base64.b64encode(data).decode("ascii"),
        "ids": dict(ids) if ids else {},
    }
