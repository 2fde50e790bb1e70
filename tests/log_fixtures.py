"""Flights for the log tests: a small, deterministic message mix written by the real Recorder."""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import orjson
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, Footer, MessageIndex
from mcap.stream_reader import StreamReader

from cuv_hil.clock import SimClock
from cuv_hil.log import schemas
from cuv_hil.log.recorder import Recorder, RecorderStats

STEP_NS = 4_000_000  # 250 Hz


def write_flight(path: Path, *, seconds: float = 3.0, segment: str = "plant", offset_ns: int = 0) -> RecorderStats:
    """250 Hz truth, 10 Hz pose and status, 1 Hz heartbeat bytes, one attachment."""
    clock = SimClock(offset_ns)
    metadata = {"seed": 7, "segment": segment, "config": {"rate_hz": 250}, "command_line": ["cuv-hil", "run"]}
    with Recorder(path, metadata=metadata, clock=clock) as rec:
        rec.attach("vehicle.yaml", b"mass_kg: 18.6  # Table 2\n", "application/yaml")
        rec.write("/foxglove/ned_in_enu", offset_ns, schemas.ned_in_enu_transform(offset_ns), schema_name=schemas.FRAME_TRANSFORM)
        for i in range(int(seconds * 250)):
            t_ns = offset_ns + i * STEP_NS
            clock.set(t_ns)
            rec.write(f"/{segment}/truth", t_ns, {"i": i, "depth_m": 0.01 * i, "q": [1.0, 0.0, 0.0, 0.0], "armed": True})
            if i % 25 == 0:
                rec.write(
                    f"/{segment}/pose", t_ns, schemas.pose_in_frame(t_ns, "ned", (0.0, 0.0, 0.01 * i), (1, 0, 0, 0)),
                    schema_name=schemas.POSE_IN_FRAME,
                )
                rec.write(f"/{segment}/status", t_ns, {"mode": "HOLD", "i": i})
            if i % 250 == 0:
                rec.write_raw(f"/{segment}/link", t_ns, bytes([0xFD, 9, 0, 0, i % 256]), protocol="mavlink", link="hil", direction="tx")
        return rec.close()


def total(stats: RecorderStats) -> int:
    return sum(stats.written.values())


def official_counts(path) -> dict[str, int]:
    """Per-topic message counts as the official mcap reader sees them, with CRC validation,
    after checking the summary, the indexes and the footer CRC against the data."""
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _, channel, message in reader.iter_messages():
            orjson.loads(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        summary = reader.get_summary()
        stats = summary.statistics
        assert stats.message_count == sum(counts.values())
        assert {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items() if n} == counts
        assert sum(1 for _ in reader.iter_attachments()) == stats.attachment_count
        assert sum(1 for _ in reader.iter_metadata()) == stats.metadata_count
        f.seek(0)
        records = list(StreamReader(f, validate_crcs=True).records)
        assert isinstance(records[-1], Footer)
        data = Path(path).read_bytes()
        footer = records[-1]
        crc = zlib.crc32(data[footer.summary_start : len(data) - 8 - 4])  # summary + footer up to its CRC
        assert footer.summary_crc == crc
        for chunk_index in summary.chunk_indexes:  # every message index entry points at its message
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[chunk_index.chunk_start_offset + 9 :])))
            body = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            for channel_id, offset in chunk_index.message_index_offsets.items():
                index = next(StreamReader(io.BytesIO(data[offset:]), skip_magic=True).records)
                assert isinstance(index, MessageIndex) and index.channel_id == channel_id
                for log_time, at in index.records:
                    opcode, _, ch, _, t = struct.unpack_from("<BQHIQ", body, at)
                    assert (opcode, ch, t) == (Opcode.MESSAGE, channel_id, log_time)
    return counts
