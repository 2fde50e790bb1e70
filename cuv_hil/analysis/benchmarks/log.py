"""Flight-log costs: one write(), bytes per flight-minute for the real message mix, merge and read speed."""

from __future__ import annotations

import argparse
import io
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.writer import Writer

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.clock import SimClock
from cuv_hil.log.merge import merge
from cuv_hil.log.packed import flat_values
from cuv_hil.log.reader import open_log
from cuv_hil.log.recorder import Recorder
from cuv_hil.log.segment_writer import SegmentWriter

HELP = "flight log: us per write(), bytes per flight-minute, merge and read throughput, loop overhead, replay speed"

_STEP_NS = 4_000_000  # 250 Hz


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--minutes", type=float, default=1.0, help="simulated flight length for the size figure")
    parser.add_argument("--loop-seconds", type=_positive, default=20.0,
                        help="simulated seconds of each lockstep run for the logging overhead (with and without --log)")
    parser.add_argument("--replay-minutes", type=_positive, default=10.0,
                        help="simulated minutes of the real flight that is logged, then replayed")
    parser.add_argument("--pairs", type=_count, default=5,
                        help="interleaved runs with and without the log, each, for the default "
                             "(two-process) loop's overhead")


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text}: not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 1")
    return value


def _default_loop_wall_s(loop_s: float, log_path: Path | None) -> float:
    """Wall seconds of the loop of ``cuv-hil run --lockstep`` as a user starts it (plant and
    autopilot as two processes, the GCS link on): start-up and the log's merge excluded."""
    args = [sys.executable, "-m", "cuv_hil", "run", "--lockstep", "--duration", f"{loop_s:g}", "--json"]
    args += ["--no-log"] if log_path is None else ["--log", str(log_path)]
    try:
        out = subprocess.run(args, capture_output=True, text=True, timeout=120 + 20 * loop_s)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"benchmark run timed out: {' '.join(args)}") from None
    if out.returncode != 0:
        tail = out.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"benchmark run failed (exit {out.returncode}): {tail[0]}")
    return float(json.loads(out.stdout)["plant"]["wall_time_s"])


def _default_loop_rows(tmp_path: Path, loop_s: float, pairs: int, progress: Progress) -> list[Row]:
    """Logging overhead on the default loop: each process logs after its send, while the other
    computes, so most of the log's work overlaps the peer's; wall time is all that can tell."""
    plain, logged = [], []
    for i in range(pairs):  # interleaved: a busy spell of the shared host hits both alike
        progress(f"default loop (two processes), {loop_s:g} s, pair {i + 1} of {pairs}")
        plain.append(_default_loop_wall_s(loop_s, None))
        logged.append(_default_loop_wall_s(loop_s, tmp_path / f"default{i}.mcap"))
    overhead = statistics.median(logged) / statistics.median(plain) - 1
    per_pair = sorted(100 * (b / a - 1) for a, b in zip(plain, logged))
    ticks = round(loop_s * 250)
    return [
        Row("default loop (two processes), no log", loop_s / statistics.median(plain), "x real time",
            note=f"cuv-hil run --lockstep, GCS link on, median of {pairs}"),
        Row("default loop (two processes), with --log", loop_s / statistics.median(logged), "x real time",
            note=f"median of {pairs}"),
        Row("logging overhead on the default loop", overhead * 100, "%", "<= 10 %", overhead <= 0.10,
            f"medians of {pairs} interleaved pairs, {(statistics.median(logged) - statistics.median(plain)) / ticks * 1e6:.0f} us "
            f"a tick; pairs alone {per_pair[0]:+.0f} .. {per_pair[-1]:+.0f} % (wall time: read with the load)"),
    ]


def _lockstep_wall_s(config, log_path: Path | None) -> float:
    """Wall seconds of a single-process lockstep run's loop (start-up excluded)."""
    return _lockstep_run_s(config, log_path)[0]


def _lockstep_run_s(config, log_path: Path | None) -> tuple[float, float]:
    """Wall seconds of a single-process lockstep run's loop, and of the whole run (start-up,
    loop and, with a log, the recorder's close that expands the segment into the flight log)."""
    from cuv_hil.launch import run_single_process

    t0 = time.perf_counter()
    result = run_single_process(config, should_stop=lambda: False, log_path=None if log_path is None else str(log_path))
    total_s = time.perf_counter() - t0
    if not result["ok"]:
        raise RuntimeError(f"benchmark run failed: {result['failed']}")
    return result["plant"]["wall_time_s"], total_s


def _loop_rows(tmp_path: Path, loop_s: float, replay_min: float, progress: Progress) -> list[Row]:
    """Logging overhead on the real loop, size of a real flight, replay speed of it."""
    from cuv_hil.config import with_overrides
    from cuv_hil.system import load_run_config

    base = load_run_config()
    config = with_overrides(base, {"duration_s": loop_s})
    progress(f"lockstep loop, {loop_s:g} s, with and without the flight log (alternating, 3 of each)")
    plain, logged, after = [], [], []
    for i in range(3):  # interleaved so a busy spell of the shared host hits both alike
        loop_plain, total_plain = _lockstep_run_s(config, None)
        loop_logged, total_logged = _lockstep_run_s(config, tmp_path / f"loop{i}.mcap")
        plain.append(loop_plain)
        logged.append(loop_logged)
        # what the log adds after the loop: the recorder's close, which expands the segment
        after.append(max((total_logged - loop_logged) - (total_plain - loop_plain), 1e-9))
    # medians of the interleaved runs: a best-of-3 ratio takes each side's luckiest moment
    overhead = statistics.median(logged) / statistics.median(plain) - 1
    ticks = round(loop_s * 250)
    finish_s = sorted(after)[1]
    finished = open_log(tmp_path / "loop0.mcap").message_count
    rows = [
        Row("one-process loop, no log", loop_s / min(plain), "x real time", note="--single-process, best of 3"),
        Row("one-process loop, with --log", loop_s / min(logged), "x real time", note="every topic of docs/logging.md"),
        Row("logging overhead on the one-process loop", overhead * 100, "%",
            note="both sides' logging in turn with their steps, nothing overlaps: same config, same run, "
                 "medians of 3 interleaved pairs (wall time: read with the load)"),
        Row("logging cost per tick, one process", (statistics.median(logged) - statistics.median(plain)) / ticks * 1e6, "us",
            note="both sides, medians of 3 each (wall time: read with the load)"),
        Row("finishing the log after the loop", finish_s / (loop_s / 60), "s per flight-minute",
            note=f"close expands the segment: {finished / finish_s:.0f} msg/s out (median of 3)"),
    ]
    progress(f"a real {replay_min:g}-minute flight, logged")
    flight_path = tmp_path / "flight10.mcap"
    _lockstep_wall_s(with_overrides(base, {"duration_s": replay_min * 60}), flight_path)
    size = flight_path.stat().st_size
    rows.append(Row("real flight log per flight-minute", size / replay_min / 1e6, "MB/min",
                    note=f"{open_log(flight_path).message_count / replay_min:.0f} messages/min, both sides, all topics"))
    rows += _replay_rows(flight_path, replay_min, progress)
    return rows


def _replay_rows(flight_path: Path, flight_min: float, progress: Progress, runs: int = 3) -> list[Row]:
    """Replay of a real flight through a fresh autopilot, median of ``runs``.

    The figure is the whole command, ``cuv-hil replay FILE --json`` in a fresh interpreter
    (start-up, imports, reading the log in its child while the loop runs, the comparison);
    its parts are timed apart in this process, the log read first as without the child: the
    index pass, the decoding of the replay's topics, the loop, the comparison. Interleaved per
    run, so a busy spell of the shared host hits whole and parts alike.
    """
    import resource
    import subprocess
    import sys

    from cuv_hil.mission.replay import compare, read_flight, replay_config, run_replay

    progress(f"replaying it ({runs} runs: the whole command, then its parts)")
    command = [sys.executable, "-c", "import sys; from cuv_hil.cli import main; sys.exit(main(sys.argv[1:]))",
               "replay", str(flight_path), "--json"]
    whole, whole_cpu, index, decoding, decoding_cpu, loop, loop_cpu, comparison, verdicts = ([] for _ in range(9))
    sim_s, datagrams = 0.0, 0
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        whole.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its reader child
        whole_cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
        if done.returncode != 0:
            raise RuntimeError(f"cuv-hil replay failed: {done.stderr.strip()}")
        result = json.loads(done.stdout)
        sim_s, datagrams = result["sim_time_s"], result["datagrams"]
        verdicts.append(result["identical"])
        t0 = time.perf_counter()
        log = open_log(flight_path, check_chunks=False)  # as replay opens it: only its chunks are read
        t1, c1 = time.perf_counter(), time.process_time()
        flight = read_flight(log)
        decoding.append(time.perf_counter() - t1)
        decoding_cpu.append(time.process_time() - c1)
        index.append(t1 - t0)
        config = replay_config(flight)
        c0 = time.process_time()
        answers, replayed, wall_s = run_replay(flight, config)
        loop_cpu.append(time.process_time() - c0)
        loop.append(wall_s)
        t3 = time.perf_counter()
        verdicts.append(compare(flight, answers, replayed)["identical"])
        comparison.append(time.perf_counter() - t3)
    med = statistics.median
    speed, loop_speed = sim_s / med(whole), sim_s / med(loop)
    identical = "identical" if all(verdicts) else "DIFFER"
    return [
        # named for the flight asked for: the logged input spans a tick or two less
        Row(f"replay of a {flight_min:g}-minute flight", speed, "x real time", ">= 100 x", speed >= 100,
            f"the whole command, median of {runs}: cuv-hil replay FILE in {med(whole):.1f} s wall, {med(whole_cpu):.1f} s CPU with its "
            f"reader child (x {sim_s / med(whole_cpu):.0f} in CPU); outputs and estimates {identical}"),
        Row("replay: its loop", loop_speed, "x real time",
            note=f"median of {runs}: {datagrams} datagrams in {med(loop):.1f} s ({med(loop) / max(1, datagrams) * 1e6:.0f} us "
            f"each; CPU {sim_s / med(loop_cpu):.0f} x)"),
        Row("replay: reading the log, in-process", med(index) + med(decoding), "s",
            note=f"index pass {med(index):.2f} s + decoding the replay's topics {med(decoding):.2f} s "
            f"({med(decoding_cpu):.2f} s CPU; the command does it in a child during the loop); comparison {med(comparison):.2f} s"),
    ]


def _message_20(rng: np.random.Generator) -> dict:
    """A typical 20-field message: truth-like floats, a few ints, a mode string."""
    values = [float(v) for v in rng.normal(size=16)]
    msg = {f"f{i}_si": v for i, v in enumerate(values)}
    msg.update({"seq": 12345, "armed": True, "mode": "DEPTH_HOLD", "health": 7})
    return msg


def _flight_mix(path: Path, seconds: float, rng: np.random.Generator, segment: str = "plant") -> int:
    """The representative mix: 250 Hz sensors + truth + actuators, 10 Hz statuses x6, 1 Hz heartbeats."""
    clock = SimClock()
    n = 0
    heartbeat = bytes.fromhex("fd09000000010100000000000000000c00000403")  # a MAVLink 2 HEARTBEAT shape
    with Recorder(path, metadata={"segment": segment}, clock=clock) as rec:
        for i in range(int(seconds * 250)):
            t_ns = i * _STEP_NS
            clock.set(t_ns)
            noise = rng.normal(size=32)
            rec.write(f"/{segment}/sensors", t_ns, {
                "accel_mps2": [float(v) for v in noise[0:3]], "gyro_rps": [float(v) for v in noise[3:6]],
                "mag_gauss": [float(v) for v in noise[6:9]], "pressure_pa": 101325.0 + float(noise[9]) * 10,
                "temperature_c": 14.2,
            })
            rec.write(f"/{segment}/truth", t_ns, {
                "eta": [float(v) for v in noise[10:16]], "nu": [float(v) for v in noise[16:22]],
                "thrust_n": [float(v) for v in noise[22:28]],
            })
            rec.write(f"/{segment}/actuators", t_ns, {
                "pwm_us": [int(1500 + 100 * v) for v in noise[26:32]], "duty_pct": [float(v) * 10 for v in noise[26:32]],
            })
            n += 3
            if i % 25 == 0:
                for esc in range(6):
                    rec.write(f"/{segment}/esc/{esc}", t_ns, {
                        "index": esc, "rpm": int(1000 + 100 * noise[esc]), "voltage_v": 16.0 + 0.1 * float(noise[esc]),
                        "current_a": 2.0 + float(noise[esc]), "temperature_k": 300.0, "error_count": 0,
                    })
                n += 6
            if i % 250 == 0:
                rec.write_raw(f"/{segment}/gcs", t_ns, heartbeat, protocol="mavlink", link="gcs", direction="tx")
                n += 1
    return n


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    rng = np.random.default_rng(1)
    rows: list[Row] = []
    minutes = getattr(args, "minutes", 1.0)
    with tempfile.TemporaryDirectory(prefix="cuv-hil-bench-log-") as tmp:
        tmp_path = Path(tmp)

        progress("write() of a 20-field message")
        msg = _message_20(rng)
        clock = SimClock()
        rec = Recorder(tmp_path / "write.mcap", metadata={}, clock=clock)
        t = [0]

        def one_write() -> None:
            t[0] += _STEP_NS
            clock.set(t[0])
            rec.write("/bench/msg", t[0], msg)

        write_ns = time_per_call_ns(one_write)
        raw = bytes(range(40))
        raw_ns = time_per_call_ns(lambda: rec.write_raw("/bench/raw", t[0], raw, protocol="mavlink", link="hil", direction="rx"))
        compact = rec.link_channel("/bench/compact", protocol="mavlink", link="hil", direction="rx", payload="mavlink")
        append_ns = time_per_call_ns(lambda: rec.append(compact, t[0], raw, 1))
        packed_id, layout = rec.packed_channel_like("/bench/packed", msg)
        values = flat_values(msg)
        pack = layout.struct.pack
        packed_ns = time_per_call_ns(lambda: rec.append(packed_id, t[0], pack(*values)))
        rec.close()
        orjson_ns = time_per_call_ns(lambda: orjson.dumps(msg))
        json_ns = time_per_call_ns(lambda: json.dumps(msg))
        encoded = orjson.dumps(msg)
        ours = SegmentWriter(io.BytesIO())
        ours_id = ours.register_channel("/bench", "json", 0)
        theirs = Writer(io.BytesIO(), chunk_size=1 << 40)
        theirs.start()
        theirs_id = theirs.register_channel("/bench", "json", 0)
        ours_ns = time_per_call_ns(lambda: ours.add_message(ours_id, 1, encoded, 1))
        theirs_ns = time_per_call_ns(lambda: theirs.add_message(theirs_id, 1, encoded, 1))
        rows += [
            Row("write() 20-field message", write_ns / 1000, "us", "<= 10 us", write_ns <= 10_000, "incl. amortised 1 s flush"),
            Row("write() rate", 1e9 / write_ns, "msg/s"),
            Row("write_raw() 40-byte datagram", raw_ns / 1000, "us", "<= 10 us", raw_ns <= 10_000,
                note="JSON + base64 at once (the generic API)"),
            Row("append() 40-byte datagram", append_ns / 1000, "us",
                note=f"the link taps' compact path, {raw_ns / append_ns:.1f}x cheaper; expanded after the flight"),
            Row("packed 20-field record: pack + append()", packed_ns / 1000, "us",
                note=f"the telemetry's path (log/packed.py), {write_ns / packed_ns:.1f}x cheaper than write(); JSON after the flight"),
            Row("of which orjson.dumps", orjson_ns / 1000, "us", note="the JSON encoding inside write()"),
            Row("json.dumps instead", json_ns / 1000, "us", note=f"{json_ns / orjson_ns:.1f}x orjson: why orjson"),
            Row("of which SegmentWriter.add_message", ours_ns / 1000, "us", note="in memory; chunk written at flush"),
            Row("mcap Writer.add_message instead", theirs_ns / 1000, "us",
                note=f"{theirs_ns / ours_ns:.1f}x ours: why SegmentWriter"),
        ]

        progress(f"a {minutes:g}-minute flight of the representative mix")
        n_msgs = _flight_mix(tmp_path / "flight.mcap", 60 * minutes, rng)
        size = (tmp_path / "flight.mcap").stat().st_size
        with open(tmp_path / "flight.mcap", "rb") as f:
            raw_bytes = sum(c.uncompressed_size for c in make_reader(f).get_summary().chunk_indexes)
        rows += [
            Row("log size per flight-minute", size / minutes / 1e6, "MB/min", note=f"{n_msgs / minutes:.0f} messages/min, zstd"),
            Row("zstd compression ratio", raw_bytes / size, "x", note="random-noise floats: a worst case"),
        ]

        progress("merge of two segments")
        _flight_mix(tmp_path / "b.mcap", 30 * minutes, rng, segment="autopilot")
        seg_msgs = open_log(tmp_path / "b.mcap").message_count + n_msgs
        t0 = time.perf_counter()
        merge([tmp_path / "flight.mcap", tmp_path / "b.mcap"], tmp_path / "merged.mcap")
        merge_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        log = open_log(tmp_path / "merged.mcap")
        read = sum(1 for _ in log.messages())
        read_s = time.perf_counter() - t0
        rows += [
            Row("merge throughput", seg_msgs / merge_s, "msg/s", note=f"{seg_msgs} messages, two segments"),
            Row("index + decode throughput", read / read_s, "msg/s", note="open_log + messages()"),
        ]
        loop_s = getattr(args, "loop_seconds", 20.0)
        rows += _default_loop_rows(tmp_path, loop_s, getattr(args, "pairs", 5), progress)
        rows += _loop_rows(tmp_path, loop_s, getattr(args, "replay_minutes", 10.0), progress)
    return rows
