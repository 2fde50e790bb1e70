"""Real-time loop reliability: tick statistics in fixed memory, the frozen start-up heap, a
plant process that does not import the autopilot's estimator stack, and the soak tool."""

from __future__ import annotations

import gc
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.plant.timing import TickTiming, frozen_heap

ROOT = Path(__file__).resolve().parent.parent
TICK_NS = 4_000_000


def _feed(timing: TickTiming, periods_ns, work_ns) -> None:
    start = 0
    deadline = 0
    timing.record(start, start + work_ns[0], deadline)
    for period, work in zip(periods_ns, work_ns[1:]):
        start += period
        deadline += TICK_NS
        timing.record(start, start + work, deadline)


def test_jitter_percentiles_match_the_exact_ones_to_the_bin():
    # GIVEN periods around 4 ms with a heavy tail (a few stalls up to 90 ms)
    rng = np.random.default_rng(7)
    jitter = np.concatenate([rng.exponential(2_000, 20_000), rng.uniform(1e6, 3e6, 150), [90e6, 12e6]]).astype(np.int64)
    signs = rng.choice([-1, 1], jitter.size)
    periods = TICK_NS + signs * jitter
    timing = TickTiming(TICK_NS)
    _feed(timing, periods.tolist(), [500_000] * (periods.size + 1))
    s = timing.summary()
    exact = np.abs(periods - TICK_NS) / 1e3
    # THEN p50 within 0.1 us (the fine bins), p99 within the coarse bin of 100 us, max exact
    assert s["ticks"] == periods.size + 1
    assert abs(s["jitter_p50_us"] - np.percentile(exact, 50, method="inverted_cdf")) <= 0.1
    assert abs(s["jitter_p99_us"] - np.percentile(exact, 99, method="inverted_cdf")) <= 100
    assert s["jitter_max_us"] == pytest.approx(exact.max())
    assert s["period_mean_us"] == pytest.approx(periods.mean() / 1e3)


def test_missed_deadlines_are_counted_with_their_times_and_memory_stays_fixed():
    timing = TickTiming(TICK_NS)
    size = len(timing._counts)
    # a tick whose work ends more than one tick after its deadline is missed; the rest are not
    work = [500_000] * 1000
    work[100] = 4_500_001  # ends 0.5 ms into the slot after the next
    work[500] = 3_999_999
    _feed(timing, [TICK_NS] * 999, work)
    s = timing.summary()
    assert s["missed_deadlines"] == 1 and s["missed_at_s"] == [pytest.approx(100 * TICK_NS / 1e9)]
    # the histogram is allocated once: feeding more never grows it
    _feed(timing, [TICK_NS + 17] * 50_000, [500_000] * 50_001)
    assert len(timing._counts) == size


def test_frozen_heap_freezes_for_the_loop_and_thaws_after():
    before = gc.get_freeze_count()
    with frozen_heap():
        assert gc.get_freeze_count() > before
    assert gc.get_freeze_count() == 0


def test_the_plant_process_does_not_import_filterpy_or_scipy():
    # GIVEN what `cuv-hil plant` imports to build and run the plant
    code = (
        "import sys\n"
        "from cuv_hil.cli import build_parser\n"
        "build_parser()\n"
        "import cuv_hil.launch\n"
        "from cuv_hil.system import build_plant, close_all, load_run_config\n"
        "bridge, closers = build_plant(load_run_config())\n"
        "close_all(closers)\n"
        "print(sorted(m for m in ('filterpy', 'scipy') if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    # AND the autopilot still gets its EKF
    from cuv_hil.system import build_autopilot, close_all, load_run_config
    from cuv_hil.config import with_overrides

    config = with_overrides(load_run_config(), {"autopilot.gcs": None})
    process, closers = build_autopilot(config)
    try:
        assert type(process.navigator.estimator).__name__ == "EkfEstimator"
    finally:
        close_all(closers)


@pytest.mark.timeout(240)
def test_a_short_soak_checks_every_figure(tmp_path):
    # GIVEN the soak tool run for 15 s (real time; the host's load decides the jitter, not asserted)
    done = subprocess.run(
        [sys.executable, "tools/soak.py", "--minutes", "0.25", "--json", "--sample-s", "1",
         "--param-period-s", "3", "--mission-period-s", "6", "--mission-items", "100",
         "--set", "bridge.startup_timeout_s=120", "--set", "autopilot.startup_timeout_s=120"],  # a busy host starts slowly
        cwd=ROOT, capture_output=True, text=True, timeout=200,
    )  # fmt: skip
    assert done.returncode in (0, 1), done.stderr
    report = json.loads(done.stdout)
    # THEN the run finished and every link counter equals the log's count of that link's messages
    assert report["run_ok"], report["run_errors"]
    assert report["messages"]["exact"], report["messages"]
    assert {r["link"] for r in report["messages"]["links"]} >= {"plant hil sent", "autopilot gcs received"}
    # AND the ground station's operations were done against the real autopilot
    gcs = report["gcs"]
    assert gcs["params"]["done"] >= 2 and gcs["missions"]["done"] >= 1
    assert gcs["params"]["failed"] == gcs["missions"]["failed"] == 0
    assert gcs["manual_control_sent"] > 100
    # AND both processes' memory was sampled, the timing summary came from the run
    assert report["memory"]["plant"]["samples"] > 3 and report["memory"]["autopilot"]["samples"] > 3
    assert report["timing"]["ticks"] > 1000
    # AND the verdict is the targets' (exit code 1 iff one is missed)
    assert (done.returncode == 0) == all(report["targets"].values())


def test_a_real_time_run_writes_its_log_in_49_tick_chunks(tmp_path):
    # GIVEN the recorders a real-time and a lockstep run open, fed one message per 4 ms tick for 1 s
    from cuv_hil.config import with_overrides
    from cuv_hil.launch import FollowClock, open_recorder
    from cuv_hil.system import load_run_config

    flushed, compression = {}, {}
    flush_ticks = []
    for timing in ("realtime", "lockstep"):
        config = with_overrides(load_run_config(), {"timing": timing})
        clock = FollowClock()
        t = [0]
        clock.source = lambda: t[0]
        recorder = open_recorder(str(tmp_path / f"{timing}.mcap"), config, "plant", clock)
        for tick in range(251):
            t[0] = tick * TICK_NS
            before = recorder.stats().chunks_flushed
            recorder.write("/plant/x", t[0], {"v": float(tick)})
            if timing == "realtime" and recorder.stats().chunks_flushed > before:
                flush_ticks.append(tick)
        flushed[timing] = recorder.stats().chunks_flushed
        compression[timing] = _chunk_compressions((tmp_path / f"{timing}.mcap").read_bytes())  # the segment as it flies
        recorder.close()
    # THEN real time flushed a chunk every 49 ticks, ~0.2 s (a 1 s chunk's flush overran a tick;
    # every 50 ticks, it fell on each tick where the sensors refill their noise), lockstep once
    assert flushed["realtime"] == 5 and flush_ticks == [49, 98, 147, 196, 245]
    assert flushed["lockstep"] == 1
    # AND (configs/log.yaml's segment_compression: auto) real time compressed its chunks, lockstep did not
    assert compression == {"realtime": {"zstd"}, "lockstep": {""}}


def _chunk_compressions(data: bytes) -> set[str]:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    found = set()
    try:
        for record in StreamReader(io.BytesIO(data), emit_chunks=True).records:
            if isinstance(record, Chunk):
                found.add(record.compression)
    except Exception:  # the open segment's end: no footer yet
        pass
    return found


def test_the_autopilot_serves_with_its_start_up_heap_frozen():
    # GIVEN the autopilot side as `cuv-hil autopilot` runs it (no plant: it is stopped at once)
    from cuv_hil.config import with_overrides
    from cuv_hil.launch import run_autopilot_side, with_free_port
    from cuv_hil.system import load_run_config

    config = with_free_port(with_overrides(load_run_config(), {"autopilot.gcs": None}))
    seen = []

    def stop() -> bool:  # looked at by the serving loop before its first wait
        seen.append(gc.get_freeze_count())
        return True

    summary = run_autopilot_side(config, should_stop=stop)
    # THEN the loop ran with the objects built at start-up (EKF, models, dialect) out of the
    # collector's walks (a full GC of them takes 80-105 ms), and the heap is thawed after it
    assert "error" not in summary
    assert seen and seen[0] > 50_000
    assert gc.get_freeze_count() == 0
