"""A part of `cuv-hil run` killed with SIGKILL mid-flight: the other stops cleanly, the run
exits non-zero naming the dead part, and the flight log up to the kill is recoverable."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cuv_hil.log.reader import open_log

ROOT = Path(__file__).resolve().parent.parent
FLUSH_PERIOD_S = 1.0  # log.flush_period_s default: what a killed process may lose, in simulated time
TICK_S = 0.004


def _children(pid: int) -> dict[str, tuple[int, str]]:
    """The launcher's children by part name: (pid, flight-log segment path)."""
    try:
        pids = [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return {}
    out = {}
    for child in pids:
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().decode().split("\0")
        except OSError:
            continue
        if "cuv_hil" in argv and "--log" in argv:
            out[argv[argv.index("cuv_hil") + 1]] = (child, argv[argv.index("--log") + 1])
    return out


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


@pytest.mark.parametrize("victim", ["plant", "autopilot"])
def test_a_part_killed_mid_run_is_named_and_the_log_up_to_the_kill_is_recoverable(victim, tmp_path):
    # GIVEN a lockstep run with a flight log, long enough not to end by itself
    log = tmp_path / "flight.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cuv_hil", "run", "--duration", "600", "--log", str(log), "--json"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 180
        kids: dict = {}
        while time.monotonic() < deadline:
            kids = _children(proc.pid)
            segments = [seg for _, seg in kids.values()]
            # both sides flying: each segment holds flushed chunks (the header alone is < 2 kB)
            if len(kids) == 2 and all(os.path.exists(s) and os.path.getsize(s) > 50_000 for s in segments):
                break
            time.sleep(0.1)
        assert len(kids) == 2, f"the run did not get going: {kids}"
        # WHEN one part is killed without a chance to clean up
        os.kill(kids[victim][0], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # THEN the run fails, naming the dead part and only it; the survivor was stopped and reported
    assert proc.returncode == 1, err
    result = json.loads(out)
    survivor = "autopilot" if victim == "plant" else "plant"
    assert result["failed"] == [victim], result
    assert result["exit_codes"][victim] == -signal.SIGKILL
    assert "error" in result[victim] and "error" not in result[survivor], result
    assert all(_gone(pid) for pid, _ in kids.values()), "a child outlived the run"
    # AND the merged log, recovered, holds the dead part's messages up to about the kill
    assert result["log"]["path"] == str(log) and result["log"]["damaged"]
    clean = tmp_path / "recovered.mcap"
    done = subprocess.run([sys.executable, "-m", "cuv_hil", "log", "recover", str(log), str(clean)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    recovered = open_log(clean)
    assert not recovered.damage
    last_ns = {part: max((m.log_time for ch, m in recovered.raw_messages() if ch.topic.startswith(f"/{part}/")), default=0)
               for part in ("plant", "autopilot")}  # fmt: skip
    kill_s = result[survivor]["sim_time_s"]  # lockstep: the survivor stood still from the kill on
    assert kill_s > FLUSH_PERIOD_S
    assert kill_s - FLUSH_PERIOD_S - 2 * TICK_S <= last_ns[victim] / 1e9 <= kill_s + TICK_S
    assert last_ns[survivor] / 1e9 == pytest.approx(kill_s, abs=TICK_S)
