"""Merging the segments of a flight written by separate processes: nothing lost, time-ordered."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys

import orjson
import pytest

from cuv_hil.cli import main
from cuv_hil.errors import UserError
from cuv_hil.log.merge import merge, segment_path
from cuv_hil.log.reader import open_log
from log_fixtures import official_counts, write_flight


def _segment_process(path: str, segment: str, offset_ns: int, queue) -> None:
    stats = write_flight(path, seconds=2.0, segment=segment, offset_ns=offset_ns)
    queue.put((segment, stats.written, stats.dropped))


def test_two_processes_write_segments_and_the_merge_holds_every_counted_message(tmp_path):
    """GIVEN two real processes logging WHEN their segments merge THEN the run counters equal the log's counts."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    paths = {"plant": tmp_path / "flight.plant.mcap", "autopilot": tmp_path / "flight.autopilot.mcap"}
    procs = [
        ctx.Process(target=_segment_process, args=(str(path), name, 2_000_000 * i, queue))  # interleaved times
        for i, (name, path) in enumerate(paths.items())
    ]
    for p in procs:
        p.start()
    results = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=30)
        assert p.exitcode == 0
    counters: dict[str, int] = {}
    for _, written, dropped in results:
        assert dropped == {}
        for topic, n in written.items():
            counters[topic] = counters.get(topic, 0) + n

    report = merge(list(paths.values()), tmp_path / "flight.mcap")
    assert not report.damaged and not report.conflicts
    assert report.per_topic == counters
    assert official_counts(tmp_path / "flight.mcap") == counters  # the shared Foxglove transform counts twice

    log = open_log(tmp_path / "flight.mcap")
    times = [m.t_ns for m in log.messages()]
    assert times == sorted(times)
    truth_topics = [m.topic for m in log.messages(["/plant/truth", "/autopilot/truth"])]
    assert truth_topics[:4] == ["/plant/truth", "/autopilot/truth"] * 2  # interleaved by time

    # schemas equal across segments are stored once; both metadata records and the merge note are kept
    schema_names = [log.schema_of(c)[0] for c in log.channels.values()]
    assert schema_names.count("foxglove.PoseInFrame") == 2  # two channels ...
    ids = {c.schema_id for c in log.channels.values() if log.schema_of(c)[0] == "foxglove.PoseInFrame"}
    assert len(ids) == 1  # ... one schema
    names = [name for name, _ in log.metadata]
    assert names.count("cuv-hil") == 2 and "cuv-hil.merge" in names
    assert sorted(d["segment"] for n, d in log.metadata if n == "cuv-hil") == ["autopilot", "plant"]
    assert [a.name for a in log.attachments] == ["vehicle.yaml"]  # same file attached by both: once


def test_a_damaged_segment_contributes_what_it_can_and_is_reported(tmp_path):
    write_flight(tmp_path / "a.mcap", seconds=2.0, segment="plant")
    write_flight(tmp_path / "b.mcap", seconds=2.0, segment="autopilot")
    data = (tmp_path / "b.mcap").read_bytes()
    (tmp_path / "b.mcap").write_bytes(data[: len(data) // 2])
    readable = open_log(tmp_path / "b.mcap").message_count
    report = merge([tmp_path / "a.mcap", tmp_path / "b.mcap"], tmp_path / "m.mcap")
    assert report.damaged and report.segments[1].damage
    assert report.messages == open_log(tmp_path / "a.mcap").message_count + readable
    assert sum(official_counts(tmp_path / "m.mcap").values()) == report.messages
    note = dict(open_log(tmp_path / "m.mcap").metadata)["cuv-hil.merge"]
    assert str(tmp_path / "b.mcap") in orjson.loads(note["damage"])


def test_merge_refuses_to_overwrite_or_to_write_onto_an_input(tmp_path, capsys):
    write_flight(tmp_path / "a.mcap", seconds=0.2)
    with pytest.raises(UserError, match="is one of the inputs"):
        merge([tmp_path / "a.mcap"], tmp_path / "a.mcap", overwrite=True)
    assert main(["log", "merge", str(tmp_path / "m.mcap"), str(tmp_path / "a.mcap")]) == 0
    assert main(["log", "merge", str(tmp_path / "m.mcap"), str(tmp_path / "a.mcap")]) == 2
    assert "File exists" in capsys.readouterr().err
    assert main(["log", "merge", "--force", str(tmp_path / "m.mcap"), str(tmp_path / "a.mcap")]) == 0


def test_segments_are_named_after_the_flight_log():
    assert str(segment_path("runs/a/flight.mcap", "plant")) == "runs/a/flight.plant.mcap"


def test_the_log_package_imports_no_component_package():
    code = (
        "import sys, cuv_hil.log, cuv_hil.log.export, cuv_hil.log.tlog; "
        "bad = [m for m in sys.modules if m.split('.')[:2] in "
        "[['cuv_hil', p] for p in ('plant', 'autopilot', 'esc', 'mission', 'analysis')]]; print(bad)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def test_a_topic_with_two_schemas_across_segments_is_a_reported_conflict(tmp_path):
    from cuv_hil.clock import SimClock
    from cuv_hil.log.recorder import Recorder

    for name, value in (("a", 1.0), ("b", "text")):
        with Recorder(tmp_path / f"{name}.mcap", metadata={}, clock=SimClock()) as rec:
            rec.write("/shared", 0, {"v": value})
    progress = []
    report = merge([tmp_path / "a.mcap", tmp_path / "b.mcap"], tmp_path / "m.mcap", progress=lambda d, t: progress.append((d, t)))
    assert report.conflicts == ("/shared",) and report.messages == 2
    assert progress[-1] == (2, 2)
    assert sorted((m.data["v"] for m in open_log(tmp_path / "m.mcap").messages("/shared")), key=str) == [1.0, "text"]


@pytest.mark.timeout(300)
def test_a_signal_during_the_runs_merge_keeps_the_segments_and_says_how_to_finish(tmp_path):
    """GIVEN a two-process run merging its segments WHEN SIGTERM arrives THEN the merge stops, its
    half-written output is gone, the segments are kept and the command that finishes the log works."""
    import re
    import signal
    import time
    from pathlib import Path

    log = tmp_path / "flight.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cuv_hil", "run", "--duration", "30", "--no-gcs", "--log", str(log), "--json"],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 240
        while not log.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # the merge creates its output first
        assert log.exists(), "the run ended or timed out before its merge began"
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    result = orjson.loads(out)
    assert proc.returncode == 130
    assert not log.exists()
    kept = Path(result["log"]["path"])
    assert sorted(p.name for p in kept.iterdir()) == ["autopilot.mcap", "plant.mcap"]
    command = re.search(r"'cuv-hil (log merge [^']+)'", result["log"]["error"]).group(1).split()
    assert main(command) == 0
    assert open_log(log).summary().complete and open_log(log).message_count > 30 * 250 * 10
