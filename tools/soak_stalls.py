#!/usr/bin/env python3
"""Where a real-time plant tick's time goes when it misses its deadline (issue #4's stalls).

Runs the autopilot as a child process (``python -m cuv_hil autopilot``, as ``cuv-hil run``
does) and the plant in THIS process, real time at the config's rate, with probes on the
plant's side only:

- every tick: wall time and this thread's CPU time from its start (the clock's wake-up)
  to its end, involuntary context switches and major page faults (getrusage);
- Python's garbage collector (``gc.callbacks``: generation, start, stop);
- every flight-log chunk flush (``SegmentWriter.flush``: start, stop, bytes);
- every module imported after the loop started (``sys.addaudithook``, event ``import``);
- for each late tick also its voluntary context switches (the tick blocked: a write into a
  throttled page cache, a lock), minor page faults and the CPU it woke and ended on (a
  migration), and the hypervisor's steal time (``/proc/stat``) of the seconds around it;
- how old the newest autopilot answer in each tick's input is, in ticks (1: it kept up;
  more: the autopilot stalled, the plant flew on with an older command).

``--pin P,A`` and ``--mlockall`` try two remedies in the run (CPU affinity, locked memory).

A late tick (its work ended more than one tick after its deadline, the run summary's
"missed deadline") starts an *episode*: it and the late ticks after it while the loop
catches up. Each episode's first tick is the stall; the probes that overlap it name the
cause. CPU time about equal to wall time means the stall was this process's own work (GC,
a flush, an import); much less means it was off the CPU (descheduled, throttled, a page
fault on disk).

    chrt -f 10 .venv/bin/python tools/soak_stalls.py --duration 120 [--no-log] [--json]

Diagnosis only: the probes cost a few microseconds per tick. It changes no product code;
the wrapping of ``SegmentWriter.flush`` and of the bridge's ``TickTiming`` is done in
this process for the run.
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cuv_hil.clock import MonotonicClock  # noqa: E402
from cuv_hil.config import dump, with_overrides  # noqa: E402
from cuv_hil.launch import FollowClock, open_recorder, with_free_port  # noqa: E402
from cuv_hil.log import segment_writer  # noqa: E402
from cuv_hil.mavlink import hil  # noqa: E402
from cuv_hil.plant import bridge as bridge_module  # noqa: E402
from cuv_hil.plant.timing import TickTiming  # noqa: E402
from cuv_hil.system import build_plant, close_all, load_run_config  # noqa: E402

_RUSAGE = getattr(resource, "RUSAGE_THREAD", resource.RUSAGE_SELF)
_ANSWERS = (hil.ID_SERVO_OUTPUT_RAW, hil.ID_HIL_ACTUATOR_CONTROLS)


@dataclass
class Probes:
    """Everything noted during the run, in ``time.monotonic_ns`` of this process."""

    ticks: list[tuple[int, ...]] = field(default_factory=list)
    # (sim t_ns, wake mono ns, end mono ns, cpu ns, involuntary switches, major faults, late ns,
    #  minor faults, CPU number at the wake, CPU number at the end, voluntary switches: blocked in the tick)
    steal: list[tuple[int, int]] = field(default_factory=list)  # (mono ns, steal ns summed over CPUs) once a second
    answer_age: dict[int, int] = field(default_factory=dict)  # ticks between a tick and the answer it applied: count
    gc: list[tuple[int, int, int, int]] = field(default_factory=list)  # (generation, start, stop, collected)
    flushes: list[tuple[int, int, int]] = field(default_factory=list)  # (start, stop, bytes)
    imports: list[tuple[int, str]] = field(default_factory=list)
    loop_started: bool = False
    trace_frames: int = 0  # > 0: tracemalloc from the loop's start, a snapshot after warm-up and at the end
    warmup_ns: int = 30_000_000_000
    warm_snapshot: object = None
    worst_work: list[tuple[int, int, int]] = field(default_factory=list)  # (work ns, sim t_ns, cpu ns), top 20
    _gc_start: int = 0


class ProbeClock(MonotonicClock):
    """The real-time clock, noting wall and CPU time when each tick wakes."""

    def __init__(self, speed: float = 1.0) -> None:
        super().__init__(speed)
        self.wake_mono = 0
        self.wake_cpu = 0
        self.wake_usage = resource.getrusage(_RUSAGE)
        self.wake_on = -1

    def sleep_until_ns(self, t_ns: int) -> None:
        super().sleep_until_ns(t_ns)
        self.wake_mono = time.monotonic_ns()
        self.wake_cpu = time.thread_time_ns()
        self.wake_usage = resource.getrusage(_RUSAGE)
        self.wake_on = _cpu()


def _libc_sched_getcpu():
    try:
        return ctypes.CDLL(None, use_errno=True).sched_getcpu
    except (OSError, AttributeError):
        return lambda: -1


_cpu = _libc_sched_getcpu()
_USER_HZ = os.sysconf("SC_CLK_TCK")


def steal_ns() -> int:
    """Time the hypervisor ran something else on this VM's vCPUs (``/proc/stat``, all CPUs)."""
    with open("/proc/stat") as f:
        fields = f.readline().split()
    return int(fields[8]) * 1_000_000_000 // _USER_HZ if len(fields) > 8 else 0


def install(probes: Probes, clock: ProbeClock) -> None:
    def on_gc(phase: str, info: dict) -> None:
        now = time.monotonic_ns()
        if phase == "start":
            probes._gc_start = now
        elif probes.loop_started:
            probes.gc.append((info["generation"], probes._gc_start, now, info.get("collected", 0)))

    gc.callbacks.append(on_gc)

    def on_audit(event: str, args: tuple) -> None:
        if event == "import" and probes.loop_started:
            probes.imports.append((time.monotonic_ns(), str(args[0])))

    sys.addaudithook(on_audit)

    original_flush = segment_writer.SegmentWriter.flush

    def flush(self) -> None:
        size = self.pending_bytes
        start = time.monotonic_ns()
        original_flush(self)
        if probes.loop_started:
            probes.flushes.append((start, time.monotonic_ns(), size))

    segment_writer.SegmentWriter.flush = flush

    class ProbedTiming(TickTiming):
        def record(self, start_ns: int, end_ns: int, deadline_ns: int) -> None:
            super().record(start_ns, end_ns, deadline_ns)
            if not probes.loop_started and probes.trace_frames:
                tracemalloc.start(probes.trace_frames)
            probes.loop_started = True
            if probes.trace_frames and probes.warm_snapshot is None and deadline_ns >= probes.warmup_ns:
                probes.warm_snapshot = tracemalloc.take_snapshot()
            end_mono = time.monotonic_ns()
            cpu = time.thread_time_ns() - clock.wake_cpu
            work = end_mono - clock.wake_mono
            late = end_ns - deadline_ns - self.tick_ns
            if len(probes.worst_work) < 20 or work > probes.worst_work[-1][0]:
                probes.worst_work.append((work, deadline_ns, cpu))
                probes.worst_work.sort(reverse=True)
                del probes.worst_work[20:]
            if late > 0 or start_ns - deadline_ns > 1_000_000:
                usage = resource.getrusage(_RUSAGE)
                probes.ticks.append(
                    (
                        deadline_ns,
                        clock.wake_mono,
                        end_mono,
                        cpu,
                        usage.ru_nivcsw - clock.wake_usage.ru_nivcsw,
                        usage.ru_majflt - clock.wake_usage.ru_majflt,
                        late,
                        usage.ru_minflt - clock.wake_usage.ru_minflt,
                        clock.wake_on,
                        _cpu(),
                        usage.ru_nvcsw - clock.wake_usage.ru_nvcsw,
                    )
                )
            if deadline_ns % 1_000_000_000 < self.tick_ns:
                probes.steal.append((end_mono, steal_ns()))

    bridge_module.TickTiming = ProbedTiming

    original_take_latest = bridge_module.PlantBridge._take_latest

    def take_latest(self, msgs: list, t_ns: int) -> None:
        # the newest answer in this tick's input, against this tick: 1 = the autopilot kept up
        newest = max((m.time_usec for m in msgs if m.get_msgId() in _ANSWERS), default=None)
        if newest is not None and probes.loop_started:
            age = (t_ns // 1000 - newest) * 1000 // self._tick_ns
            probes.answer_age[age] = probes.answer_age.get(age, 0) + 1
        original_take_latest(self, msgs, t_ns)

    bridge_module.PlantBridge._take_latest = take_latest


def episodes(probes: Probes, tick_ns: int) -> list[dict]:
    """Group late ticks that follow each other; describe each group's first tick."""
    out: list[dict] = []
    last_t = None
    for t_ns, wake, end, cpu, nivcsw, majflt, late, minflt, cpu_wake, cpu_end, nvcsw in probes.ticks:
        if last_t is not None and t_ns - last_t <= tick_ns and late > 0 and out:
            out[-1]["late_ticks"] += 1
            last_t = t_ns
            continue
        last_t = t_ns
        # the stall may have started before this tick woke (an oversleep shows as a late wake)
        window = (wake - max(0, late), end)
        gcs = [(g, (b - a) / 1e6) for g, a, b, _ in probes.gc if a < window[1] and b > window[0]]
        flushes = [((b - a) / 1e6, n) for a, b, n in probes.flushes if a < window[1] and b > window[0]]
        imports = [name for at, name in probes.imports if window[0] <= at <= window[1]]
        # the steal of the second around the stall (read once a second: a coarse witness)
        steal = [(b - a) / 1e6 for (ta, a), (tb, b) in zip(probes.steal, probes.steal[1:]) if ta <= window[1] and tb >= window[0]]
        out.append(
            {
                "sim_t_s": round(t_ns / 1e9, 3),
                "late_ms": round(late / 1e6, 3),
                "work_wall_ms": round((end - wake) / 1e6, 3),
                "work_cpu_ms": round(cpu / 1e6, 3),
                "involuntary_switches": nivcsw,
                "voluntary_switches": nvcsw,
                "major_faults": majflt,
                "minor_faults": minflt,
                "cpu_at_wake_end": (cpu_wake, cpu_end),
                "steal_ms_that_second": steal,
                "gc": gcs,
                "flushes": flushes,
                "imports": imports,
                "late_ticks": 1 if late > 0 else 0,
            }
        )
    return out


def run(args: argparse.Namespace) -> dict:
    config = load_run_config(args.config)
    overrides = {"timing": "realtime", "duration_s": float(args.duration)}
    if args.no_gcs:
        overrides["autopilot.gcs"] = None
    config = with_free_port(with_overrides(config, overrides, source="soak_stalls"))
    workdir = Path(tempfile.mkdtemp(prefix="cuv-hil-stalls-"))
    cfg_path = workdir / "config.yaml"
    cfg_path.write_text(dump(config))
    argv = [sys.executable, "-m", "cuv_hil", "autopilot", str(cfg_path), "--summary-json", str(workdir / "autopilot.json")]
    if not args.no_log:
        argv += ["--log", str(workdir / "autopilot.mcap")]
    autopilot = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    if args.pin is not None:  # an experiment: plant and autopilot each on its own core
        plant_cpu, autopilot_cpu = args.pin
        os.sched_setaffinity(0, {plant_cpu})
        os.sched_setaffinity(autopilot.pid, {autopilot_cpu})
    if args.mlockall:  # an experiment: no page of this process is ever reclaimed or faulted in late
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            raise OSError(ctypes.get_errno(), "mlockall")
    probes = Probes()
    clock = ProbeClock(config.speed)
    install(probes, clock)
    follow = FollowClock()
    recorder = None if args.no_log else open_recorder(str(workdir / "plant.mcap"), config, "plant", follow)
    if recorder is not None and args.flush_period_s is not None:  # an experiment: the chunk period of the plant's log
        recorder._flush_period_ns = round(args.flush_period_s * 1e9)
    bridge, closers = build_plant(config, recorder=recorder)
    follow.source = lambda: bridge.t_ns
    probes.trace_frames = args.tracemalloc
    growth = []
    try:
        summary = bridge.run_realtime(config.duration_ns, clock)
        if probes.warm_snapshot is not None:
            end = tracemalloc.take_snapshot()
            stats = end.compare_to(probes.warm_snapshot, "traceback" if args.tracemalloc > 1 else "lineno")
            growth = [(s.size_diff, s.count_diff, "\n      ".join(s.traceback.format()[-2 * args.tracemalloc:])) for s in stats[:15]]
    finally:
        close_all(closers)
        if recorder is not None:
            recorder.close()
        autopilot.send_signal(signal.SIGTERM)
        try:
            autopilot.wait(timeout=10)
        except subprocess.TimeoutExpired:
            autopilot.kill()
            autopilot.wait()
    found = episodes(probes, config.bridge.tick_ns)
    flush_ms = sorted((b - a) / 1e6 for a, b, _ in probes.flushes)
    gc_ms = {g: sorted((b - a) / 1e6 for gg, a, b, _ in probes.gc if gg == g) for g in (0, 1, 2)}
    return {
        "memory_growth_after_30_s": growth,
        "timing": summary["timing"],
        "load_average": os.getloadavg(),
        "episodes": found,
        "flushes": {"count": len(flush_ms), "max_ms": flush_ms[-1] if flush_ms else 0.0,
                    "median_ms": flush_ms[len(flush_ms) // 2] if flush_ms else 0.0},
        "gc": {f"gen{g}": {"count": len(v), "max_ms": v[-1] if v else 0.0} for g, v in gc_ms.items()},
        "imports_in_loop": [name for _, name in probes.imports],
        "answer_age_ticks": dict(sorted(probes.answer_age.items())),
        "steal_ms_total": (probes.steal[-1][1] - probes.steal[0][1]) / 1e6 if len(probes.steal) > 1 else 0.0,
        "worst_work": [{"sim_t_s": round(t / 1e9, 3), "wall_ms": round(w / 1e6, 3), "cpu_ms": round(c / 1e6, 3)}
                       for w, t, c in probes.worst_work],
    }  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("config", nargs="?", help="run config (default configs/default.yaml)")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of real time (default 60)")
    parser.add_argument("--no-log", action="store_true", help="no flight log on either side")
    parser.add_argument("--no-gcs", action="store_true", help="no GCS link on the autopilot")
    parser.add_argument("--flush-period-s", type=float, help="the plant's flight-log chunk period (default: the recorder's)")
    parser.add_argument("--tracemalloc", type=int, default=0, metavar="FRAMES",
                        help="trace allocations (FRAMES deep) and print what grew after 30 s")
    parser.add_argument("--pin", type=lambda v: tuple(int(c) for c in v.split(",")), metavar="PLANT,AUTOPILOT",
                        help="pin the plant and the autopilot to these CPUs (an experiment)")
    parser.add_argument("--mlockall", action="store_true", help="lock the plant's memory (an experiment)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = run(args)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    t = result["timing"]
    print(f"ticks {t['ticks']}, missed {t['missed_deadlines']}, jitter p50/p99/max "
          f"{t['jitter_p50_us']:.1f}/{t['jitter_p99_us']:.1f}/{t['jitter_max_us']:.0f} us, load {result['load_average']}")
    print(f"flushes {result['flushes']}; gc {result['gc']}")
    print(f"imports after the loop started: {result['imports_in_loop']}")
    print(f"answer age (ticks: count): {result['answer_age_ticks']}; steal {result['steal_ms_total']:.1f} ms in all")
    for e in result["episodes"]:
        print(f"  t={e['sim_t_s']:9.3f} s late {e['late_ms']:8.3f} ms, work wall {e['work_wall_ms']:8.3f} cpu "
              f"{e['work_cpu_ms']:8.3f} ms, invol {e['involuntary_switches']}, vol {e['voluntary_switches']}, majflt {e['major_faults']}, "
              f"minflt {e['minor_faults']}, cpu {e['cpu_at_wake_end']}, steal {e['steal_ms_that_second']}, "
              f"late ticks {e['late_ticks']}, gc {e['gc']}, flush {e['flushes']}, imports {e['imports']}")
    print("worst tick work:", result["worst_work"][:8])
    for size, count, where in result["memory_growth_after_30_s"]:
        print(f"  {size / 1024:+9.1f} kB {count:+7d} blocks  {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
