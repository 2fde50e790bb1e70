"""Merge the segments of one flight (one per process) into one time-ordered, indexed file.

Schemas equal in name, encoding and content are stored once; channels equal in topic,
encoding, schema and metadata become one channel; every metadata record is kept, and
attachments equal in name, media type and content once. A damaged segment (a process
that was killed) contributes everything readable, and the report says what was damaged.
"""

from __future__ import annotations

import heapq
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import orjson
from mcap.records import Channel

from cuv_hil.errors import UserError
from cuv_hil.log.reader import FlightLog, open_log
from cuv_hil.log.recorder import PROFILE, package_versions
from cuv_hil.log.scan import Damage, Progress, RawMessage
from cuv_hil.log.segment_writer import SegmentWriter

_REPORT_EVERY = 5000
_CHUNK_BYTES = 1 << 20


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


class _Remap:
    """New schema and channel ids in the output, deduplicated across inputs."""

    def __init__(self, writer: SegmentWriter) -> None:
        self._writer = writer
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._channels: dict[tuple, int] = {}
        self.topic_schemas: dict[str, set[int]] = {}  # topic -> output schema ids

    def channel(self, log: FlightLog, channel: Channel) -> int:
        name, encoding, data = log.schema_of(channel)
        schema_id = 0
        if encoding or name:
            key = (name, encoding, data)
            if key not in self._schemas:
                self._schemas[key] = self._writer.register_schema(name, encoding, data)
            schema_id = self._schemas[key]
        ckey = (channel.topic, channel.message_encoding, schema_id, tuple(sorted(channel.metadata.items())))
        if ckey not in self._channels:
            self._channels[ckey] = self._writer.register_channel(
                channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
            )
            self.topic_schemas.setdefault(channel.topic, set()).add(schema_id)
        return self._channels[ckey]


def _tagged(i: int, log: FlightLog) -> Iterator[tuple[int, int, Channel, RawMessage]]:
    for channel, raw in log.raw_messages(allow_damaged=True):
        yield raw.log_time, i, channel, raw


def _ordered(logs: Sequence[FlightLog]) -> Iterator[tuple[int, int, Channel, RawMessage]]:
    streams = [_tagged(i, log) for i, log in enumerate(logs)]
    # ties: the earlier segment first (keys never reach the Channel, the pair is unique)
    return heapq.merge(*streams, key=lambda item: (item[0], item[1]))


def write_combined(
    logs: Sequence[FlightLog],
    out_path: str | os.PathLike,
    *,
    progress: Progress | None,
    overwrite: bool,
    note: tuple[str, dict],
) -> MergeReport:
    """Write every readable message, metadata and attachment of ``logs`` into one new file,
    with a metadata record ``note = (name, data)`` that also lists the inputs' damage."""
    out_path = Path(out_path)
    if any(Path(log.path).resolve() == out_path.resolve() for log in logs):
        raise UserError(f"output {out_path} is one of the inputs")
    try:
        f = open(out_path, "wb" if overwrite else "xb")
    except OSError as exc:
        raise UserError(f"cannot create {out_path}: {exc.strerror or exc}") from exc
    total = sum(log.message_count for log in logs)
    per_topic: Counter[str] = Counter()
    try:
        with f:
            writer = SegmentWriter(f)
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
            damage = {str(log.path): [f"byte {d.offset}: {d.reason}" for d in log.damage] for log in logs if log.damage}
            note_name, note_data = note
            writer.add_metadata(note_name, {k: orjson.dumps(v).decode() for k, v in {**note_data, "damage": damage}.items()})
            remap = _Remap(writer)
            ids: dict[tuple[int, int], int] = {}
            for done, (log_time, i, channel, raw) in enumerate(_ordered(logs), start=1):
                key = (i, raw.channel_id)
                new_id = ids.get(key)
                if new_id is None:
                    new_id = ids[key] = remap.channel(logs[i], channel)
                writer.add_message(new_id, log_time, raw.data, raw.publish_time, raw.sequence)
                if writer.pending_bytes >= _CHUNK_BYTES:
                    writer.flush()
                per_topic[channel.topic] += 1
                if progress is not None and done % _REPORT_EVERY == 0:
                    progress(done, total)
            writer.finish()
    except BaseException as exc:
        out_path.unlink(missing_ok=True)  # we created it: leave no half-written log behind
        if isinstance(exc, OSError):
            raise UserError(f"cannot write {out_path}: {exc.strerror or exc}") from exc
        raise
    if progress is not None:
        progress(total, total)
    return MergeReport(
        out_path=str(out_path),
        messages=sum(per_topic.values()),
        per_topic=dict(per_topic),
        segments=tuple(SegmentReport(str(log.path), log.message_count, log.damage) for log in logs),
        conflicts=tuple(sorted(t for t, ids in remap.topic_schemas.items() if len(ids) > 1)),
    )
