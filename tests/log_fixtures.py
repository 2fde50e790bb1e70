"""Flights for the log tests: a small, deterministic message mix written by the real Recorder."""

from __future__ import annotations

from pathlib import Path

import orjson
from mcap.reader import make_reader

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
    """Per-topic message counts as the official mcap reader sees them, with CRC validation."""
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _, channel, message in reader.iter_messages():
            orjson.loads(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        assert reader.get_summary().statistics.message_count == sum(counts.values())
    return counts
