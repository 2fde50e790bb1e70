"""Firmware in the loop: what the C node costs through ctypes against the Python node, and
the C codec on the largest RawCommand (20 commands, 6 frames), measured in one run.

``bench esc`` has the six-command codec rows (C and Python); this group adds the
firmware backend's per-frame and per-poll price and the long-transfer case. In-C figures
come from loops inside the library (``escfw_bench_*``), so they exclude the ctypes call.
"""

from __future__ import annotations

import argparse
import itertools
import time

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.esc import messages as msg
from cuv_hil.esc.dronecan import Receiver, message_can_id, transfer_frames
from cuv_hil.esc.firmware import FirmwareEscNode, library
from cuv_hil.esc.node import EscNode
from cuv_hil.esc.params import EscNodeParams

HELP = "ESC firmware (C): node on_frame/poll through ctypes vs the Python node, RawCommand[20] codec C vs Python"

_REPEATS = 5
_GATEWAY = 10
_NODE_ID = 21


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--iterations", type=int, default=200_000, help="C loop length (default: %(default)s)")


def _c_loop_ns(fn, iterations: int, n_cmds: int) -> float:
    """Best-of-repeats ns per iteration of a C benchmark loop."""
    fn(1000, n_cmds)  # warm the caches
    best = float("inf")
    for _ in range(_REPEATS):
        t0 = time.perf_counter_ns()
        fn(iterations, n_cmds)
        best = min(best, (time.perf_counter_ns() - t0) / iterations)
    return best


def _python_codec(n_cmds: int) -> tuple[float, float]:
    cmd = [(k * 1013) % 16383 - 8191 for k in range(n_cmds)]
    can_id = message_can_id(16, msg.RAW_COMMAND.data_type_id, _GATEWAY)

    def encode() -> None:
        transfer_frames(msg.encode_raw_command(cmd), msg.RAW_COMMAND.crc_seed, 0)

    frames = transfer_frames(msg.encode_raw_command(cmd), msg.RAW_COMMAND.crc_seed, 0)
    rx = Receiver([msg.RAW_COMMAND])

    def decode() -> None:
        for data in frames:
            transfer = rx.accept(0, can_id, data)
        msg.decode_raw_command(transfer.payload)

    return time_per_call_ns(encode), time_per_call_ns(decode)


def _telemetry(duty_raw: int) -> tuple[float, float, float, int]:
    return 14.8, duty_raw * 0.0025, 300.0, duty_raw // 3


def _node_rows(progress: Progress) -> list[Row]:
    rows = []
    frames = transfer_frames(msg.encode_raw_command([4000] * 6), msg.RAW_COMMAND.crc_seed, 0)
    can_id = message_can_id(16, msg.RAW_COMMAND.data_type_id, _GATEWAY)
    results = {}
    for name, factory in (("Python", EscNode), ("C via ctypes", FirmwareEscNode)):
        progress(f"{name} node: on_frame and poll")
        commanded = factory(EscNodeParams(), 0, _NODE_ID, _telemetry, 0)
        clock = itertools.count(1)

        def command() -> None:
            t = next(clock)
            for data in frames:
                commanded.on_frame(t, can_id, data)

        polled = factory(EscNodeParams(), 0, _NODE_ID, _telemetry, 0)
        polled.poll(0)

        def poll_idle() -> None:  # nothing due at 50 ms: expire, timeout and ramp checks only
            polled.poll(50_000)

        results[name] = (time_per_call_ns(command), time_per_call_ns(poll_idle))
    for k, what in enumerate(("RawCommand in (2 frames, on_frame x2)", "poll, nothing due")):
        py_ns, c_ns = results["Python"][k], results["C via ctypes"][k]
        rows.append(Row(f"node {what}: C via ctypes", c_ns / 1000, "us",
                        note=f"Python node {py_ns / 1000:.2f} us ({py_ns / c_ns:.1f}x)"))
    return rows


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    lib = library()
    rows = []
    for n_cmds in (20,):
        progress(f"C codec, {n_cmds} commands")
        enc_ns = _c_loop_ns(lib.escfw_bench_encode, args.iterations, n_cmds)
        dec_ns = _c_loop_ns(lib.escfw_bench_decode, args.iterations, n_cmds)
        progress(f"Python codec, {n_cmds} commands")
        py_enc_ns, py_dec_ns = _python_codec(n_cmds)
        rows += [
            Row(f"RawCommand[{n_cmds}] encode to frames, in C", enc_ns / 1000, "us",
                note=f"Python codec {py_enc_ns / 1000:.2f} us ({py_enc_ns / enc_ns:.0f}x)"),
            Row(f"RawCommand[{n_cmds}] frames to command, in C", dec_ns / 1000, "us",
                note=f"Python codec {py_dec_ns / 1000:.2f} us ({py_dec_ns / dec_ns:.0f}x)"),
        ]
    return _node_rows(progress) + rows
