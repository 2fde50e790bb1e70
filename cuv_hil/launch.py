"""Start, supervise and stop the processes of a run; run one side alone; or all in one process.

``launch_run`` starts the autopilot and the plant as separate processes
(``python -m cuv_hil autopilot|plant CONFIG``) joined by UDP on 127.0.0.1 on a free
port, waits for the plant to finish, stops the autopilot, collects both summaries
(JSON files the children write) and merges their flight-log segments into one MCAP.
Children die with the launcher (``PR_SET_PDEATHSIG``) and are stopped with SIGTERM,
then SIGKILL after a grace period: no process outlives a run.

``run_plant_side`` / ``run_autopilot_side`` are what each child runs (also
``cuv-hil plant`` / ``cuv-hil autopilot`` against real counterparts);
``run_single_process`` steps both sides in turn over a real UDP socket pair in
one process. None of this prints: the CLI does.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

from cuv_hil.clock import MonotonicClock
from cuv_hil.config import dump, with_overrides
from cuv_hil.errors import PeerError
from cuv_hil.autopilot.process import AutopilotProcess
from cuv_hil.plant.bridge import PlantBridge
from cuv_hil.plant.timing import frozen_heap
from cuv_hil.system import RunConfig, build_autopilot, build_plant, close_all

StopFlag = Callable[[], bool]
Progress = Callable[[str], None]
_PR_SET_PDEATHSIG = 1
_POLL_S = 0.05
_INTERRUPTED = 130  # the CLI's exit code after Ctrl-C
_GRACE_S = 5.0  # after SIGTERM, a child gets this long to write its summary before SIGKILL
# A real-time run's flight log is written in ~0.2 s chunks: flushing a 1 s chunk (pack, zstd,
# message indexes: 4-7 ms of CPU in the tick that crossed the second) ran over the 4 ms
# tick, a missed deadline every second (tools/soak_stalls.py); a fifth of it fits a tick's slack.
# 196 ms = 49 ticks at 250 Hz, not 50: the sensors refill their noise blocks every
# plant.noise.DRAWS_PER_BLOCK x (1, 5, 25) ticks at 250 / 50 / 10 Hz, all of them in one tick
# (with 1024-draw blocks, every 102.4 s: 1.0-1.3 ms of CPU, and a 50-tick flush fell on each:
# the soaks' misses at 102.4, 204.8, 307.2 s). The blocks are smaller now (~45 us a refill), and
# 49 shares no factor with 2 or 5, so a flush still seldom meets a refill.
_REALTIME_FLUSH_NS = 196_000_000


# ---------------------------------------------------------------- one side alone


class FollowClock:
    """A clock that reads whatever time source it is pointed at (0 before that).

    The recorder needs a clock before the loop that owns simulated time exists.
    """

    def __init__(self) -> None:
        self._source: Callable[[], int] | None = None

    @property
    def source(self) -> Callable[[], int] | None:
        return self._source

    @source.setter
    def source(self, source: Callable[[], int] | None) -> None:
        self._source = source
        # the recorder reads the time several times a tick: ``now_ns`` becomes the source itself
        # (one call, not a method calling it); a ``now_ns`` bound before this still reads the source
        if source is None:
            self.__dict__.pop("now_ns", None)
        else:
            self.now_ns = source

    def now_ns(self) -> int:
        return self._source() if self._source is not None else 0


def open_recorder(path: str | None, config: RunConfig, segment: str, clock: FollowClock, *, finalize: bool = True):
    """``finalize=False``: the segment is left compact at the close (not expanded; see ``Recorder``)."""
    if path is None:
        return None
    from cuv_hil.log.recorder import Recorder, run_metadata

    options = config.log.recorder_options(config.timing)
    if config.timing == "realtime":
        options["flush_period_ns"] = min(options["flush_period_ns"], _REALTIME_FLUSH_NS)
    return Recorder(
        path,
        metadata=run_metadata(config=config, seed=config.seed, argv=sys.argv, segment=segment),
        clock=clock,
        overwrite=True,
        finalize=finalize,
        **options,
    )


def run_plant_side(
    config: RunConfig,
    *,
    should_stop: StopFlag,
    log_path: str | None = None,
    progress: Callable[[int], None] | None = None,
    finalize_log: bool = True,
) -> dict:
    """Build the plant from ``config`` and run it (lockstep or real time); the summary.
    ``finalize_log=False``: the segment stays compact at the close (the launcher's merge expands it)."""
    clock = FollowClock()
    recorder = open_recorder(log_path, config, "plant", clock)
    if recorder is not None:
        recorder.finalize = finalize_log
    bridge, closers = build_plant(config, recorder=recorder)
    clock.source = lambda: bridge.t_ns
    try:
        if config.timing == "lockstep":
            summary = bridge.run_lockstep(config.duration_ns, should_stop, progress=progress)
        else:
            summary = bridge.run_realtime(
                config.duration_ns, MonotonicClock(config.speed), should_stop, progress=progress
            )
        summary["stopped"] = bridge.t_ns < config.duration_ns
    except PeerError as exc:
        summary = bridge.summary()
        summary["error"] = str(exc)
    finally:
        close_all(closers)
    return _close_recorder(recorder, "/plant/summary", bridge.t_ns, summary)


def run_autopilot_side(
    config: RunConfig, *, should_stop: StopFlag, log_path: str | None = None, finalize_log: bool = True
) -> dict:
    clock = FollowClock()
    recorder = open_recorder(log_path, config, "autopilot", clock)
    if recorder is not None:
        recorder.finalize = finalize_log
    process, closers = build_autopilot(config, recorder=recorder)
    clock.source = lambda: process.t_ns
    try:
        # A full GC of the start-up heap (EKF, scipy, pydantic models, pymavlink's dialect:
        # ~110 000 objects) takes 80-105 ms of CPU: 20-25 ticks at 250 Hz without an answer.
        with frozen_heap():
            summary = process.run(should_stop)
    except PeerError as exc:
        summary = process.summary()
        summary["error"] = str(exc)
    finally:
        close_all(closers)
    return _close_recorder(recorder, "/autopilot/summary", process.t_ns, summary)


def _close_recorder(recorder, topic: str, t_ns: int, summary: dict) -> dict:
    """The run's summary as the segment's last message; the recorder's own stats in the summary."""
    if recorder is None:
        return summary
    recorder.write(topic, t_ns, summary)
    stats = recorder.close()
    summary["log"] = {"written": sum(stats.written.values()), "dropped": sum(stats.dropped.values()), "error": stats.error}
    return summary


class Observer(Protocol):
    """Watches a single-process run (the paper's experiments): once before it, then every tick."""

    def start(self, bridge: PlantBridge, process: AutopilotProcess) -> None: ...
    def tick(self, bridge: PlantBridge, process: AutopilotProcess) -> None: ...  # after the autopilot answered


def run_single_process(
    config: RunConfig, *, should_stop: StopFlag, log_path: str | None = None, observer: Observer | None = None
) -> dict:
    """Both sides in this process over a real UDP socket pair, stepped in turn (lockstep only)."""
    config = with_free_port(config)
    clock = FollowClock()
    recorder = open_recorder(log_path, config, "single-process", clock)
    process, ap_closers = build_autopilot(config, recorder=recorder)
    bridge, plant_closers = build_plant(config, recorder=recorder)
    clock.source = lambda: bridge.t_ns
    timeout_s = config.bridge.peer_timeout_s
    if observer is None:
        peer_step = lambda: process.serve_once(timeout_s)  # noqa: E731
    else:
        observer.start(bridge, process)

        def peer_step() -> None:
            process.serve_once(timeout_s)
            observer.tick(bridge, process)

    try:
        try:
            plant = bridge.run_lockstep(config.duration_ns, should_stop, peer_step=peer_step)
        except PeerError as exc:
            plant = bridge.summary()
            plant["error"] = str(exc)
        plant["stopped"] = bridge.t_ns < config.duration_ns
        autopilot = process.summary()
        if recorder is not None:  # each side's summary, as a two-process run's segments end
            recorder.write("/plant/summary", bridge.t_ns, plant)
            recorder.write("/autopilot/summary", process.t_ns, autopilot)
    finally:
        close_all(plant_closers + ap_closers)
        if recorder is not None:
            recorder.close()
    return _combine(plant, autopilot, {"plant": 0, "autopilot": 0}, log_path, [], [])


# ------------------------------------------------------------- two processes


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def with_free_port(config: RunConfig) -> RunConfig:
    port = free_udp_port()
    return with_overrides(
        config,
        {"bridge.link": f"udpout:127.0.0.1:{port}", "autopilot.link": f"udpin:127.0.0.1:{port}"},
    )


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the SIGTERM on stop still applies
        pass


@dataclass
class Child:
    name: str
    argv: list[str]
    summary_path: Path
    proc: subprocess.Popen | None = None
    returncode: int | None = None
    terminated: bool = False  # the launcher stopped it (SIGTERM/SIGKILL)

    def start(self) -> None:
        self.proc = subprocess.Popen(
            self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, preexec_fn=_die_with_parent
        )

    def poll(self) -> int | None:
        if self.returncode is None and self.proc is not None:
            self.returncode = self.proc.poll()
        return self.returncode

    def stop(self, grace_s: float) -> int | None:
        """SIGTERM, wait ``grace_s``, then SIGKILL; the exit code."""
        if self.proc is None or self.poll() is not None:
            return self.returncode
        self.proc.send_signal(signal.SIGTERM)
        self.terminated = True
        try:
            self.returncode = self.proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.returncode = self.proc.wait()
        return self.returncode

    @property
    def failed(self) -> bool:
        """Exited non-zero, except when stopped: by the launcher's SIGTERM before the child set its
        handler, or by the user's Ctrl-C reaching it first (the CLI's exit code 130)."""
        if self.returncode in (0, None, _INTERRUPTED):
            return False
        if self.terminated and self.returncode == -signal.SIGKILL and self.summary_path.exists():
            return False  # it stopped and reported; only its interpreter's teardown outlasted the grace (seconds on a busy host)
        return not (self.terminated and self.returncode == -signal.SIGTERM)

    def summary(self) -> dict:
        try:
            return json.loads(self.summary_path.read_text())
        except (OSError, ValueError):
            if not self.failed:
                return {"stopped": True, "note": f"{self.name} was stopped before it wrote a summary"}
            return {"error": f"{self.name} wrote no summary (exit code {self.returncode})"}


def launch_run(
    config: RunConfig,
    *,
    should_stop: StopFlag,
    log_path: str | None = None,
    progress: Progress | None = None,
) -> dict:
    """The run in two processes; its combined summary (``ok`` false when a part failed)."""
    config = with_free_port(config)
    workdir = Path(tempfile.mkdtemp(prefix="cuv-hil-run-"))
    try:
        cfg_path = workdir / "config.yaml"
        cfg_path.write_text(dump(config))
        segments: list[str] = []
        children = []
        for name in ("autopilot", "plant"):
            argv = [sys.executable, "-m", "cuv_hil", name, str(cfg_path), "--summary-json", str(workdir / f"{name}.json")]
            if log_path is not None:
                segment = str(workdir / f"{name}.mcap")
                segments.append(segment)
                argv += ["--log", segment]
            if name == "plant" and progress is not None:
                argv.append("--progress")
            children.append(Child(name, argv, workdir / f"{name}.json"))
        autopilot, plant = children
        try:
            for child in children:
                child.start()
            if progress is not None:
                progress(f"started autopilot (pid {autopilot.proc.pid}) and plant (pid {plant.proc.pid}) on {config.bridge.link}")
            while not should_stop():
                if plant.poll() is not None or autopilot.poll() is not None:
                    break
                time.sleep(_POLL_S)  # supervision only: the children keep their own time
        finally:
            plant.stop(_GRACE_S)  # ends by itself when done; SIGTERM only if we stop early
            autopilot.stop(_GRACE_S)
        codes = {c.name: c.returncode for c in children}
        failed = [c.name for c in children if c.failed]
        return _combine(plant.summary(), autopilot.summary(), codes, log_path, segments, failed)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def _combine(
    plant: dict, autopilot: dict, codes: dict, log_path: str | None, segments: list[str], failed: list[str]
) -> dict:
    out = {"plant": plant, "autopilot": autopilot, "exit_codes": codes}
    if log_path is not None and segments:
        out["log"] = _merge_segments(segments, log_path)
    elif log_path is not None:
        out["log"] = {"path": log_path}
    failed = failed + [k for k, s in (("plant", plant), ("autopilot", autopilot)) if "error" in s and k not in failed]
    out["ok"] = not failed
    out["failed"] = failed
    return out


@contextlib.contextmanager
def _interruptible():
    """SIGINT/SIGTERM raise KeyboardInterrupt inside the block (after the handlers already set,
    e.g. the CLI's stop flag, have run): the loop's handlers only set a flag, which the merge
    after the loop never looks at, so a signal during a minutes-long merge was ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def interrupt(signum, frame):
        handler = previous[signum]
        if callable(handler):
            handler(signum, frame)
        raise KeyboardInterrupt

    for sig in previous:
        signal.signal(sig, interrupt)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _merge_segments(segments: list[str], log_path: str) -> dict:
    from cuv_hil.log.merge import merge

    present = [s for s in segments if os.path.exists(s)]
    if not present:
        return {"path": log_path, "error": "no segment was written"}
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    try:
        with _interruptible():
            report = merge(present, log_path, overwrite=True)
    except KeyboardInterrupt:  # Ctrl-C/SIGTERM while merging: the merge removed its output
        keep = Path(f"{log_path}.segments")
        keep.mkdir(parents=True, exist_ok=True)
        kept = [str(shutil.move(s, keep / Path(s).name)) for s in present]  # out of the run's workdir, which goes
        return {"path": str(keep), "error": f"merge interrupted; segments kept: finish the log with "
                f"'cuv-hil log merge {log_path} {' '.join(kept)}'"}
    except Exception as exc:  # keep the segments rather than lose the flight
        keep = Path(f"{log_path}.segments")
        keep.mkdir(parents=True, exist_ok=True)
        for s in present:
            shutil.copy2(s, keep / Path(s).name)
        return {"path": str(keep), "error": f"merge failed ({exc}); segments kept"}
    return {"path": report.out_path, "messages": report.messages, "damaged": report.damaged}
