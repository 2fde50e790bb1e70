"""Read a flight log: time-ordered messages with decoded JSON, and a summary.

Every file is indexed by one damage-tolerant pass (:mod:`cuv_hil.log.scan`), so a
truncated segment of a killed process reads like a clean one up to its damage. Errors:

- missing, empty, unreadable or not MCAP: :class:`LogFormatError` from :func:`open_log`;
- truncated or corrupted: :func:`open_log` succeeds, ``FlightLog.damage`` says where and
  why, :meth:`FlightLog.messages` yields every readable message and then raises
  :class:`DamagedLogError` (pass ``allow_damaged=True`` to stop quietly instead);
- another profile or encoding: ``summary().foreign`` says so; asking for messages of a
  non-JSON channel raises :class:`ForeignLogError`.

A segment's compact link channels (``cuv-hil.link``, :mod:`cuv_hil.log.expand`) are ours:
:meth:`FlightLog.messages` gives each record as its ``cuv_hil.LinkBytes`` message; the
decoded MAVLink topics exist only once the segment is expanded (close, merge, recover).
"""

from __future__ import annotations

import heapq
import operator
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import orjson
from mcap.records import Attachment, Channel

from cuv_hil.log.errors import DamagedLogError, ForeignLogError
from cuv_hil.log.expand import is_compact, link_message
from cuv_hil.log.recorder import PROFILE
from cuv_hil.log.scan import (
    BAD_CHUNK_ERRORS,
    RECORD_HEADER_BYTES,
    Damage,
    Index,
    Progress,
    RawMessage,
    read_block,
    read_block_columns,
    scan,
)


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    schema_name: str
    message_encoding: str
    count: int
    first_ns: int
    last_ns: int
    rate_hz: float  # mean rate between the first and last message (0 if fewer than two)


@dataclass(frozen=True)
class LogSummary:
    path: str
    size_bytes: int
    profile: str
    library: str
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: tuple[TopicSummary, ...]
    metadata: tuple[tuple[str, dict[str, str]], ...]
    attachments: tuple[tuple[str, str, int], ...]  # name, media type, bytes
    complete: bool
    damage: tuple[Damage, ...]
    foreign: tuple[str, ...]  # why this is not a plain cuv-hil log

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LogMessage:
    topic: str
    t_ns: int  # log time: simulated ns
    publish_ns: int
    schema_name: str
    data: dict


class FlightLog:
    """An indexed MCAP file. Build it with :func:`open_log`."""

    def __init__(self, index: Index) -> None:
        self._index = index

    @property
    def path(self) -> Path:
        return self._index.path

    @property
    def damage(self) -> tuple[Damage, ...]:
        return tuple(self._index.damage)

    @property
    def channels(self) -> dict[int, Channel]:
        return dict(self._index.channels)

    def schema_of(self, channel: Channel) -> tuple[str, str, bytes]:
        """(name, encoding, data) of a channel's schema; empty for schemaless channels."""
        schema = self._index.schemas.get(channel.schema_id)
        return ("", "", b"") if schema is None else (schema.name, schema.encoding, schema.data)

    @property
    def metadata(self) -> list[tuple[str, dict[str, str]]]:
        return [(m.name, dict(m.metadata)) for m in self._index.metadata]

    @property
    def attachments(self) -> list[Attachment]:
        return list(self._index.attachments)

    @property
    def message_count(self) -> int:
        return self._index.message_count

    def damage_error(self) -> DamagedLogError | None:
        """The error that describes this file's damage, or None if it is clean."""
        if not self._index.damage:
            return None
        first = self._index.damage[0]
        more = f" (+{len(self._index.damage) - 1} more)" if len(self._index.damage) > 1 else ""
        return DamagedLogError(
            f"{self.path} is damaged at byte {first.offset}: {first.reason}{more}; "
            f"{self.message_count} messages before and around it are readable "
            f"(repair with 'cuv-hil log recover {self.path} OUT')",
            offset=first.offset,
        )

    def foreign_reasons(self) -> list[str]:
        index = self._index
        reasons = []
        profile = index.header.profile if index.header is not None else ""
        if profile != PROFILE:
            reasons.append(f"profile {profile!r}, not {PROFILE!r}")
        for channel in index.channels.values():
            if channel.message_encoding != "json" and not is_compact(channel):
                reasons.append(f"topic {channel.topic!r} is {channel.message_encoding!r}, not json")
        return reasons

    def summary(self) -> LogSummary:
        index = self._index
        topics = []
        for channel_id, stats in sorted(index.channel_stats.items()):
            channel = index.channels.get(channel_id)
            if channel is None:
                continue  # its channel record was lost with the damage
            span_ns = stats.last_ns - stats.first_ns
            topics.append(
                TopicSummary(
                    topic=channel.topic,
                    schema_name=self.schema_of(channel)[0],
                    message_encoding=channel.message_encoding,
                    count=stats.count,
                    first_ns=stats.first_ns,
                    last_ns=stats.last_ns,
                    rate_hz=(stats.count - 1) / (span_ns / 1e9) if stats.count > 1 and span_ns > 0 else 0.0,
                )
            )
        starts = [s.first_ns for s in index.channel_stats.values()]
        ends = [s.last_ns for s in index.channel_stats.values()]
        start_ns, end_ns = (min(starts), max(ends)) if starts else (0, 0)
        return LogSummary(
            path=str(index.path),
            size_bytes=index.size,
            profile=index.header.profile if index.header else "",
            library=index.header.library if index.header else "",
            start_ns=start_ns,
            end_ns=end_ns,
            duration_s=(end_ns - start_ns) / 1e9,
            message_count=index.message_count,
            topics=tuple(sorted(topics, key=lambda t: t.topic)),
            metadata=tuple(self.metadata),
            attachments=tuple((a.name, a.media_type, len(a.data)) for a in index.attachments),
            complete=index.complete,
            damage=tuple(index.damage),
            foreign=tuple(self.foreign_reasons()),
        )

    def _channel_ids(self, topics: Iterable[str] | str | None) -> set[int]:
        channels = self._index.channels
        if topics is None:
            return set(channels)
        wanted = {topics} if isinstance(topics, str) else set(topics)
        return {cid for cid, ch in channels.items() if ch.topic in wanted}

    def raw_messages(
        self,
        topics: Iterable[str] | str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        allow_damaged: bool = False,
    ) -> Iterator[tuple[Channel, RawMessage]]:
        """Messages in log-time order (file order on ties), undecoded, in ``[start_ns, end_ns)``."""
        wanted = self._channel_ids(topics)
        lo = -1 if start_ns is None else start_ns
        hi = 1 << 64 if end_ns is None else end_ns
        blocks = sorted(
            (b for b in self._index.blocks if b.channel_ids & wanted and b.end_ns >= lo and b.start_ns < hi),
            key=lambda b: (b.start_ns, b.offset),
        )
        only = frozenset(wanted)  # only their records are built (a message of an unknown channel: none)
        channels = self._index.channels
        pending: list[tuple[int, int, RawMessage]] = []  # (log time, file order, message)
        order = 0
        push, pop = heapq.heappush, heapq.heappop
        with open(self.path, "rb") as f:
            for k, block in enumerate(blocks):
                # nothing in this or a later block is earlier than block.start_ns
                while pending and pending[0][0] <= block.start_ns:
                    message = pop(pending)[2]
                    yield channels[message.channel_id], message
                try:
                    messages = read_block(f, block, only)
                except BAD_CHUNK_ERRORS as exc:
                    if block.checked:  # checked when indexed: changed on disk since
                        raise DamagedLogError(f"{self.path}: chunk at byte {block.offset} no longer reads: {exc}", offset=block.offset) from exc
                    # indexed from its message indexes (open_log(check_chunks=False)): damage found now
                    self._index.damage.append(Damage(block.offset - RECORD_HEADER_BYTES, f"bad chunk record: {exc}"))
                    continue
                if block.start_ns < lo or block.end_ns >= hi:
                    messages = [m for m in messages if lo <= m.log_time < hi]
                later = blocks[k + 1].start_ns if k + 1 < len(blocks) else hi
                if not pending and later >= block.end_ns and _in_time_order(messages):
                    # alone in its time span (one topic group's chunks follow each other): as it is
                    for message in messages:
                        yield channels[message.channel_id], message
                    continue
                for message in messages:
                    push(pending, (message.log_time, order, message))
                    order += 1
            while pending:
                message = pop(pending)[2]
                yield channels[message.channel_id], message
        error = self.damage_error()
        if error is not None and not allow_damaged:
            raise error

    def message_runs(
        self, topics: Iterable[str] | str | None = None, *, allow_damaged: bool = False
    ) -> Iterator[tuple[list[int], list[int], list[bytes]]]:
        """The messages of :meth:`raw_messages`, in its order, as runs of ``(channel ids, log times,
        data)``: a block alone in its time span is one run, nothing is built per message (a reader
        of many small messages, as replay); messages the time merge interleaves come one per run."""
        wanted = self._channel_ids(topics)
        blocks = sorted((b for b in self._index.blocks if b.channel_ids & wanted), key=lambda b: (b.start_ns, b.offset))
        only = frozenset(wanted)
        pending: list[tuple[int, int, int, bytes]] = []  # (log time, file order, channel, data)
        order = 0
        push, pop = heapq.heappush, heapq.heappop
        with open(self.path, "rb") as f:
            for k, block in enumerate(blocks):
                while pending and pending[0][0] <= block.start_ns:
                    t, _, cid, data = pop(pending)
                    yield [cid], [t], [data]
                try:
                    ids, times, datas = read_block_columns(f, block, only)
                except BAD_CHUNK_ERRORS as exc:
                    if block.checked:
                        raise DamagedLogError(f"{self.path}: chunk at byte {block.offset} no longer reads: {exc}", offset=block.offset) from exc
                    self._index.damage.append(Damage(block.offset - RECORD_HEADER_BYTES, f"bad chunk record: {exc}"))
                    continue
                later = blocks[k + 1].start_ns if k + 1 < len(blocks) else 1 << 64
                if not pending and later >= block.end_ns and all(map(operator.le, times, times[1:])):
                    if ids:
                        yield ids, times, datas
                    continue
                for cid, t, data in zip(ids, times, datas):
                    push(pending, (t, order, cid, data))
                    order += 1
            while pending:
                t, _, cid, data = pop(pending)
                yield [cid], [t], [data]
        error = self.damage_error()
        if error is not None and not allow_damaged:
            raise error

    def messages(
        self,
        topics: Iterable[str] | str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        allow_damaged: bool = False,
    ) -> Iterator[LogMessage]:
        """Decoded messages in log-time order; see :meth:`raw_messages`."""
        for cid in self._channel_ids(topics):
            channel = self._index.channels[cid]
            if channel.message_encoding != "json" and not is_compact(channel):
                raise ForeignLogError(
                    f"{self.path}: topic {channel.topic!r} is encoded as {channel.message_encoding!r}; "
                    "cuv-hil reads json channels only"
                )
        names = {cid: self.schema_of(ch)[0] for cid, ch in self._index.channels.items()}
        for channel, raw in self.raw_messages(topics, start_ns, end_ns, allow_damaged=allow_damaged):
            if channel.message_encoding != "json":  # compact: checked above
                try:
                    data = link_message(channel, raw.data)
                except (ValueError, struct.error) as exc:
                    raise DamagedLogError(
                        f"{self.path}: a compact record on {channel.topic!r} at t={raw.log_time} ns does not decode: {exc}",
                        offset=-1,
                    ) from exc
                yield LogMessage(channel.topic, raw.log_time, raw.publish_time, names[raw.channel_id], data)
                continue
            try:
                data = orjson.loads(raw.data)
            except orjson.JSONDecodeError as exc:
                raise DamagedLogError(
                    f"{self.path}: a message on {channel.topic!r} at t={raw.log_time} ns is not valid JSON: {exc}",
                    offset=-1,
                ) from exc
            yield LogMessage(channel.topic, raw.log_time, raw.publish_time, names[raw.channel_id], data)


def _in_time_order(messages: list[RawMessage]) -> bool:
    times = [m.log_time for m in messages]
    return all(map(operator.le, times, times[1:]))


def open_log(path: str | os.PathLike, progress: Progress | None = None, *, check_chunks: bool = True) -> FlightLog:
    """Index a flight log (one pass over the file; ``progress(done_bytes, total_bytes)``).

    ``check_chunks=False`` (a reader of a few topics, as replay): a finished log's chunks are
    indexed from their message indexes and decompressed only when read, so reading some topics
    touches only the chunks that hold them; a bad chunk is then found when read (added to
    ``damage``: ``messages()`` skips it and raises at the end, as for damage found at open)."""
    return FlightLog(scan(path, progress, check_chunks=check_chunks))
