"""`cuv-hil run`: two processes over UDP, deterministic lockstep, real time with jitter, clean stop, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def cli(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cuv_hil", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
    )


def run_json(*args: str) -> dict:
    done = cli("run", "--json", *args)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_lockstep_in_two_processes_is_deterministic_and_matches_single_process():
    # GIVEN the same seed and config, run twice as two processes and once in one process
    a = run_json("--duration", "4", "--seed", "3", "--no-log")
    b = run_json("--duration", "4", "--seed", "3", "--no-log")
    single = run_json("--duration", "4", "--seed", "3", "--no-log", "--single-process")
    # THEN the truth trajectories are bit-identical, whatever the process layout
    assert a["ok"] and a["plant"]["ticks"] == 1000 and a["plant"]["actuators"]["answered"] >= 1000
    assert a["plant"]["truth_sha256"] == b["plant"]["truth_sha256"] == single["plant"]["truth_sha256"]
    # AND both links counted every message: the autopilot's answers all arrived; the plant's
    # start-up re-sends of tick 0 sent before the autopilot listened are the only ones missing
    for run in (a, b):
        plant, autopilot = run["plant"]["link"], run["autopilot"]["link"]
        assert autopilot["sent"] == plant["received"]
        # (tick 0 carries at most 6 messages: truth, GPS, DVL, two ESC_STATUS, HIL_SENSOR; its
        # first send may be lost as well as each re-send, if the autopilot was not yet bound)
        lost_sends = 1 + run["plant"]["actuators"]["resent_ticks"]
        assert 0 <= plant["sent"] - autopilot["received"] <= 6 * lost_sends
        assert plant["bad"] == autopilot["bad"] == 0


def test_real_time_run_reports_jitter_and_deadlines():
    result = run_json("--realtime", "--speed", "2", "--duration", "2", "--no-log")
    timing = result["plant"]["timing"]
    assert result["plant"]["ticks"] == 500 and timing["ticks"] == 499  # tick 0 is the start handshake, not paced
    assert result["plant"]["actuators"]["failsafe_entries"] == 0  # the autopilot was up before the clock started
    for key in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us", "missed_deadlines", "period_mean_us"):
        assert key in timing
    assert timing["jitter_p50_us"] <= timing["jitter_p99_us"] <= timing["jitter_max_us"]
    assert result["plant"]["real_time_factor"] > 0


def test_flight_log_holds_both_sides(tmp_path):
    from cuv_hil.log.reader import open_log

    log = tmp_path / "flight.mcap"
    result = run_json("--duration", "2", "--log", str(log))
    assert result["log"]["path"] == str(log) and not result["log"]["damaged"]
    flight = open_log(log)
    topics = {c.topic for c in flight.channels.values()}
    assert {"/plant/truth", "/plant/pose", "/plant/summary", "/autopilot/output", "/autopilot/summary"} <= topics
    truth = list(flight.messages("/plant/truth"))
    assert len(truth) == result["plant"]["ticks"] == 500
    assert [m.t_ns for m in truth] == sorted(m.t_ns for m in truth)
    (summary,) = flight.messages("/plant/summary")
    assert summary.data["truth_sha256"] == result["plant"]["truth_sha256"]
    assert result["plant"]["log"]["dropped"] == result["autopilot"]["log"]["dropped"] == 0


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def test_sigterm_stops_every_child_and_leaves_no_process():
    proc = subprocess.Popen(
        [sys.executable, "-m", "cuv_hil", "run", "--duration", "600", "--no-log", "--json"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 30
        kids: list[int] = []
        while time.monotonic() < deadline and len(kids) < 2:
            time.sleep(0.1)
            kids = _children(proc.pid)
        assert len(kids) == 2, "the launcher did not start two children"
        time.sleep(2.0)  # let the loop run
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    summary = json.loads(out)
    assert summary["plant"]["stopped"]
    for pid in kids:
        assert not Path(f"/proc/{pid}").exists() or _is_zombie_of_nobody(pid), f"child {pid} left behind"


def _is_zombie_of_nobody(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


@pytest.mark.parametrize(
    "args, message",
    [
        (("run", "no/such/config.yaml"), "no/such/config.yaml: no such file"),
        (("run", "--speed", "-1"), "speed"),
        (("run", "--single-process", "--realtime"), "--single-process"),
        (("run", "--duration", "0"), "duration_s"),
    ],
)
def test_a_users_mistake_is_one_line_and_exit_2(args, message, capsys):
    from cuv_hil.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_closed_loop_runs_repeat_bit_for_bit_and_the_seed_matters():
    from cuv_hil.config import with_overrides
    from cuv_hil.launch import run_single_process
    from cuv_hil.system import load_run_config

    # GIVEN a run that switches to DEPTH_HOLD at 1 s: the EKF and controllers steer by noisy sensors
    base = with_overrides(
        load_run_config(),
        {"duration_s": 3.0, "autopilot.mode_schedule": ({"at_s": 1.0, "mode": "DEPTH_HOLD"},)},
    )

    def truth_hash(seed: int) -> tuple[str, dict]:
        result = run_single_process(with_overrides(base, {"seed": seed}), should_stop=lambda: False)
        assert result["ok"], result
        return result["plant"]["truth_sha256"], result["autopilot"]

    first, autopilot = truth_hash(3)
    # THEN the mode was entered, the same seed repeats exactly, another seed differs
    assert autopilot["mode"] == "DEPTH_HOLD" and autopilot["autopilot"]["mode_refusals"] == 0
    assert truth_hash(3)[0] == first
    assert truth_hash(4)[0] != first


def test_px4_style_actuator_messages_fly_the_same_profile():
    # GIVEN the demo profile flown with PWM (integer us) and with PX4's HIL_ACTUATOR_CONTROLS (float)
    servo = run_json("--duration", "10", "--no-log", "--single-process")
    px4 = run_json("--duration", "10", "--no-log", "--single-process", "--set", "autopilot.output.message=hil_actuator_controls")
    # THEN every tick is answered and the vehicle ends where the PWM run ends, to PWM's quantisation
    assert px4["plant"]["actuators"]["answered"] == servo["plant"]["actuators"]["answered"] == 2500
    assert px4["plant"]["final"]["north_m"] == pytest.approx(servo["plant"]["final"]["north_m"], rel=0.02)
    assert px4["plant"]["final"]["depth_m"] == pytest.approx(servo["plant"]["final"]["depth_m"], rel=0.05)
    assert servo["plant"]["final"]["north_m"] > 0.3


def test_set_override_errors_are_one_line(capsys):
    from cuv_hil.cli import main

    assert main(["run", "--set", "autopilot.output.message=carrier_pigeon"]) == 2
    assert "autopilot.output.message" in capsys.readouterr().err


def test_cuv_hil_plant_alone_serves_a_px4_style_autopilot_and_names_a_silent_one():
    from cuv_hil.launch import free_udp_port
    from cuv_hil.mavlink import hil
    from hil_peer import ScriptedPeer

    port = free_udp_port()

    def px4(msg, mav):
        return [hil.hil_actuator_controls(msg.time_usec, [0.5, 0.5, 0, 0, 0, 0], armed=True, lockstep=True)]

    peer = ScriptedPeer(f"udpin:127.0.0.1:{port}", px4)
    peer.start()
    try:
        done = cli("plant", "--duration", "1", "--link", f"udpout:127.0.0.1:{port}", "--json")
    finally:
        peer.stop()
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["ticks"] == 250 and summary["actuators"]["answered"] == 250
    assert summary["final"]["north_m"] > 0  # 50 % on both horizontal thrusters moves it ahead

    silent = cli("plant", "--duration", "1", "--link", f"udpout:127.0.0.1:{free_udp_port()}", "--json",
                 "--set", "bridge.startup_timeout_s=0.5")
    assert silent.returncode == 1
    assert "autopilot silent on HIL link" in json.loads(silent.stdout)["error"]


def test_a_failed_part_makes_the_run_exit_non_zero_and_says_which():
    # GIVEN an autopilot that expects the plant under another system id: it drops everything
    done = cli(
        "run", "--duration", "2", "--no-log", "--json",
        "--set", "autopilot.plant_system_id=99", "--set", "bridge.startup_timeout_s=10",
    )  # 10 s: the plant starts in ~1 s, the autopilot (EKF: filterpy, scipy) takes seconds more on a busy host
    result = json.loads(done.stdout)
    # THEN the plant gives up with a clear error, the run exits 1 naming it, the drops are counted
    assert done.returncode == 1
    assert result["failed"] == ["plant"] and "autopilot silent" in result["plant"]["error"]
    assert result["exit_codes"]["plant"] == 1
    assert result["autopilot"]["link"]["unexpected_source"] > 0 and result["autopilot"]["link"]["received"] == 0
