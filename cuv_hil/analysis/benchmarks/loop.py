"""`cuv-hil bench loop`: our lockstep tick against the floor, a bare pymavlink round trip.

Both measured in the same run (the machine is shared: compare ratios):
- floor: HIL_SENSOR → SERVO_OUTPUT_RAW round trip over UDP loopback between two
  processes, bare pymavlink on both ends;
- tick: one full lockstep tick of ``cuv-hil run`` (plant dynamics, sensors,
  gateway, CAN frames, ESC nodes, autopilot in its own process), wall time per
  tick from the first answer to the end;
- the same tick with both sides spin-waiting on the link (``spin_wait_s``), and with both
  sides in one process (``--single-process``);
- what each part of a tick costs, timed alone on the real objects the run builds
  (where the time goes, to know whose code to make faster).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import cuv_hil.mavlink  # noqa: F401  (MAVLink 2 before mavutil)
from pymavlink import mavutil

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.launch import free_udp_port, with_free_port
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.codec import FrameCodec
from cuv_hil.plant.hil_encoder import tick_messages
from cuv_hil.system import build_autopilot, build_plant, close_all, load_run_config

HELP = "lockstep tick (plant + sensors + CAN + ESCs + autopilot) vs a bare pymavlink UDP round trip"
_TICK_S = 0.004
_SPIN_S = 0.0005  # 3-5x either side's step on an idle host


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


def loop_tick(duration_s: float, single_process: bool, spin_s: float | None = None) -> dict:
    """One ``cuv-hil run --lockstep`` of the shipped config; ``spin_s`` overrides both sides' spin-wait."""
    args = [sys.executable, "-m", "cuv_hil", "run", "--lockstep", "--duration", str(duration_s), "--no-log", "--json"]
    if single_process:
        args.append("--single-process")
    if spin_s is not None:
        args += ["--set", f"bridge.spin_wait_s={spin_s}", "--set", f"autopilot.spin_wait_s={spin_s}"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"cuv-hil run failed: {done.stderr.strip()[-300:]}")
    plant = json.loads(done.stdout)["plant"]
    return {"tick_us": plant["wall_time_s"] / plant["ticks"] * 1e6, "rtf": plant["real_time_factor"]}


def tick_parts_us() -> list[tuple[str, float]]:
    """Per-tick cost of each part, µs, on the objects of the default config (one process)."""
    config = with_free_port(load_run_config())
    bridge, plant_closers = build_plant(config)
    process, ap_closers = build_autopilot(config)
    try:
        truth = bridge.vehicle.truth()
        b = bridge

        def sensors_and_messages() -> None:
            tick_messages(truth, b.sensors.sample(truth), b.origin, dvl_variance_m2ps2=1.0, send_truth=True)

        msgs = tick_messages(truth, b.sensors.sample(truth), b.origin, dvl_variance_m2ps2=1.0, send_truth=True)
        mav = hil.mavlink2.MAVLink(None, 1, 51)
        wire = b"".join(bytes(m.pack(mav)) for m in msgs)
        parser = hil.mavlink2.MAVLink(None)
        parser.robust_parsing = True
        fast = FrameCodec(hil.mavlink2.MAVLink(None, 1, 51))
        sensor_msg = fast.parse(wire)[-1]
        t = [0]

        def esc_chain() -> None:
            t[0] += b.params.tick_ns
            b.gateway.send_pwm((1600,) * 6, t[0])
            b.escs.poll(t[0])
            b.gateway.poll(t[0])

        def autopilot_step() -> None:
            process._last_sensor_usec = -1  # the same tick again, as new
            process._on_sensor(sensor_msg)

        parts = [
            ("vehicle.step (4 x 1 ms RK4)", lambda: b.vehicle.step((1.0,) * 6, b.params.tick_ns)),
            ("sensors + tick messages", sensors_and_messages),
            (f"MAVLink pack, plant's tick ({len(msgs)} messages, the link's codec)", lambda: [fast.pack(m) for m in msgs]),
            ("MAVLink parse, plant's tick (the link's codec)", lambda: fast.parse(wire)),
            ("MAVLink pack, plant's tick, pymavlink alone", lambda: [m.pack(mav) for m in msgs]),
            ("MAVLink parse, plant's tick, pymavlink alone", lambda: parser.parse_buffer(wire)),
            ("gateway + CAN + 6 ESC nodes", esc_chain),
            ("autopilot step (decode, EKF, output, send)", autopilot_step),
        ]
        return [(name, time_per_call_ns(fn, min_time_s=0.2, repeats=3) / 1e3) for name, fn in parts]
    finally:
        close_all(plant_closers + ap_closers)


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    progress("floor: bare pymavlink HIL_SENSOR -> SERVO_OUTPUT_RAW round trip, two processes, UDP loopback")
    floor_us = floor_round_trip_us(args.round_trips)
    progress(f"our lockstep tick, two processes (shipped config), {args.duration:g} s simulated")
    two = loop_tick(args.duration, single_process=False)
    progress(f"our lockstep tick, two processes spin-waiting {_SPIN_S * 1e3:g} ms on the link, {args.duration:g} s simulated")
    spin = loop_tick(args.duration, single_process=False, spin_s=_SPIN_S)
    progress(f"our lockstep tick, one process, {args.duration:g} s simulated")
    one = loop_tick(args.duration, single_process=True)
    progress("parts of a tick, each timed alone")
    parts = tick_parts_us()
    ratio = two["tick_us"] / floor_us
    return [
        Row("floor: pymavlink round trip (2 processes, UDP)", floor_us, "us"),
        Row("lockstep tick, 2 processes", two["tick_us"], "us", "<= 4x floor", ratio <= 4.0),
        Row("tick / floor", ratio, "x", "<= 4"),
        Row("real-time factor, 2 processes", two["rtf"], "x", ">= 15", two["rtf"] >= 15.0),
        Row("lockstep tick, 2 processes, spin-wait", spin["tick_us"], "us",
            note=f"spin_wait_s {_SPIN_S:g} on both sides (yields, backs off when spins do not pay)"),
        Row("real-time factor, 2 processes, spin-wait", spin["rtf"], "x"),
        Row("lockstep tick, 1 process", one["tick_us"], "us", note="both sides stepped in turn"),
        Row("real-time factor, 1 process", one["rtf"], "x"),
        Row("tick budget at 250 Hz", _TICK_S * 1e6, "us", note="real time needs the tick below this"),
    ] + [Row(f"part: {name}", us, "us") for name, us in parts]
