"""Bad flight logs: truncated, corrupted, empty, foreign, killed. Never a crash or a hang;
a clear error, and every readable message still read."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import Writer

from cuv_hil.cli import main
from cuv_hil.log.errors import DamagedLogError, ForeignLogError, LogFormatError
from cuv_hil.log.reader import open_log
from cuv_hil.log.recover import recover
from log_fixtures import official_counts, total, write_flight


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> tuple[Path, bytes, int]:
    path = tmp_path_factory.mktemp("good") / "flight.mcap"
    stats = write_flight(path, seconds=4.0)
    return path, path.read_bytes(), total(stats)


def chunk_offsets(path: Path) -> list[tuple[int, int]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def truth_indices(log) -> list[int]:
    return [m.data["i"] for m in log.messages("/plant/truth", allow_damaged=True)]


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.37, 0.5, 0.63, 0.81, 0.97, 0.999])
def test_truncated_file_reads_a_gap_free_prefix_then_says_where_it_broke(tmp_path, good, fraction):
    _, data, _ = good
    cut = int(len(data) * fraction)
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    log = open_log(path)
    assert log.damage and log.damage[0].offset <= cut
    seen = truth_indices(log)
    assert seen == list(range(len(seen)))
    with pytest.raises(DamagedLogError, match=f"damaged at byte {log.damage[0].offset}"):
        for _ in log.messages():
            pass
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.messages_saved == log.message_count and report.damage_offset == log.damage[0].offset
    assert sum(official_counts(tmp_path / "fixed.mcap").values()) == report.messages_saved
    assert open_log(tmp_path / "fixed.mcap").summary().complete


@pytest.mark.parametrize("cut", [1, 7, 8, 9, 30])
def test_a_file_cut_in_its_first_bytes_is_damaged_not_a_crash(tmp_path, good, cut):
    path = tmp_path / "cut.mcap"
    path.write_bytes(good[1][:cut])
    log = open_log(path)
    assert log.damage and log.message_count == 0
    assert list(log.messages(allow_damaged=True)) == []


def test_a_corrupted_chunk_is_skipped_and_the_chunks_after_it_are_read(tmp_path, good):
    _, data, n_total = good
    offset, length = chunk_offsets(good[0])[1]
    bad = bytearray(data)
    middle = offset + length // 2
    bad[middle : middle + 16] = bytes(16)  # zero 16 bytes of compressed data
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(bad))
    log = open_log(path)
    assert [d.offset for d in log.damage] == [offset]
    assert "chunk" in log.damage[0].reason
    seen = truth_indices(log)
    assert seen[-1] == 999  # the chunks after the bad one were read
    gaps = [b for a, b in zip(seen, seen[1:], strict=False) if b != a + 1]
    assert len(gaps) == 1  # exactly one chunk's run of messages is missing
    assert 0 < n_total - log.message_count < n_total // 2
    with pytest.raises((McapError, ValueError, zstandard.ZstdError)):  # the official reader agrees the file is bad
        with open(path, "rb") as f:
            list(make_reader(f, validate_crcs=True).iter_messages())


def test_a_chunk_with_a_wrong_crc_is_reported(tmp_path, good):
    _, data, _ = good
    offset, _ = chunk_offsets(good[0])[0]
    bad = bytearray(data)
    crc_at = offset + 9 + 8 + 8 + 8  # opcode+length, start time, end time, uncompressed size
    bad[crc_at] ^= 0xFF
    path = tmp_path / "crc.mcap"
    path.write_bytes(bytes(bad))
    log = open_log(path)
    assert log.damage[0].offset == offset and "CRC" in log.damage[0].reason


def test_broken_framing_stops_the_walk_with_a_reason(tmp_path, good):
    _, data, _ = good
    offset, _ = chunk_offsets(good[0])[2]
    for patch, reason in (({offset: 0x00}, "invalid record opcode"), ({offset + 8: 0x7F}, "truncated")):
        bad = bytearray(data)
        for at, value in patch.items():
            bad[at] = value
        path = tmp_path / "framing.mcap"
        path.write_bytes(bytes(bad))
        log = open_log(path)
        assert log.damage[0].offset == offset and reason in log.damage[0].reason
        seen = truth_indices(log)
        assert seen == list(range(len(seen))) and seen


def test_empty_missing_and_non_mcap_files_are_format_errors(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("time,depth\n0,1\n" * 10)
    with pytest.raises(LogFormatError, match="empty"):
        open_log(tmp_path / "empty.mcap")
    with pytest.raises(LogFormatError, match="not an MCAP file"):
        open_log(tmp_path / "text.mcap")
    with pytest.raises(LogFormatError, match="No such file"):
        open_log(tmp_path / "nothing.mcap")
    with pytest.raises(LogFormatError, match="Is a directory"):
        open_log(tmp_path)


def _foreign(path: Path) -> None:
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="someone-else")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        cdr = writer.register_channel("/depth", "cdr", schema)
        js = writer.register_channel("/note", "json", 0)
        for i in range(10):
            writer.add_message(cdr, i, b"\x00\x01\x00\x00" + bytes(8), i)
            writer.add_message(js, i, b'{"text": "hi"}', i)
        writer.finish()


def test_a_foreign_mcap_is_summarised_but_its_cdr_messages_are_refused(tmp_path):
    _foreign(tmp_path / "ros.mcap")
    log = open_log(tmp_path / "ros.mcap")
    summary = log.summary()
    assert {t.topic: t.count for t in summary.topics} == {"/depth": 10, "/note": 10}
    assert any("profile 'ros2'" in r for r in summary.foreign) and any("'cdr'" in r for r in summary.foreign)
    with pytest.raises(ForeignLogError, match="/depth"):
        next(log.messages())
    assert [m.data for m in log.messages("/note")] == [{"text": "hi"}] * 10


def test_cli_info_prints_what_it_can_then_one_error_line(tmp_path, good, capsys):
    _, data, _ = good
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    assert main(["log", "info", str(tmp_path / "cut.mcap")]) == 2
    out, err = capsys.readouterr()
    assert "/plant/truth" in out and "NOT closed" in out
    assert err.count("\n") == 1 and "damaged at byte" in err and "cuv-hil log recover" in err
    assert main(["log", "recover", str(tmp_path / "cut.mcap"), str(tmp_path / "fixed.mcap")]) == 0
    assert "messages saved" in capsys.readouterr().err
    assert main(["log", "info", "--json", str(tmp_path / "fixed.mcap")]) == 0
    assert '"complete": true' in capsys.readouterr().out
    _foreign(tmp_path / "ros.mcap")
    assert main(["log", "info", str(tmp_path / "ros.mcap")]) == 2
    out, err = capsys.readouterr()
    assert "/depth" in out and "not a plain cuv-hil flight log" in err
    (tmp_path / "empty.mcap").write_bytes(b"")
    assert main(["log", "info", str(tmp_path / "empty.mcap")]) == 2
    assert "empty" in capsys.readouterr().err
    assert main(["log", "recover", str(tmp_path / "empty.mcap"), str(tmp_path / "x.mcap")]) == 2


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from cuv_hil.clock import MonotonicClock, SimClock
    from cuv_hil.log.recorder import Recorder
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "sim":  # 10.5 simulated seconds at 100 Hz, then wait to be killed
        clock = SimClock()
        rec = Recorder(path, metadata={}, clock=clock)
        for i in range(1050):
            clock.set(i * 10_000_000)
            rec.write("/plant/truth", i * 10_000_000, {"i": i})
    else:  # real time: write until killed
        clock = MonotonicClock()
        rec = Recorder(path, metadata={}, clock=clock, flush_period_ns=100_000_000)
        i, said = 0, False
        while True:
            rec.write("/plant/truth", clock.now_ns(), {"i": i})
            i += 1
            if i % 100 == 0:
                time.sleep(0.001)
                if not said and rec.stats().chunks_flushed >= 3:
                    print("ready", flush=True)
                    said = True
    print("ready", flush=True)
    time.sleep(60)
    """
)


@pytest.mark.parametrize("mode", ["sim", "real"])
def test_a_sigkilled_writer_leaves_a_segment_that_recovers(tmp_path, mode):
    """GIVEN a process writing a log WHEN it is SIGKILLed THEN at most the last flush period is lost."""
    script = tmp_path / "writer.py"
    script.write_text(_KILLED_WRITER)
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, str(script), mode, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.damage and "without a footer" in report.damage[0].reason
    seen = [m.data["i"] for m in open_log(tmp_path / "fixed.mcap").messages()]
    assert seen == list(range(len(seen)))
    if mode == "sim":  # flushed when the message at 10.00 s was written: i = 0..1000
        assert report.messages_saved == 1001
    else:
        assert report.messages_saved > 0


def test_an_unchunked_mcap_is_read_in_time_order(tmp_path):
    with open(tmp_path / "flat.mcap", "wb") as f:
        writer = Writer(f, use_chunking=False)
        writer.start(profile="cuv-hil", library="test")
        channel = writer.register_channel("/a", "json", 0)
        for t in (30, 10, 20):
            writer.add_message(channel, t, b'{"t": %d}' % t, t)
        writer.finish()
    log = open_log(tmp_path / "flat.mcap")
    assert not log.damage and not log.summary().foreign
    assert [m.data["t"] for m in log.messages()] == [10, 20, 30]
