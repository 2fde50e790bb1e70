"""One sequential pass over an MCAP file that survives damage: the index every reader uses.

The pass walks the records from the start (it does not trust the summary section, which a
killed process never wrote), checks every chunk (decompression and CRC) and attachment
(CRC), and notes where damage begins. Damage that keeps the record framing intact (a bad
chunk, a bad attachment) is skipped and the walk goes on; damage to the framing itself
(a truncated file, an impossible length or opcode) ends it. Every step moves forward by at
least one record header and no length beyond the end of the file is believed, so the
walk always ends.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Metadata, Schema, Statistics

from cuv_hil.log.errors import LogFormatError

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
RECORD_HEADER_BYTES = _RECORD_HEADER.size  # opcode and length before each record's body
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_BYTES = _MESSAGE_HEADER.size
_MESSAGE_START = struct.Struct("<BQH4xQ")  # a record header, then a message's channel id and log time (sequence skipped)
_CHANNEL_ID = struct.Struct("<H")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size and CRC, compression's length
_INDEX_HEAD = struct.Struct("<HI")  # message index: channel id, entries' byte length
_VALID_OPCODES = frozenset(int(op) for op in Opcode)
_MAX_RECORD_BYTES = 1 << 32

Progress = Callable[[int, int], None]  # (done, total) in bytes or messages


@dataclass(frozen=True)
class Damage:
    offset: int  # byte of the file where the damaged record starts
    reason: str


@dataclass
class ChannelStats:
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    def add(self, log_time: int) -> None:
        if self.count == 0 or log_time < self.first_ns:
            self.first_ns = log_time
        self.last_ns = max(self.last_ns, log_time)
        self.count += 1


@dataclass(frozen=True)
class Block:
    """A chunk (or one message written outside chunks) that passed its checks."""

    offset: int  # of the record body
    length: int
    start_ns: int
    end_ns: int
    channel_ids: frozenset[int]
    is_chunk: bool
    checked: bool = True  # False: indexed from its message indexes, decompressed and checked when read


class RawMessage(NamedTuple):  # a tuple: built per message read, ~4x cheaper than a frozen dataclass
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class Index:
    path: Path
    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    blocks: list[Block] = field(default_factory=list)
    channel_stats: dict[int, ChannelStats] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)
    complete: bool = False  # footer and closing magic found
    statistics: tuple[int, dict[int, int]] | None = None  # the summary's message count and per-channel counts

    @property
    def message_count(self) -> int:
        return sum(s.count for s in self.channel_stats.values())


def _read_body(stream: io.BufferedReader, length: int) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(stream.read(length)))


def scan(path: str | os.PathLike, progress: Progress | None = None, *, check_chunks: bool = True) -> Index:
    """Index ``path``; raise :class:`LogFormatError` only if it is not MCAP at all.

    ``check_chunks=False``: index a finished log's chunks from their message indexes (see the
    module's docstring); a chunk's damage is then found when a reader reads it."""
    if not check_chunks:
        index = _scan(Path(path), progress, lazy=True)
        if _proven(index):
            return index
    return _scan(Path(path), progress, lazy=False)


def _proven(index: Index) -> bool:
    """Whether a lazily indexed file's message indexes listed every message (its statistics agree)."""
    if not any(not b.checked for b in index.blocks):
        return True  # nothing was taken on trust
    if not index.complete or index.damage or index.statistics is None:
        return False
    total, per_channel = index.statistics
    counts = {cid: s.count for cid, s in index.channel_stats.items()}
    return total == index.message_count and {c: n for c, n in per_channel.items() if n} == counts


def _scan(path: Path, progress: Progress | None, *, lazy: bool) -> Index:
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise LogFormatError(f"cannot open flight log {path}: {exc.strerror or exc}") from exc
    with f:
        try:
            size = os.fstat(f.fileno()).st_size
            magic = f.read(len(MAGIC))
        except OSError as exc:
            raise LogFormatError(f"cannot read flight log {path}: {exc.strerror or exc}") from exc
        if size == 0:
            raise LogFormatError(f"{path} is empty (0 bytes), not an MCAP flight log")
        if magic != MAGIC[: len(magic)] or (len(magic) < len(MAGIC) and size >= len(MAGIC)):
            raise LogFormatError(f"{path} is not an MCAP file (it does not start with the MCAP magic bytes)")
        index = Index(path=path, size=size)
        if len(magic) < len(MAGIC):
            index.damage.append(Damage(0, f"file ends inside the MCAP magic ({size} bytes)"))
            return index
        _walk(f, index, progress, _Lazy() if lazy else None)
    return index


class _Lazy:
    """The chunk just walked past (not decompressed) and the message indexes that follow it."""

    def __init__(self) -> None:
        self.chunk: tuple[int, int] | None = None  # (body offset, length)
        self.channels: dict[int, tuple[int, int, int]] = {}  # channel -> (count, first, last time)

    def open(self, body_at: int, length: int) -> None:
        self.chunk = (body_at, length)
        self.channels = {}

    def add_index(self, body: bytes) -> None:
        channel_id, n_bytes = _INDEX_HEAD.unpack_from(body)
        if n_bytes % 16 or n_bytes > len(body) - _INDEX_HEAD.size:
            raise ValueError(f"message index of channel {channel_id} claims {n_bytes} bytes of entries")
        if n_bytes == 0:
            return
        times = struct.unpack_from(f"<{n_bytes // 8}Q", body, _INDEX_HEAD.size)[::2]  # (log time, offset) pairs
        count, first, last = self.channels.get(channel_id, (0, 1 << 64, 0))
        self.channels[channel_id] = (count + len(times), min(first, min(times)), max(last, max(times)))

    def close(self, f: io.BufferedReader, index: Index, *, trust: bool = True) -> None:
        """Index the chunk: from its message indexes, or (it had none, or ``trust`` is off: the
        walk ended among them) by reading it."""
        if self.chunk is None:
            return
        body_at, length = self.chunk
        self.chunk = None
        if not self.channels or not trust:
            back = f.tell()
            f.seek(body_at)
            try:
                _index_chunk(index, Chunk.read(_read_body(f, length)), body_at, length)
            except (McapError, ValueError, OverflowError, struct.error, zstandard.ZstdError) as exc:
                index.damage.append(Damage(body_at - _RECORD_HEADER.size, f"bad chunk record: {exc}"))
            f.seek(back)
            return
        for channel_id, (count, first, last) in self.channels.items():
            stats = index.channel_stats.get(channel_id)
            if stats is None:
                stats = index.channel_stats[channel_id] = ChannelStats()
            if stats.count == 0 or first < stats.first_ns:
                stats.first_ns = first
            stats.last_ns = max(stats.last_ns, last)
            stats.count += count
        index.blocks.append(
            Block(
                body_at,
                length,
                min(c[1] for c in self.channels.values()),
                max(c[2] for c in self.channels.values()),
                frozenset(self.channels),
                is_chunk=True,
                checked=False,
            )
        )


def _walk(f: io.BufferedReader, index: Index, progress: Progress | None, lazy: _Lazy | None = None) -> None:
    _walk_records(f, index, progress, lazy)
    if lazy is not None:
        lazy.close(f, index, trust=False)  # the walk broke off after a chunk: its indexes may be cut


def _walk_records(f: io.BufferedReader, index: Index, progress: Progress | None, lazy: _Lazy | None) -> None:
    pos = len(MAGIC)
    size = index.size
    next_report = 0
    while True:
        if progress is not None and pos >= next_report:
            progress(pos, size)
            next_report = pos + (1 << 22)
        head = f.read(_RECORD_HEADER.size)
        if len(head) < _RECORD_HEADER.size:
            reason = "file ends without a footer (truncated: the writer never closed it)"
            index.damage.append(Damage(pos, reason if not head else f"truncated record header ({len(head)} bytes)"))
            return
        opcode, length = _RECORD_HEADER.unpack(head)
        body_at = pos + _RECORD_HEADER.size
        if opcode not in _VALID_OPCODES and opcode < 0x80:
            index.damage.append(Damage(pos, f"invalid record opcode 0x{opcode:02x} (corrupted framing)"))
            return
        if length > size - body_at or length > _MAX_RECORD_BYTES:
            index.damage.append(Damage(pos, f"record claims {length} bytes, {size - body_at} left (truncated)"))
            return
        if lazy is not None and opcode != Opcode.MESSAGE_INDEX:
            lazy.close(f, index)  # the records after a chunk that index it have all been seen
        try:
            ended = _record(f, index, opcode, length, body_at, lazy)
        except (McapError, ValueError, OverflowError, struct.error, zstandard.ZstdError) as exc:  # OverflowError: a length field past 2**63
            f.seek(body_at + length)  # the framing held: skip this record only
            name = Opcode(opcode).name if opcode in _VALID_OPCODES else f"0x{opcode:02x}"
            index.damage.append(Damage(pos, f"bad {name.lower()} record: {exc}"))
            ended = False
        pos = body_at + length
        if ended:
            if f.read(len(MAGIC) + 1) == MAGIC:
                index.complete = True
            else:
                index.damage.append(Damage(pos, "footer not followed by exactly the closing magic"))
            if progress is not None:
                progress(size, size)
            return


def _record(f: io.BufferedReader, index: Index, opcode: int, length: int, body_at: int, lazy: _Lazy | None) -> bool:
    """Handle one record; True at the footer. Raises on a damaged record."""
    if lazy is not None and opcode == Opcode.CHUNK:
        head = f.read(_CHUNK_HEAD.size)
        if len(head) < _CHUNK_HEAD.size or _CHUNK_HEAD.size + _CHUNK_HEAD.unpack(head)[4] + 8 > length:
            raise ValueError("chunk header runs past its record")
        f.seek(body_at + length)
        lazy.open(body_at, length)
    elif lazy is not None and opcode == Opcode.MESSAGE_INDEX:
        body = f.read(length)
        if lazy.chunk is not None:
            lazy.add_index(body)
    elif lazy is not None and opcode == Opcode.STATISTICS:
        stats = Statistics.read(_read_body(f, length))
        index.statistics = (stats.message_count, dict(stats.channel_message_counts))
    elif opcode == Opcode.CHUNK:
        chunk = Chunk.read(_read_body(f, length))
        _index_chunk(index, chunk, body_at, length)
    elif opcode == Opcode.MESSAGE:
        body = f.read(length)
        channel_id, _, log_time, _ = _MESSAGE_HEADER.unpack_from(body)
        _count(index, channel_id, log_time)
        index.blocks.append(Block(body_at, length, log_time, log_time, frozenset((channel_id,)), is_chunk=False))
    elif opcode == Opcode.HEADER:
        header = Header.read(_read_body(f, length))
        if index.header is None:
            index.header = header
    elif opcode == Opcode.SCHEMA:
        _add_schema(index, Schema.read(_read_body(f, length)))
    elif opcode == Opcode.CHANNEL:
        _add_channel(index, Channel.read(_read_body(f, length)))
    elif opcode == Opcode.ATTACHMENT:
        body = f.read(length)
        (crc,) = struct.unpack_from("<I", body, length - 4)
        if crc not in (0, zlib.crc32(body[:-4])):
            raise ValueError("attachment CRC mismatch")
        index.attachments.append(Attachment.read(ReadDataStream(io.BytesIO(body))))
    elif opcode == Opcode.METADATA:
        index.metadata.append(Metadata.read(_read_body(f, length)))
    elif opcode == Opcode.FOOTER:
        f.seek(body_at + length)
        return True
    else:  # indexes, statistics, summary offsets, data end: rebuilt from what we read
        f.seek(body_at + length)
    return False


def _add_schema(index: Index, schema: Schema) -> None:
    index.schemas.setdefault(schema.id, schema)


def _add_channel(index: Index, channel: Channel) -> None:
    index.channels.setdefault(channel.id, channel)


def _count(index: Index, channel_id: int, log_time: int) -> None:
    stats = index.channel_stats.get(channel_id)
    if stats is None:
        stats = index.channel_stats[channel_id] = ChannelStats()
    stats.add(log_time)


def chunk_records(chunk: Chunk) -> bytes:
    """The checked, uncompressed records of a chunk (raises on bad data or CRC)."""
    if chunk.uncompressed_size > _MAX_RECORD_BYTES:
        raise ValueError(f"chunk claims {chunk.uncompressed_size} uncompressed bytes")
    if chunk.compression == "zstd":
        # a stream decompressor grows with what the data holds: decompress(max_output_size=the
        # header's claim) allocates the claim up front when the frame does not state its size
        data = zstandard.ZstdDecompressor().decompressobj().decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk holds {len(data)} bytes, header says {chunk.uncompressed_size}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _iter_chunk(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, start, end) of each record inside a chunk's uncompressed data."""
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEADER.unpack_from(data, pos)
        start = pos + _RECORD_HEADER.size
        if length > end - start:
            raise ValueError("record runs past the end of its chunk")
        yield opcode, start, start + length
        pos = start + length


def _index_chunk(index: Index, chunk: Chunk, body_at: int, length: int) -> None:
    data = chunk_records(chunk)
    # parse everything before touching the index, so a bad chunk leaves no trace in it
    schemas, channels, times = [], [], []
    for opcode, start, stop in _iter_chunk(data):
        if opcode == Opcode.MESSAGE:
            if stop - start < _MESSAGE_BYTES:  # read_block refuses it too
                raise ValueError(f"message record of {stop - start} bytes")
            channel_id, _, log_time, _ = _MESSAGE_HEADER.unpack_from(data, start)
            times.append((channel_id, log_time))
        elif opcode == Opcode.SCHEMA:
            schemas.append(Schema.read(ReadDataStream(io.BytesIO(data[start:stop]))))
        elif opcode == Opcode.CHANNEL:
            channels.append(Channel.read(ReadDataStream(io.BytesIO(data[start:stop]))))
    for schema in schemas:
        _add_schema(index, schema)
    for channel in channels:
        _add_channel(index, channel)
    for channel_id, log_time in times:
        _count(index, channel_id, log_time)
    if times:
        index.blocks.append(
            Block(
                body_at,
                length,
                min(t for _, t in times),
                max(t for _, t in times),
                frozenset(c for c, _ in times),
                is_chunk=True,
            )
        )


#: what reading a chunk raises when its bytes are bad (read_block checks them again)
BAD_CHUNK_ERRORS = (McapError, ValueError, OverflowError, struct.error, zstandard.ZstdError)


def read_block(f: io.BufferedReader, block: Block, channel_ids: frozenset[int] | set[int] | None = None) -> list[RawMessage]:
    """The messages of one block, in file order (re-checked: the file may have changed; raises
    one of ``BAD_CHUNK_ERRORS``); with ``channel_ids``, only theirs: the others' records are
    stepped over by their channel id, nothing is built for them."""
    f.seek(block.offset)
    body = f.read(block.length)
    if not block.is_chunk:
        return [_message(body, 0, len(body))]
    data = chunk_records(Chunk.read(ReadDataStream(io.BytesIO(body))))
    unpack_head, unpack_message, message_op = _RECORD_HEADER.unpack_from, _MESSAGE_HEADER.unpack_from, Opcode.MESSAGE
    header_size, message_size, end, pos = _RECORD_HEADER.size, _MESSAGE_BYTES, len(data), 0
    out = []
    append = out.append
    while pos < end:
        opcode, length = unpack_head(data, pos)
        start = pos + header_size
        pos = start + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == message_op:
            if length < message_size:
                raise ValueError(f"message record of {length} bytes")
            channel_id, sequence, log_time, publish_time = unpack_message(data, start)
            if channel_ids is None or channel_id in channel_ids:
                append(RawMessage(channel_id, sequence, log_time, publish_time, data[start + message_size : pos]))
    return out


def _message(data: bytes, start: int, stop: int) -> RawMessage:
    channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(data, start)
    return RawMessage(channel_id, sequence, log_time, publish_time, data[start + _MESSAGE_HEADER.size : stop])


def read_block_columns(
    f: io.BufferedReader, block: Block, channel_ids: frozenset[int] | set[int]
) -> tuple[list[int], list[int], list[bytes]]:
    """``read_block`` for a reader that wants only each message's channel, log time and data:
    ``(channel ids, log times, data)`` in file order, no record object built per message (the
    replay reads 750 000 messages of a 10-minute flight; a ``RawMessage`` costs more than its data)."""
    f.seek(block.offset)
    body = f.read(block.length)
    if not block.is_chunk:
        m = _message(body, 0, len(body))
        return ([m.channel_id], [m.log_time], [m.data]) if m.channel_id in channel_ids else ([], [], [])
    data = chunk_records(Chunk.read(ReadDataStream(io.BytesIO(body))))
    unpack_head, unpack_message = _RECORD_HEADER.unpack_from, _MESSAGE_START.unpack_from
    header_size, message_size, message_op, end, pos = _RECORD_HEADER.size, _MESSAGE_BYTES, Opcode.MESSAGE, len(data), 0
    ids: list[int] = []
    times: list[int] = []
    datas: list[bytes] = []
    while pos < end:
        try:  # a record's header and a message's channel and time at once (a record near the end: apart)
            opcode, length, channel_id, log_time = unpack_message(data, pos)
        except struct.error:
            opcode, length = unpack_head(data, pos)
        start = pos + header_size
        pos = start + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == message_op:
            if length < message_size:
                raise ValueError(f"message record of {length} bytes")
            if channel_id in channel_ids:
                ids.append(channel_id)
                times.append(log_time)
                datas.append(data[start + message_size : pos])
    return ids, times, datas
