"""The DroneCAN path: RawCommand encode/decode (Python, and C through the firmware binding when
it is built), frames per second through one emulated ESC, and one control step's CAN traffic.

The control step is the plant's: the gateway sends one RawCommand (6 commands, 2 frames),
the six ESC nodes take it and each publish an esc.Status (3 frames each), the gateway reads
the six statuses, on python-can's virtual bus (the default) and on ours (``inproc``), with the Python
and the C firmware nodes. Its budget is 200 µs.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Callable

import can

from cuv_hil.analysis.benchmarks import Progress, Row, time_per_call_ns
from cuv_hil.errors import UserError
from cuv_hil.esc import messages as msg
from cuv_hil.esc.bus import message_of
from cuv_hil.esc.dronecan import CAN_EFF_FLAG, Receiver, Transmitter, message_can_id, transfer_frames
from cuv_hil.esc.emulator import EscBank
from cuv_hil.esc.gateway import EscGateway
from cuv_hil.esc.node import EscNode
from cuv_hil.esc.params import BusParams, EscBankParams, EscNodeParams, GatewayParams
from cuv_hil.esc.port import port_of

HELP = "DroneCAN: RawCommand encode/decode (Python, C), frames/s through one ESC, one control step's CAN path"

STEP_BUDGET_US = 200.0
CMD = (4096, -4096, 0, 8191, -8191, 123)
_STEP_US = 10_000  # 100 Hz actuator rate; statuses due every step in the step benchmark
# python-can's virtual bus (the default; a deep copy per receiver per frame) and ours (cuv_hil/esc/inproc_bus.py, one copy)
DEFAULT_INTERFACE = BusParams().interface
INTERFACES = (DEFAULT_INTERFACE, *(name for name in ("virtual", "inproc") if name != DEFAULT_INTERFACE))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-firmware", action="store_true", help="skip the C rows even if the library is built")


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    rows = _python_codec_rows(progress)
    firmware = not getattr(args, "no_firmware", False)
    if firmware:
        firmware_rows = _firmware_rows(progress, rows)
        firmware = not math.isnan(firmware_rows[0].value)
        rows += firmware_rows
    rows += _node_rows(progress)
    rows += _step_rows(progress, firmware)
    return rows


def _python_codec_rows(progress: Progress) -> list[Row]:
    progress("Python RawCommand encode and decode")
    # distinct commands, more than the decoder's memo holds, so every decode is a real one
    commands = [tuple((k * 37 + i * 1013) % 16383 - 8191 for i in range(6)) for k in range(1024)]
    tx = Transmitter(10)
    state = {"k": 0}

    def encode() -> None:
        state["k"] = (state["k"] + 1) & 1023
        tx.frames(msg.RAW_COMMAND, msg.encode_raw_command(commands[state["k"]]))

    encode_ns = time_per_call_ns(encode)
    sequences = [tx.frames(msg.RAW_COMMAND, msg.encode_raw_command(cmd)) for cmd in commands]
    rx = Receiver([msg.RAW_COMMAND])

    def decode() -> None:
        state["k"] = (state["k"] + 1) & 1023
        for can_id, data in sequences[state["k"]]:
            transfer = rx.accept(0, can_id, data)
        msg.decode_raw_command(transfer.payload)

    decode_ns = time_per_call_ns(decode)
    return [
        Row("Python RawCommand encode (6 cmds → 2 frames)", encode_ns / 1e3, "us"),
        Row("Python RawCommand decode (2 frames → 6 cmds)", decode_ns / 1e3, "us"),
    ]


def _firmware_rows(progress: Progress, python_rows: list[Row]) -> list[Row]:
    try:
        from cuv_hil.esc.firmware import library

        lib = library()
    except (ImportError, UserError) as exc:
        return [Row("C RawCommand encode/decode", float("nan"), "us", note=f"firmware not available: {exc}")]
    progress("C RawCommand encode and decode (firmware_proto, one ctypes call per batch)")
    iterations = 200_000

    def per_iteration_ns(fn: Callable[[int, int], int]) -> float:
        best = float("inf")
        for _ in range(5):
            t0 = time.perf_counter_ns()
            fn(iterations, len(CMD))
            best = min(best, (time.perf_counter_ns() - t0) / iterations)
        return best

    encode_ns = per_iteration_ns(lib.escfw_bench_encode)
    decode_ns = per_iteration_ns(lib.escfw_bench_decode)
    py_encode, py_decode = python_rows[0].value * 1e3, python_rows[1].value * 1e3
    return [
        Row("C RawCommand encode (6 cmds → 2 frames)", encode_ns / 1e3, "us", note=f"Python/C = {py_encode / encode_ns:.0f}x"),
        Row("C RawCommand decode (2 frames → 6 cmds)", decode_ns / 1e3, "us", note=f"Python/C = {py_decode / decode_ns:.0f}x"),
    ]


def _node_rows(progress: Progress) -> list[Row]:
    progress("frames through one emulated ESC node (on_frame + poll per RawCommand)")
    node = EscNode(EscNodeParams(), 0, 21, lambda duty: (14.8, 1.0, 300.0, 0), 0)
    can_id = message_can_id(16, 1030, 10)
    sequences = [transfer_frames(msg.encode_raw_command(tuple((k * 37 + i * 1013) % 16383 - 8191 for i in range(6))),
                                 msg.RAW_COMMAND.crc_seed, k & 31) for k in range(1024)]
    clock = {"t_us": 0, "k": 0}

    def one_command() -> None:
        clock["t_us"] += 1000
        clock["k"] += 1
        t_us = clock["t_us"]
        for data in sequences[clock["k"] & 1023]:
            node.on_frame(t_us, can_id, data)
        node.poll(t_us)

    ns = time_per_call_ns(one_command)
    return [Row("frames through one Python ESC node", 2 / (ns * 1e-9), "frames/s", note=f"{ns / 1e3:.1f} us per RawCommand")]


def _step_rows(progress: Progress, firmware: bool) -> list[Row]:
    progress("one control step on the virtual and the inproc bus: RawCommand out, six statuses in")
    floors = {interface: _frame_floor_ns(interface) for interface in INTERFACES}
    port_floors = {interface: _port_floor_ns(interface) for interface in INTERFACES}
    every_step = EscNodeParams(status_period_us=_STEP_US, node_status_period_us=1_000_000_000)
    backends = ("python", "firmware") if firmware else ("python",)
    rows = []
    for interface in INTERFACES:
        (floor_ns, floor_cpu_ns), (message_floor_ns, _) = floors[interface]
        port_cpu_ns = port_floors[interface][1]
        for backend in backends:
            (wall_ns, cpu_ns), statuses = _step_ns(every_step, backend, interface)
            nodes = "Python nodes" if backend == "python" else "C firmware nodes"
            default = " (the default)" if interface == DEFAULT_INTERFACE else ""
            rows.append(Row(
                f"CAN path of one control step (1 RawCommand out, 6 Status in), {nodes}, {interface} bus{default}",
                wall_ns / 1e3, "us", target=f"<= {STEP_BUDGET_US:.0f} us", ok=wall_ns / 1e3 <= STEP_BUDGET_US,
                note=f"{statuses:.2f} statuses per step, 20 frames; CPU time {cpu_ns / 1e3:.0f} us, of which the bus "
                     f"through our ports 20 x {port_cpu_ns / 1e3:.2f} us (python-can's own send + recv would be "
                     f"20 x {floor_cpu_ns / 1e3:.1f} us)"))
        rows.append(Row(f"{interface} bus floor: send + recv of one frame", floor_ns / 1e3, "us",
                        note=f"our Frame (CPU {floor_cpu_ns / 1e3:.1f} us); a plain can.Message {message_floor_ns / 1e3:.1f} us"))
        port_ns, port_cpu_ns = port_floors[interface]
        rows.append(Row(f"{interface} bus through our ports: one frame of a 20-frame batch sent and received",
                        port_ns / 1e3, "us", note=f"CPU {port_cpu_ns / 1e3:.2f} us (cuv_hil/esc/port.py)"))
    (typical_ns, typical_cpu_ns), statuses = _step_ns(EscNodeParams(), "python", DEFAULT_INTERFACE)
    rows.append(Row(f"average control step at default rates (Status 10 Hz, steps 100 Hz), {DEFAULT_INTERFACE} bus",
                    typical_ns / 1e3, "us",
                    note=f"Python nodes; {statuses:.2f} statuses per step; CPU time {typical_cpu_ns / 1e3:.0f} us"))
    return rows


def _wall_and_cpu_ns(fn: Callable[[], object]) -> tuple[float, float]:
    """Best-of-5 wall ns per call, and the best CPU (thread) time per call: what a loaded, shared host
    inflates by preempting us does not count in the second."""
    wall_ns = time_per_call_ns(fn)
    n = max(100, int(0.05e9 / wall_ns))
    cpu_ns = float("inf")
    for _ in range(5):
        t0 = time.thread_time_ns()
        for _ in range(n):
            fn()
        cpu_ns = min(cpu_ns, (time.thread_time_ns() - t0) / n)
    return wall_ns, cpu_ns


def _step_ns(node: EscNodeParams, backend: str, interface: str) -> tuple[tuple[float, float], float]:
    """(wall, CPU) ns per control step, statuses per step."""
    esc_bus = can.Bus(interface=interface, channel=f"bench-esc-step-{backend}")
    gw_bus = can.Bus(interface=interface, channel=f"bench-esc-step-{backend}")
    try:
        bank = EscBank(EscBankParams(node=node), esc_bus, lambda duty_pct: 0.4 * duty_pct, backend)
        gateway = EscGateway(GatewayParams(), gw_bus)
        pwm = (1900, 1100, 1500, 1700, 1300, 1600)
        state = {"t_ns": 0}

        def step() -> None:
            t = state["t_ns"]
            gateway.send_pwm(pwm, t)
            bank.poll(t)
            gateway.poll(t)
            state["t_ns"] = t + _STEP_US * 1000

        times = _wall_and_cpu_ns(step)
        return times, gateway.counters["statuses"] / max(1, gateway.counters["commands_sent"])
    finally:
        esc_bus.shutdown()
        gw_bus.shutdown()


def _port_floor_ns(interface: str) -> tuple[float, float]:
    """(wall, CPU) ns per frame of 20 codec frames sent through one port and received through another."""
    a = can.Bus(interface=interface, channel="bench-esc-port-floor")
    b = can.Bus(interface=interface, channel="bench-esc-port-floor")
    frames = [(0x1004060A | CAN_EFF_FLAG, bytes(8))] * 20
    counters = {"send_errors": 0, "bus_errors": 0}
    sender, receiver = port_of(a), port_of(b)
    try:
        wall_ns, cpu_ns = _wall_and_cpu_ns(lambda: (sender.send(frames, counters), receiver.receive(counters)))
        return wall_ns / len(frames), cpu_ns / len(frames)
    finally:
        a.shutdown()
        b.shutdown()


def _frame_floor_ns(interface: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(wall, CPU) ns of send + recv of one frame between two buses: our Frame (what the loop sends), a can.Message."""
    a = can.Bus(interface=interface, channel="bench-esc-floor")
    b = can.Bus(interface=interface, channel="bench-esc-floor")
    frame = message_of(0x1004060A | CAN_EFF_FLAG, bytes(8))
    message = can.Message(arbitration_id=0x1004060A, is_extended_id=True, data=bytes(8), check=False)
    try:
        return (_wall_and_cpu_ns(lambda: (a.send(frame), b.recv(timeout=0))),
                _wall_and_cpu_ns(lambda: (a.send(message), b.recv(timeout=0))))
    finally:
        a.shutdown()
        b.shutdown()
