"""An MCAP writer whose per-message cost is one struct pack: the recorder's hot path.

``mcap.writer.Writer`` spends ~4 us of pure Python per ``add_message`` (a dataclass, five
``struct.pack`` calls and seeks into a BytesIO, per-message statistics): most of a
``Recorder.write``. This writer keeps the same file layout -- chunked, zstd, a message
index per channel after each chunk, and at the end a summary with schemas, channels,
statistics, chunk/attachment/metadata indexes, summary offsets and a CRC'd footer -- but
appends each message record to the open chunk with a single precompiled ``Struct.pack``
and packs each chunk's message indexes at once. Every other record is encoded by
``mcap.records``; the official reader (with CRC
validation) reads every file the tests write.

The stream needs only ``write`` and ``tell``; the writer never seeks.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from itertools import chain
from typing import Protocol

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from cuv_hil.log.scan import MAGIC

_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_MESSAGE_FIELDS = 2 + 4 + 8 + 8
_OP_MESSAGE = int(Opcode.MESSAGE)  # a plain int: struct packs an IntEnum member through __index__, slower
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, records' byte length
_FOOTER_PREFIX = struct.Struct("<BQQQ")


class _Stream(Protocol):
    def write(self, data: bytes, /) -> int: ...
    def tell(self) -> int: ...


class UnpackableRecord(ValueError):
    """A record of :meth:`SegmentWriter.add_unindexed_many` that does not pack; ``index`` is its
    place in the records (those before it are in the chunk, counted; it and those after are not)."""

    def __init__(self, index: int, cause: Exception) -> None:
        super().__init__(f"record {index} does not pack: {cause}")
        self.index = index


def _message_index(channel_id: int, records: list[tuple[int, int]]) -> bytes:
    """A Message Index record, packed at once (``mcap.records.MessageIndex.write`` packs
    each number on its own: ~3 us per message at every flush)."""
    n_bytes = 16 * len(records)
    head = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + n_bytes, channel_id, n_bytes)
    return head + struct.pack(f"<{2 * len(records)}Q", *chain.from_iterable(records))


def _encode(*records: McapRecord) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


class SegmentWriter:
    """``feed_bytes`` > 0: compress the open chunk as it grows, that many bytes at a time
    (a zstd stream, the CRC kept up alongside), so a flush only ends the stream and writes
    -- a recorder in a real-time loop then pays for compression evenly, in small steps,
    instead of all at once on the flush tick. 0: compress the whole chunk at the flush.

    ``zstd_level=None``: chunks are stored uncompressed (MCAP's compression ``""``), with
    their CRC; the steps then only keep the CRC up."""

    def __init__(self, stream: _Stream, *, zstd_level: int | None = 3, feed_bytes: int = 0) -> None:
        self._stream = stream
        self._compressor = zstandard.ZstdCompressor(level=zstd_level) if zstd_level is not None else None
        self._compression = "zstd" if zstd_level is not None else ""
        self._feed_bytes = int(feed_bytes) if feed_bytes > 0 else 1 << 62
        self._fed = 0  # bytes of the open chunk already given to the stream compressor
        self._feed_at = self._feed_bytes  # open chunk size at which to compress the next piece
        # messages per channel id that add_unindexed put in the open chunk (folded into the
        # totals when the chunk is written): what a recorder counts as written, or lost
        self.open_counts: list[int] = [0]
        self._crc = 0
        self._compressed: list[bytes] = []
        self._stream_compressor = self._compressor.compressobj() if feed_bytes > 0 and self._compressor is not None else None
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        # each chunk's index record encoded at its flush: ~0.3 kB, where a ChunkIndex object with
        # its offsets dict kept ~1.9 kB for the whole flight (a soak's resident memory grew with it)
        self._chunk_index_records = bytearray()
        self._chunk_count = 0
        self._message_index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_messages = 0
        self._chunk_start_ns = 0
        self._chunk_end_ns = 0
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._start_ns: int | None = None
        self._end_ns = 0

    def start(self, profile: str, library: str) -> None:
        self._stream.write(MAGIC + _encode(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._chunk += _encode(schema)  # in the data, before any message that needs it
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict | None = None) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel.id] = channel
        self._chunk += _encode(channel)
        self.open_counts += [0] * (channel.id + 1 - len(self.open_counts))
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        # pack first: a bad time (negative, not an int) raises before anything changes
        header = _MESSAGE.pack(_OP_MESSAGE, _MESSAGE_FIELDS + len(data), channel_id, sequence, log_time, publish_time)
        chunk = self._chunk
        index = self._message_index.get(channel_id)
        if index is None:
            index = self._message_index[channel_id] = []
        index.append((log_time, len(chunk)))
        chunk += header
        chunk += data
        if self._chunk_messages == 0:
            self._chunk_start_ns = self._chunk_end_ns = log_time
        elif log_time < self._chunk_start_ns:
            self._chunk_start_ns = log_time
        elif log_time > self._chunk_end_ns:
            self._chunk_end_ns = log_time
        self._chunk_messages += 1
        self._counts[channel_id] += 1

    def add_unindexed(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> int:
        """Append one message with no message index entry (the recorder's hot path: the record
        is packed into the open chunk at once, so a flush only compresses and writes; MCAP
        makes message indexes optional, readers fall back to reading the chunk, and the merge
        that finishes a log writes them). Raises ``struct.error`` for a time that does not pack,
        before anything changes. Returns the open chunk's size in bytes."""
        header = _MESSAGE.pack(_OP_MESSAGE, _MESSAGE_FIELDS + len(data), channel_id, sequence, log_time, publish_time)
        chunk = self._chunk
        chunk += header
        chunk += data
        if self._chunk_messages == 0:
            self._chunk_start_ns = self._chunk_end_ns = log_time
        elif log_time < self._chunk_start_ns:
            self._chunk_start_ns = log_time
        elif log_time > self._chunk_end_ns:
            self._chunk_end_ns = log_time
        self._chunk_messages += 1
        self.open_counts[channel_id] += 1
        size = len(chunk)
        if size >= self._feed_at:
            self._feed()
        return size

    def add_unindexed_many(self, records) -> int:
        """:meth:`add_unindexed` of ``(channel id, log time, data, sequence)`` records (publish
        time = log time), in one loop. A record that does not pack (a time not integer ns in
        [0, 2**64), a channel id not registered, data that is not bytes-like) raises
        :class:`UnpackableRecord` with its index: the records before it are in the chunk,
        counted, and no part of it is. Returns the chunk's size."""
        pack, opcode, fields = _MESSAGE.pack, _OP_MESSAGE, _MESSAGE_FIELDS
        chunk, counts = self._chunk, self.open_counts
        if self._chunk_messages:
            lo, hi = self._chunk_start_ns, self._chunk_end_ns
        else:
            lo, hi = 1 << 64, -1
        n = 0
        try:
            for channel_id, log_time, data, sequence in records:
                # the whole record first: a bad time or data raises before the chunk changes
                record = pack(opcode, fields + len(data), channel_id, sequence, log_time, log_time) + data
                counts[channel_id] += 1  # an id past the registered ones raises here, before the chunk changes
                chunk += record
                n += 1
                if log_time < lo:
                    lo = log_time
                if log_time > hi:
                    hi = log_time
        except (struct.error, TypeError, ValueError, IndexError) as exc:
            raise UnpackableRecord(n, exc) from exc
        finally:
            if n:
                self._chunk_start_ns, self._chunk_end_ns = lo, hi
                self._chunk_messages += n
        size = len(chunk)
        if size >= self._feed_at:
            self._feed()
        return size

    def _feed(self) -> None:
        """Give the chunk's new bytes to the stream compressor (zstd runs without the GIL)."""
        stream = self._stream_compressor
        # a view, not a copy; released before the chunk grows again (zstd copies what it keeps)
        with memoryview(self._chunk) as chunk, chunk[self._fed :] as piece:
            self._crc = zlib.crc32(piece, self._crc)
            out = stream.compress(piece) if stream is not None else None
        if stream is not None:
            if out:
                self._compressed.append(out)
            # end the block now: zstd would otherwise buffer up to 128 kB and compress it in one go
            self._compressed.append(stream.flush(zstandard.COMPRESSOBJ_FLUSH_BLOCK))
        self._fed = len(self._chunk)
        self._feed_at = self._fed + self._feed_bytes

    def _compress_chunk(self) -> tuple[bytes, int, int]:
        """(compressed data, uncompressed size, CRC of the uncompressed data) of the open chunk."""
        if self._compressor is not None and self._stream_compressor is None:  # compressed whole at the flush
            data = bytes(self._chunk)
            return self._compressor.compress(data), len(data), zlib.crc32(data)
        if self._fed < len(self._chunk):
            self._feed()
        if self._stream_compressor is None:  # stored as it is, its CRC kept up by the steps
            data = bytes(self._chunk)
        else:
            self._compressed.append(self._stream_compressor.flush())
            data = b"".join(self._compressed)
            self._stream_compressor = self._compressor.compressobj()
            self._compressed = []
        result = data, self._fed, self._crc
        self._fed, self._crc = 0, 0
        # after the last _feed: the next chunk is compressed in steps from its start again (set
        # before that _feed, the step was left at the old chunk's size, and every chunk after
        # the first was compressed whole at its flush)
        self._feed_at = self._feed_bytes
        return result

    def add_batch(self, records: list[tuple[int, int, bytes, int, int]]) -> None:
        """Append many indexed messages ``(channel id, log time, data, publish time, sequence)``."""
        for channel_id, log_time, data, publish_time, sequence in records:
            self.add_message(channel_id, log_time, data, publish_time, sequence)

    @property
    def channels(self) -> dict[int, Channel]:
        return dict(self._channels)

    @property
    def pending_bytes(self) -> int:
        return len(self._chunk)

    def flush(self) -> None:
        """Write the open chunk (if it holds a message) and its message indexes."""
        if self._chunk_messages == 0:
            return
        compressed, size, crc = self._compress_chunk()
        chunk = Chunk(
            message_start_time=self._chunk_start_ns,
            message_end_time=self._chunk_end_ns,
            uncompressed_size=size,
            uncompressed_crc=crc,
            compression=self._compression,
            data=compressed,
        )
        chunk_bytes = _encode(chunk)
        chunk_offset = self._stream.tell()
        index_offset = chunk_offset + len(chunk_bytes)
        offsets: dict[int, int] = {}
        index_bytes = bytearray()
        for channel_id, records in self._message_index.items():
            offsets[channel_id] = index_offset + len(index_bytes)
            index_bytes += _message_index(channel_id, records)
        self._stream.write(chunk_bytes + index_bytes)  # one write: a failure leaves a torn tail only
        self._chunk_index_records += _encode(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_offset,
                chunk_length=len(chunk_bytes),
                message_index_offsets=offsets,
                message_index_length=len(index_bytes),
                compression=self._compression,
                compressed_size=len(compressed),
                uncompressed_size=size,
            )
        )
        self._chunk_count += 1
        counts = self._counts
        for channel_id, n in enumerate(self.open_counts):
            if n:
                counts[channel_id] += n
        self.open_counts = [0] * len(self.open_counts)
        if self._start_ns is None or chunk.message_start_time < self._start_ns:
            self._start_ns = chunk.message_start_time
        self._end_ns = max(self._end_ns, chunk.message_end_time)
        self._chunk = bytearray()
        self._message_index = {}
        self._chunk_messages = 0

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        record = _encode(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._stream.tell(), length=len(record), name=name))
        self._stream.write(record)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        record = _encode(Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data))
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=self._stream.tell(),
                length=len(record),
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._stream.write(record)

    def finish(self) -> None:
        """Close the data section and write the summary, the footer and the closing magic."""
        self.flush()
        self._stream.write(_encode(DataEnd(data_section_crc=0)))
        summary_start = self._stream.tell()
        summary = bytearray()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count,
            message_start_time=self._start_ns or 0,
            message_end_time=self._end_ns,
            channel_message_counts=dict(self._counts),
        )
        groups: list[tuple[Opcode, list]] = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_index_records),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        for opcode, records in groups:
            if records:
                group = records if isinstance(records, bytearray) else _encode(*records)
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary), group_length=len(group)))
                summary += group
        summary_offset_start = summary_start + len(summary)
        summary += _encode(*offsets)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(_FOOTER_PREFIX.pack(Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start), crc)
        footer = _encode(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc))
        self._stream.write(bytes(summary) + footer + MAGIC)
