"""`cuv-hil bench loop`: our lockstep tick against the floor, a bare pymavlink round trip.

Both measured in the same run (the machine is shared: compare ratios):
- floor: HIL_SENSOR → SERVO_OUTPUT_RAW round trip over UDP loopback between two
  processes, bare pymavlink on both ends;
- tick: one full lockstep tick of ``cuv-hil run`` (plant dynamics, sensors,
  gateway, CAN frames, ESC nodes, autopilot in its own process), wall time per
  tick from the first answer to the end;
- the same tick with both sides in one process (``--single-process``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import cuv_hil.mavlink  # noqa: F401  (MAVLink 2 before mavutil)
from pymavlink import mavutil

from cuv_hil.analysis.benchmarks import Progress, Row
from cuv_hil.launch import free_udp_port

HELP = "lockstep tick (plant + sensors + CAN + ESCs + autopilot) vs a bare pymavlink UDP round trip"
_TICK_S = 0.004


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--round-trips", type=int, default=5000, help="floor round trips (default 5000)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per loop run (default 10)")


def floor_round_trip_us(count: int) -> float:
    """Median of 10 batches: µs per HIL_SENSOR → SERVO_OUTPUT_RAW round trip."""
    port = free_udp_port()
    warmup = 200
    echo = subprocess.Popen(
        [sys.executable, "-m", "cuv_hil.analysis.benchmarks._mavlink_echo", str(port), str(count + warmup)],
        stdin=subprocess.DEVNULL,
    )
    try:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=51)
        accel = (0.0, 0.0, -9.81)
        t_usec = 0

        def round_trip() -> None:
            nonlocal t_usec
            t_usec += 4000
            while True:  # the echo may not be listening yet during the warm-up: re-send
                conn.mav.hil_sensor_send(t_usec, *accel, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 12.0, 0x13FF)
                if conn.recv_match(type="SERVO_OUTPUT_RAW", blocking=True, timeout=1.0) is not None:
                    return

        for _ in range(warmup):
            round_trip()
        batch = max(1, count // 10)
        per_batch = []
        for _ in range(10):
            t0 = time.perf_counter_ns()
            for _ in range(batch):
                round_trip()
            per_batch.append((time.perf_counter_ns() - t0) / batch / 1e3)
        conn.close()
        return sorted(per_batch)[len(per_batch) // 2]
    finally:
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()


def loop_tick(duration_s: float, single_process: bool) -> dict:
    args = [sys.executable, "-m", "cuv_hil", "run", "--lockstep", "--duration", str(duration_s), "--no-log", "--json"]
    if single_process:
        args.append("--single-process")
    done = subprocess.run(args, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"cuv-hil run failed: {done.stderr.strip()[-300:]}")
    plant = json.loads(done.stdout)["plant"]
    return {"tick_us": plant["wall_time_s"] / plant["ticks"] * 1e6, "rtf": plant["real_time_factor"]}


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    progress("floor: bare pymavlink HIL_SENSOR -> SERVO_OUTPUT_RAW round trip, two processes, UDP loopback")
    floor_us = floor_round_trip_us(args.round_trips)
    progress(f"our lockstep tick, two processes, {args.duration:g} s simulated")
    two = loop_tick(args.duration, single_process=False)
    progress(f"our lockstep tick, one process, {args.duration:g} s simulated")
    one = loop_tick(args.duration, single_process=True)
    ratio = two["tick_us"] / floor_us
    return [
        Row("floor: pymavlink round trip (2 processes, UDP)", floor_us, "us"),
        Row("lockstep tick, 2 processes", two["tick_us"], "us", "<= 4x floor", ratio <= 4.0),
        Row("tick / floor", ratio, "x", "<= 4"),
        Row("real-time factor, 2 processes", two["rtf"], "x", ">= 15", two["rtf"] >= 15.0),
        Row("lockstep tick, 1 process", one["tick_us"], "us", note="both sides stepped in turn"),
        Row("real-time factor, 1 process", one["rtf"], "x"),
        Row("tick budget at 250 Hz", _TICK_S * 1e6, "us", note="real time needs the tick below this"),
    ]
