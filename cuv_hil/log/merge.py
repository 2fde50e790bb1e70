"""Merge the segments of one flight (one per process) into one time-ordered, indexed file.

Schemas equal in name, encoding and content are stored once; channels equal in topic,
encoding, schema and metadata become one channel; every metadata record is kept, and
attachments equal in name, media type and content once. A damaged segment (a process
that was killed) contributes everything readable, and the report says what was damaged.
A segment's compact link channels are expanded on the way (:mod:`cuv_hil.log.expand`):
the output holds JSON channels only.
"""

from __future__ import annotations

import heapq
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path

import orjson
from mcap.records import Channel

from cuv_hil.errors import UserError
from cuv_hil.log.reader import FlightLog, open_log
from cuv_hil.log.recorder import PROFILE, package_versions
from cuv_hil.log.expand import Expansion, is_compact
from cuv_hil.log.scan import Damage, Progress, RawMessage
from cuv_hil.log.segment_writer import SegmentWriter

_REPORT_EVERY = 5000
_CHUNK_BYTES = 1 << 20
_RECORD_BYTES = 31  # a message record's opcode, length, channel, sequence and two times
#: Topics a finished log keeps in chunks of their own: what ``cuv-hil replay`` reads
#: (mission/replay.py), so reading them decompresses nothing else (with
#: ``open_log(check_chunks=False)``, which finds each chunk's channels in its message indexes);
#: and ``/plant/link/hil``, the same datagrams seen from the plant: in the same chunks zstd
#: stores them once (without it a real flight's log grew 6.5 %; with it, it is 0.7 % smaller
#: than in one stream, for 4 % more CPU reading the replay's topics).
#: MCAP lets chunks overlap in time; readers in log-time order -- ours, the mcap library's,
#: Foxglove -- merge them, and the chunk indexes list each chunk's channels.
OWN_CHUNK_TOPICS = frozenset({"/autopilot/link/hil", "/autopilot/estimate", "/autopilot/output", "/plant/truth", "/plant/link/hil"})
#: zstd level of a finished log (merge, recover, a recorder's close): written once, after
#: the flight, so a level that compresses better than the segments' in-flight level.
MERGE_ZSTD_LEVEL = 3


@dataclass(frozen=True)
class SegmentReport:
    path: str
    messages: int
    damage: tuple[Damage, ...]


@dataclass(frozen=True)
class MergeReport:
    out_path: str
    messages: int
    per_topic: dict[str, int]
    segments: tuple[SegmentReport, ...]
    conflicts: tuple[str, ...] = field(default=())  # topics that carry several schemas
    undecoded: int = 0  # compact link records whose counted MAVLink packets did not all decode

    @property
    def damaged(self) -> bool:
        return any(s.damage for s in self.segments)


def segment_path(log_path: str | os.PathLike, segment: str) -> Path:
    """Where process ``segment`` writes its part of ``log_path``: ``flight.mcap`` -> ``flight.plant.mcap``."""
    log_path = Path(log_path)
    return log_path.with_name(f"{log_path.stem}.{segment}{log_path.suffix or '.mcap'}")


def merge(
    segments: Sequence[str | os.PathLike],
    out_path: str | os.PathLike,
    *,
    progress: Progress | None = None,
    overwrite: bool = False,
) -> MergeReport:
    """Merge ``segments`` into ``out_path``; ``progress(done, total)`` counts messages."""
    if not segments:
        raise UserError("merge needs at least one segment")
    logs = [open_log(p) for p in segments]
    note = {"merged_from": [str(p) for p in segments]}
    return write_combined(logs, out_path, progress=progress, overwrite=overwrite, note=("cuv-hil.merge", note))


class _ChunkGroup:
    """The messages of one group of channels waiting for their own chunk."""

    __slots__ = ("records", "nbytes")

    def __init__(self) -> None:
        self.records: list[tuple[int, int, bytes, int, int]] = []
        self.nbytes = 0


def _write_groups(writer: SegmentWriter, groups: Sequence[_ChunkGroup]) -> None:
    """Each group's messages as a chunk of its own, all groups at once (when one is full): the
    groups' chunks then span the same time, so a reader in log-time order holds one chunk per
    group at a time, and a file cut short has lost the same span of every topic."""
    for group in groups:
        if group.records:
            # the writer's open chunk is empty between groups: this chunk holds this group only
            # (and any schema and channel records registered since the last one, before their messages)
            writer.add_batch(group.records)
            writer.flush()
            group.records.clear()
            group.nbytes = 0


class _Remap:
    """New schema and channel ids in the output, deduplicated across inputs."""

    def __init__(self, writer: SegmentWriter) -> None:
        self._writer = writer
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._channels: dict[tuple, int] = {}
        self.topic_schemas: dict[str, set[int]] = {}  # topic -> output schema ids

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        if not (encoding or name):
            return 0
        key = (name, encoding, data)
        if key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(name, encoding, data)
        return self._schemas[key]

    def _channel(self, topic: str, encoding: str, schema_id: int, metadata: dict) -> int:
        ckey = (topic, encoding, schema_id, tuple(sorted(metadata.items())))
        if ckey not in self._channels:
            self._channels[ckey] = self._writer.register_channel(topic, encoding, schema_id, dict(metadata))
            self.topic_schemas.setdefault(topic, set()).add(schema_id)
        return self._channels[ckey]

    def channel(self, log: FlightLog, channel: Channel) -> int:
        return self._channel(channel.topic, channel.message_encoding, self._schema(*log.schema_of(channel)), channel.metadata)

    def json_channel(self, topic: str, schema_name: str, schema_data: bytes) -> int:
        """A JSON channel with a named JSON schema and no metadata (what the recorder declares)."""
        return self._channel(topic, "json", self._schema(schema_name, "jsonschema", schema_data), {})


def _tagged(i: int, log: FlightLog) -> Iterator[tuple[int, int, Channel, RawMessage]]:
    for channel, raw in log.raw_messages(allow_damaged=True):
        yield raw.log_time, i, channel, raw


def _ordered(logs: Sequence[FlightLog]) -> Iterator[tuple[int, int, Channel, RawMessage]]:
    streams = [_tagged(i, log) for i, log in enumerate(logs)]
    # ties: the earlier segment first (keys never reach the Channel, the pair is unique)
    return heapq.merge(*streams, key=itemgetter(0, 1))


def write_combined(
    logs: Sequence[FlightLog],
    out_path: str | os.PathLike,
    *,
    progress: Progress | None,
    overwrite: bool,
    note: tuple[str, dict] | None,
    zstd_level: int = MERGE_ZSTD_LEVEL,
) -> MergeReport:
    """Write every readable message, metadata and attachment of ``logs`` into one new file,
    compact channels expanded, with a metadata record ``note = (name, data)`` (if given)
    that also lists the inputs' damage. ``progress`` counts input messages."""
    out_path = Path(out_path)
    if any(Path(log.path).resolve() == out_path.resolve() for log in logs):
        raise UserError(f"output {out_path} is one of the inputs")
    try:
        f = open(out_path, "wb" if overwrite else "xb")
    except OSError as exc:
        raise UserError(f"cannot create {out_path}: {exc.strerror or exc}") from exc
    total = sum(log.message_count for log in logs)
    counts: Counter[int] = Counter()  # output channel -> messages
    expansions: list[Expansion] = []
    try:
        with f:
            writer = SegmentWriter(f, zstd_level=zstd_level)
            writer.start(profile=PROFILE, library=f"cuv-hil/{package_versions()['cuv-hil']}")
            seen_attachments = set()
            for log in logs:
                for name, data in log.metadata:
                    writer.add_metadata(name, data)
                for a in log.attachments:
                    key = (a.name, a.media_type, a.data)
                    if key not in seen_attachments:
                        seen_attachments.add(key)
                        writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            if note is not None:
                damage = {str(log.path): [f"byte {d.offset}: {d.reason}" for d in log.damage] for log in logs if log.damage}
                note_name, note_data = note
                writer.add_metadata(note_name, {k: orjson.dumps(v).decode() for k, v in {**note_data, "damage": damage}.items()})
            remap = _Remap(writer)
            expansions = [Expansion(remap.json_channel) for _ in logs]
            targets: dict[tuple[int, int], object] = {}  # (input, channel) -> output id, or an expander
            own, rest = groups = (_ChunkGroup(), _ChunkGroup())
            group_of: dict[int, _ChunkGroup] = {}  # output channel -> the group whose chunks hold it

            def group(out_id: int) -> _ChunkGroup:
                g = group_of[out_id] = own if writer.channels[out_id].topic in OWN_CHUNK_TOPICS else rest
                return g

            for done, (log_time, i, channel, raw) in enumerate(_ordered(logs), start=1):
                key = (i, raw.channel_id)
                target = targets.get(key)
                if target is None:
                    log = logs[i]
                    target = targets[key] = (
                        expansions[i].expander(channel, log.schema_of(channel)) if is_compact(channel) else remap.channel(log, channel)
                    )
                if target.__class__ is int:
                    g = group_of.get(target) or group(target)
                    g.records.append((target, log_time, raw.data, raw.publish_time, raw.sequence))
                    g.nbytes += _RECORD_BYTES + len(raw.data)
                    counts[target] += 1
                    if g.nbytes >= _CHUNK_BYTES:
                        _write_groups(writer, groups)
                else:
                    for out_id, data in target(raw.data, raw.sequence):
                        g = group_of.get(out_id) or group(out_id)
                        g.records.append((out_id, log_time, data, raw.publish_time, 0))
                        g.nbytes += _RECORD_BYTES + len(data)
                        counts[out_id] += 1
                        if g.nbytes >= _CHUNK_BYTES:
                            _write_groups(writer, groups)
                if progress is not None and done % _REPORT_EVERY == 0:
                    progress(done, total)
            _write_groups(writer, groups)
            writer.finish()
    except BaseException as exc:
        out_path.unlink(missing_ok=True)  # we created it: leave no half-written log behind
        if isinstance(exc, OSError):
            raise UserError(f"cannot write {out_path}: {exc.strerror or exc}") from exc
        raise
    if progress is not None:
        progress(total, total)
    topic_of = {cid: ch.topic for cid, ch in writer.channels.items()}
    per_topic: Counter[str] = Counter()
    for cid, n in counts.items():
        per_topic[topic_of[cid]] += n
    return MergeReport(
        out_path=str(out_path),
        messages=sum(per_topic.values()),
        per_topic=dict(per_topic),
        segments=tuple(SegmentReport(str(log.path), log.message_count, log.damage) for log in logs),
        conflicts=tuple(sorted(t for t, ids in remap.topic_schemas.items() if len(ids) > 1)),
        undecoded=sum(e.undecoded for e in expansions),
    )
