"""Reading a few topics of a finished log: its chunks indexed from their message indexes, only
the chunks that hold the topics decompressed (``open_log(check_chunks=False)``), and the
merge's layout that makes that pay (the replay's topics in chunks of their own)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from cuv_hil.cli import main
from cuv_hil.log.errors import DamagedLogError
from cuv_hil.log.merge import OWN_CHUNK_TOPICS, merge
from cuv_hil.log.reader import open_log
from cuv_hil.log.recorder import Recorder
from cuv_hil.clock import SimClock
from log_fixtures import official_counts

STEP_NS = 4_000_000


def _two_segments(tmp_path: Path, seconds: float = 20.0) -> list[Path]:
    """A plant and an autopilot segment holding replay topics and others, 250 Hz, several chunks."""
    paths = []
    for side in ("plant", "autopilot"):
        clock = SimClock()
        path = tmp_path / f"f.{side}.mcap"
        with Recorder(path, metadata={"segment": side}, clock=clock, chunk_size=64 * 1024) as rec:
            for i in range(int(seconds * 250)):
                t_ns = i * STEP_NS
                clock.set(t_ns)
                if side == "plant":
                    rec.write("/plant/truth", t_ns, {"i": i, "eta": [0.1 * i, 0.2, 0.3, 0.0, 0.0, 0.01 * i]})
                    rec.write("/plant/sensors/imu", t_ns, {"i": i, "accel_mps2": [0.0, 0.0, 9.81], "gyro_rps": [0.0] * 3})
                else:
                    rec.write("/autopilot/estimate", t_ns, {"i": i, "north_m": 0.1 * i, "east_m": 0.2, "heading_rad": 0.0})
                    rec.write("/autopilot/navigation", t_ns, {"i": i, "setpoint": [1.0, 2.0, 3.0], "mode": "AUTO"})
                    rec.write_raw("/autopilot/link/hil", t_ns, bytes([0xFD, 9, 0, 0, i % 256]) * 8,
                                  protocol="mavlink", link="hil", direction="rx")
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def merged(tmp_path_factory) -> Path:
    tmp_path = tmp_path_factory.mktemp("merged")
    out = tmp_path / "f.mcap"
    merge(_two_segments(tmp_path), out)
    return out


def _chunks(path: Path) -> list[tuple[int, int, set[str]]]:
    """(offset, length, topics) of each chunk, as the official reader's summary lists them."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length, {summary.channels[i].topic for i in c.message_index_offsets})
            for c in summary.chunk_indexes]


def _spoil_crc(data: bytearray, chunk_offset: int) -> None:
    """Flip the uncompressed CRC of the chunk record at ``chunk_offset`` (framing intact)."""
    at = chunk_offset + 9 + 24  # opcode, length; start, end, uncompressed size
    data[at : at + 4] = (int.from_bytes(data[at : at + 4], "little") ^ 0xFFFFFFFF).to_bytes(4, "little")


def test_the_merge_keeps_the_replay_topics_in_chunks_of_their_own(merged):
    chunks = _chunks(merged)
    own = [topics for _, _, topics in chunks if topics & OWN_CHUNK_TOPICS]
    assert len(own) >= 2 and len(chunks) > len(own)  # several of each kind
    assert all(topics <= OWN_CHUNK_TOPICS for _, _, topics in chunks if topics & OWN_CHUNK_TOPICS)
    # the official reader (CRC validation) reads it all, in log-time order despite chunks overlapping
    with open(merged, "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f, validate_crcs=True).iter_messages(log_time_order=True)]
    assert times == sorted(times) and len(times) == open_log(merged).message_count
    assert sum(official_counts(merged).values()) == len(times)
    ours = [m.t_ns for m in open_log(merged).messages()]
    assert ours == times


def test_an_index_from_the_message_indexes_equals_the_checked_one(merged):
    eager, lazy = open_log(merged), open_log(merged, check_chunks=False)
    assert lazy.summary() == eager.summary()
    assert [m for m in lazy.messages()] == [m for m in eager.messages()]
    assert lazy.channels == eager.channels and lazy.metadata == eager.metadata


def test_reading_the_replay_topics_never_touches_the_other_chunks(merged, tmp_path):
    # GIVEN every chunk without a replay topic corrupted (bad CRC: framing intact)
    data = bytearray(merged.read_bytes())
    for offset, _, topics in _chunks(merged):
        if not topics & OWN_CHUNK_TOPICS:
            _spoil_crc(data, offset)
    spoiled = tmp_path / "spoiled.mcap"
    spoiled.write_bytes(bytes(data))
    topics = sorted(OWN_CHUNK_TOPICS)
    want = [(m.topic, m.t_ns, m.data) for m in open_log(merged).messages(topics)]
    # WHEN opened for a few topics and those read
    log = open_log(spoiled, check_chunks=False)
    got = [(m.topic, m.t_ns, m.data) for m in log.messages(topics)]
    # THEN every message of them is there and nothing is damaged: the spoiled chunks were never read
    assert got == want and len(want) > 1000 and log.damage == ()
    # AND the checked index finds every spoiled chunk
    assert len(open_log(spoiled).damage) == sum(1 for _, _, t in _chunks(merged) if not t & OWN_CHUNK_TOPICS)


def test_a_bad_chunk_found_when_read_is_skipped_and_reported_at_the_end(merged, tmp_path):
    data = bytearray(merged.read_bytes())
    offset = next(o for o, _, topics in _chunks(merged) if "/plant/truth" in topics)
    _spoil_crc(data, offset)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    log = open_log(bad, check_chunks=False)
    assert log.damage == ()  # not read yet
    seen = []
    with pytest.raises(DamagedLogError, match=f"damaged at byte {offset}.*CRC"):
        for m in log.messages("/plant/truth"):
            seen.append(m.data["i"])
    every = [m.data["i"] for m in open_log(merged).messages("/plant/truth")]
    assert seen and set(seen) < set(every) and seen == sorted(seen)
    assert [m.data["i"] for m in log.messages("/plant/truth", allow_damaged=True)] == seen
    # AND the checked index of the same file says the same
    assert open_log(bad).damage[0].offset == offset


def test_files_that_cannot_prove_their_message_indexes_are_indexed_by_reading_every_chunk(tmp_path, merged):
    # a segment as written in flight: no message indexes
    seg = tmp_path / "seg.mcap"
    with Recorder(seg, metadata={}, clock=SimClock(), finalize=False) as rec:
        for i in range(3000):
            rec.write("/plant/truth", i * STEP_NS, {"i": i})
    assert open_log(seg, check_chunks=False).summary() == open_log(seg).summary()
    # a finished log cut short (no footer, no statistics): the checked walk, damage named
    data = merged.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    lazy, eager = open_log(cut, check_chunks=False), open_log(cut)
    assert lazy.summary() == eager.summary() and lazy.damage and all(b.checked for b in lazy._index.blocks)
    # message indexes that disagree with the statistics (here: one names the wrong channel)
    raw = bytearray(data)
    offset, length, _ = _chunks(merged)[0]
    at = offset + length  # the chunk's first message index record (the length counts the record's head)
    assert raw[at] == 0x07
    channel = int.from_bytes(raw[at + 9 : at + 11], "little")
    raw[at + 9 : at + 11] = (channel % max(open_log(merged).channels) + 1).to_bytes(2, "little")
    odd = tmp_path / "odd.mcap"
    odd.write_bytes(bytes(raw))
    lazy = open_log(odd, check_chunks=False)
    assert lazy.summary() == open_log(odd).summary()
    assert lazy.summary().topics == open_log(merged).summary().topics  # the counts of the chunks' contents
    assert all(b.checked for b in lazy._index.blocks)


def test_cli_info_reads_the_merged_layout(merged, capsys):
    assert main(["log", "info", str(merged)]) == 0
    out = capsys.readouterr().out
    assert "/autopilot/link/hil" in out and "/plant/sensors/imu" in out


def test_message_runs_give_what_raw_messages_gives_in_its_order(merged):
    # the merged file's two chunk groups overlap in time: all topics take the time merge, a few the run path
    for topics in (None, ["/plant/truth", "/autopilot/estimate"], "/autopilot/link/hil"):
        runs = [(cid, t, bytes(d)) for ids, times, datas in open_log(merged, check_chunks=False).message_runs(topics)
                for cid, t, d in zip(ids, times, datas)]
        raw = [(m.channel_id, m.log_time, bytes(m.data)) for _, m in open_log(merged).raw_messages(topics)]
        assert runs == raw and len(raw) >= 5000
