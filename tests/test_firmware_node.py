"""The C firmware node against the Python node: the same scenario flown both ways must give
the same frames and the same duties at every poll (docs/esc_node.md, bit for bit)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest

from cuv_hil.errors import UserError
from cuv_hil.esc import messages as msg
from cuv_hil.esc.dronecan import (
    CAN_EFF_FLAG,
    CAN_RTR_FLAG,
    TAIL_END,
    TAIL_START,
    message_can_id,
    transfer_frames,
)
from cuv_hil.esc.firmware import FirmwareEscNode, FirmwareNodes, library
from cuv_hil.esc.node import EscNode
from cuv_hil.esc.params import EscNodeParams

import test_esc_node as python_node_spec  # the Python node's spec tests, rerun on the C node below
from firmware_support import build_library

GATEWAY = 10
OTHER_SOURCE = 11
NODE_ID = 23


@pytest.fixture(scope="module", autouse=True)
def _firmware_built() -> None:
    build_library()


def telemetry(duty_raw: int) -> tuple[float, float, float, float]:
    """A motor whose readings need rounding in float32 and float16, and whose rpm saturates int18."""
    return (
        14.8 - 0.000123 * abs(duty_raw),
        0.1 + 0.00256 * duty_raw,
        288.15 + 0.0037 * abs(duty_raw),
        duty_raw * 17.3,  # a float, as a motor model may give; beyond int18 above |duty| 7576
    )


@dataclass(frozen=True)
class Frame:
    t_us: int
    can_id: int
    data: bytes


@dataclass(frozen=True)
class Poll:
    t_us: int


Event = Frame | Poll


class Scenario:
    """Builds a seeded event list: a RawCommand stream with ramps, a timeout, re-arming,
    out-of-range, short and foreign commands, and garbage frames in between."""

    def __init__(self, rng: np.random.Generator, start_us: int) -> None:
        self.rng = rng
        self.t_us = start_us
        self.events: list[Event] = []
        self._tid = {GATEWAY: 0, OTHER_SOURCE: 0}

    def command(self, cmd: list[int], source: int = GATEWAY, *, drop_frame: int | None = None) -> None:
        tid = self._tid[source]
        self._tid[source] = (tid + 1) % 32
        can_id = message_can_id(16, msg.RAW_COMMAND.data_type_id, source)
        for k, data in enumerate(transfer_frames(msg.encode_raw_command(cmd), msg.RAW_COMMAND.crc_seed, tid)):
            if k != drop_frame:
                self.events.append(Frame(self.t_us, can_id, data))

    def garbage(self, n: int) -> None:
        rng = self.rng
        for _ in range(n):
            kind = int(rng.integers(0, 9))
            if kind == 0:  # random bytes under a RawCommand identifier
                data = rng.bytes(int(rng.integers(0, 9)))
                can_id = message_can_id(int(rng.integers(0, 32)), 1030, int(rng.integers(1, 128)))
            elif kind == 1:  # a real command frame with one bit flipped
                payload = msg.encode_raw_command([int(v) for v in rng.integers(-8192, 8192, 6)])
                frames = transfer_frames(payload, msg.RAW_COMMAND.crc_seed, int(rng.integers(0, 32)))
                data = bytearray(frames[int(rng.integers(0, len(frames)))])
                data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
                can_id = message_can_id(16, 1030, GATEWAY)
            elif kind == 2:  # CAN FD sized
                data, can_id = rng.bytes(12), message_can_id(16, 1030, GATEWAY)
            elif kind == 3:  # standard or remote frame
                data = rng.bytes(3)
                can_id = int(rng.integers(0, 0x800)) if rng.integers(0, 2) else CAN_EFF_FLAG | CAN_RTR_FLAG | 0x0404060A
            elif kind == 4:  # service frame or anonymous frame
                data = bytes([1, 2, TAIL_START | TAIL_END])
                can_id = CAN_EFF_FLAG | (16 << 24) | (1030 << 8) | (0x80 if rng.integers(0, 2) else 0) | 0
            elif kind == 5:  # another node's esc.Status and a type nobody knows
                data = bytes([0, 0, TAIL_START | TAIL_END])
                can_id = message_can_id(16, int(rng.choice([1034, 341, 20000])), int(rng.integers(1, 128)))
            elif kind == 6:  # a start frame left hanging (times out after 2 s)
                data = bytes(rng.bytes(7)) + bytes([TAIL_START | int(rng.integers(0, 32))])
                can_id = message_can_id(16, 1030, int(rng.integers(30, 40)))
            elif kind == 7:  # an echo of our own node ID
                data, can_id = bytes([0, TAIL_START | TAIL_END]), message_can_id(16, 1030, NODE_ID)
            else:  # a whole command from another source with a payload bit flipped: the CRC catches it
                payload = msg.encode_raw_command([int(v) for v in rng.integers(-8192, 8192, 6)])
                frames = [bytearray(f) for f in transfer_frames(payload, msg.RAW_COMMAND.crc_seed, 0)]
                frames[1][int(rng.integers(0, len(frames[1]) - 1))] ^= 1 << int(rng.integers(0, 8))
                for f in frames:
                    self.events.append(Frame(self.t_us, message_can_id(16, 1030, 50), bytes(f)))
                continue
            self.events.append(Frame(self.t_us, can_id, bytes(data)))

    def exact_timeout(self, timeout_us: int) -> None:
        """A command, then polls 1 us before and exactly at its timeout (>= is the rule)."""
        self.command([2000] * 6)
        self.events += [Poll(self.t_us + timeout_us - 1), Poll(self.t_us + timeout_us)]
        self.t_us += timeout_us + 1

    def run(self, duration_us: int, command: Callable[[int], list[int] | None], *, garbage_per_s: float = 20.0) -> None:
        """Polls every 1…19 ms (jittered); RawCommand every 20 ms while ``command`` gives one."""
        end = self.t_us + duration_us
        next_cmd = self.t_us
        while self.t_us < end:
            if self.t_us >= next_cmd:
                cmd = command(self.t_us)
                if cmd is not None:
                    self.command(cmd)
                next_cmd += 20_000
            if self.rng.random() < garbage_per_s / 100:
                self.garbage(1)
            self.events.append(Poll(self.t_us))
            self.t_us += int(self.rng.integers(1_000, 19_000))


def ramp_profile(index: int, start_us: int) -> Callable[[int], list[int]]:
    """Steps and ramps over the full range for ESC ``index``, the other ESCs something else."""

    def cmd(t_us: int) -> list[int]:
        phase = (t_us - start_us) / 1e6
        value = int(8191 * np.sin(2 * np.pi * 0.7 * phase)) if phase > 0.1 else 0  # zeros first: not armed
        if 0.6 < phase < 0.8:
            value = 8191 if phase < 0.7 else -8192  # full steps; -8192 is out of range
        out = [(value * (k + 1)) // 6 for k in range(6)]
        out[index] = value
        return out

    return cmd


# The one duty whose power_rating_pct sits 1/8191 below a rounding step: (100 d + 4095) % 8191 == 8190.
EDGE_DUTY_RAW = 4546


def build_scenario(seed: int, esc_index: int, start_us: int, timeout_us: int) -> list[Event]:
    s = Scenario(np.random.default_rng(seed), start_us)
    s.run(1_500_000, ramp_profile(esc_index, start_us))  # ramps, steps, out of range
    s.run(800_000, lambda t: None)  # link lost: timeout
    s.run(300_000, lambda t: [0] * 6)  # zeros do not re-arm
    s.command([0] * esc_index)  # too short for our index
    s.command([1234] * 6, OTHER_SOURCE)  # a second source (refused when an allow-list is set)
    s.run(200_000, lambda t: [-3000] * 6)  # re-armed, reverse
    s.command([4000] * 6, drop_frame=1)  # a lost last frame
    s.command([4000] * 6, drop_frame=0)  # a lost first frame
    s.garbage(200)  # a burst of garbage at one instant
    s.run(400_000, lambda t: [5000] * 6, garbage_per_s=60)
    s.t_us += 3_000_000  # a long pause without polls: catch-up and a large ramp step
    s.run(300_000, lambda t: [-8191] * 6)
    s.run(2_500_000, lambda t: None)  # timeout again; hanging transfers time out
    s.run(1_000_000, lambda t: [EDGE_DUTY_RAW] * 6)  # the power rating's rounding edge
    s.exact_timeout(timeout_us)
    return s.events


def fly(node, events: list[Event]) -> list[tuple[int, list[tuple[int, bytes]], int]]:
    """(t_us, frames sent, duty) at every poll; each node's frames are echoed back to it."""
    trace = []
    for event in events:
        if isinstance(event, Frame):
            node.on_frame(event.t_us, event.can_id, event.data)
        else:
            frames = node.poll(event.t_us)
            for can_id, data in frames:
                node.on_frame(event.t_us, can_id, data)  # udp_multicast returns a sender's own frames
            trace.append((event.t_us, frames, node.duty_raw))
    return trace


CONFIGS = {
    "defaults": EscNodeParams(),
    "allow_list_fast_ramp": EscNodeParams(
        ramp_rate_raw_per_s=1 << 32, command_timeout_us=250_000, status_period_us=33_333,
        node_status_period_us=777_777, command_source_node_ids=(GATEWAY,),
    ),
    "slow_ramp": EscNodeParams(ramp_rate_raw_per_s=1000, command_source_node_ids=(GATEWAY, OTHER_SOURCE)),
}


@pytest.mark.parametrize(
    ("config_name", "esc_index", "start_us", "seed"),
    [("defaults", 0, 0, 1), ("defaults", 5, 123_456_789, 2), ("allow_list_fast_ramp", 2, 5_000, 3),
     ("slow_ramp", 3, 1, 4)],
)
def test_same_frames_and_duties_both_ways(config_name: str, esc_index: int, start_us: int, seed: int) -> None:
    # GIVEN the Python node and the C firmware node with the same config and motor
    config = CONFIGS[config_name]
    python = EscNode(config, esc_index, NODE_ID, telemetry, start_us)
    firmware = FirmwareEscNode(config, esc_index, NODE_ID, telemetry, start_us)
    events = build_scenario(seed, esc_index, start_us, config.command_timeout_us)
    # WHEN the same seeded scenario is flown through each
    expected, got = fly(python, events), fly(firmware, events)
    # THEN every poll sent the same frames and left the same duty, and every counter agrees
    assert len(got) == len(expected)
    for (t_us, frames_py, duty_py), (_, frames_c, duty_c) in zip(expected, got):
        assert (frames_c, duty_c) == (frames_py, duty_py), f"first difference at t = {t_us} us"
    assert firmware.counters == python.counters
    # and the scenario did reach what it is meant to exercise
    counters = python.counters
    assert counters["timeouts"] >= 2 and counters["commands"] > 50 and counters["own_node"] > 0
    for name in ("bad_crc", "bad_length", "missing_start", "not_extended", "service", "anonymous",
                 "not_subscribed", "unknown_type", "timeout", "short_command"):
        assert counters[name] > 0, name
    assert counters["out_of_range"] > 0
    # random garbage delivers RawCommands from all sorts of nodes: refused only with an allow-list
    assert (counters["unexpected_source"] > 0) == bool(config.command_source_node_ids)
    duties = {duty for _, _, duty in expected}
    if config.ramp_rate_raw_per_s >= 32764:
        assert max(duties) > 8000 and min(duties) == -8191  # (nearly) the full range travelled
    assert len(duties) > 50  # and went through many values


def test_telemetry_errors_surface_from_poll_and_the_node_keeps_working() -> None:
    # GIVEN a firmware node whose motor model raises once
    calls = []

    def flaky(duty_raw: int) -> tuple[float, float, float, int]:
        calls.append(duty_raw)
        if len(calls) == 1:
            raise RuntimeError("sensor bus down")
        return 14.8, 0.0, 300.0, 0

    node = FirmwareEscNode(EscNodeParams(), 0, NODE_ID, flaky, 0)
    # WHEN the first Status is due THEN the motor model's exception comes out of poll
    with pytest.raises(RuntimeError, match="sensor bus down"):
        node.poll(0)
    # and the next publication works normally
    assert len(node.poll(100_000)) == 3


def test_a_batch_of_nodes_does_what_the_nodes_do_one_by_one() -> None:
    # GIVEN six firmware nodes on their own and six driven as a batch (one ctypes call per frame batch
    # and one per poll), some of them "dead" (left out of the frames) now and then
    def six() -> list[FirmwareEscNode]:
        return [FirmwareEscNode(CONFIGS["defaults"], i, NODE_ID + i, telemetry, 0) for i in range(6)]

    alone, batched = six(), six()
    batch = FirmwareNodes(batched)
    rng = np.random.default_rng(5)
    events = build_scenario(6, 2, 0, CONFIGS["defaults"].command_timeout_us)
    pending: list[Frame] = []
    polls = 0
    for event in [*events, Poll(events[-1].t_us + 1)]:
        if isinstance(event, Frame) and (not pending or pending[0].t_us == event.t_us):
            pending.append(event)
            continue
        if pending:  # WHEN the frames taken at one instant go in
            live = tuple(i for i in range(6) if rng.random() > 0.1)
            frames = [(f.can_id, f.data) for f in pending]
            for can_id, data in frames:
                for i in live:
                    alone[i].on_frame(pending[0].t_us, can_id, data)
            if live:
                batch.on_frames(pending[0].t_us, frames, live)
            pending = [event] if isinstance(event, Frame) else []
        if isinstance(event, Poll):  # AND every node is polled
            want = [node.poll(event.t_us) for node in alone]
            got, duties = batch.poll(event.t_us)
            # THEN the same frames and duties, poll by poll
            assert got == want and duties == tuple(node.duty_raw for node in alone), f"t = {event.t_us} us"
            polls += 1
    # AND the same counters
    assert [n.counters for n in batched] == [n.counters for n in alone]
    assert polls > 100 and alone[0].counters["bad_length"] > 0 and alone[0].counters["commands"] > 50


def test_a_batch_raises_the_first_telemetry_error_after_polling_every_node() -> None:
    failing = {1, 3}

    def reader(index: int):
        def read(duty_raw: int) -> tuple[float, float, float, int]:
            if index in failing:
                raise RuntimeError(f"motor {index} unreadable")
            return 14.8, 0.0, 300.0, 0
        return read

    nodes = [FirmwareEscNode(EscNodeParams(), i, NODE_ID + i, reader(i), 0) for i in range(6)]
    batch = FirmwareNodes(nodes)
    with pytest.raises(RuntimeError, match="motor 1 unreadable"):
        batch.poll(0)
    failing.clear()
    frames, _ = batch.poll(100_000)  # every node was polled before: each one's next Status is due now
    assert [len(f) for f in frames] == [3] * 6
    with pytest.raises(ValueError, match="a batch holds"):
        FirmwareNodes([])


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="configuration"):
        FirmwareEscNode(EscNodeParams(), 20, NODE_ID, telemetry, 0)  # RawCommand has 20 elements at most
    with pytest.raises(ValueError, match="configuration"):
        FirmwareEscNode(EscNodeParams(), 0, 0, telemetry, 0)  # node ID 0 is anonymous
    with pytest.raises(ValueError, match="status_period_us"):
        FirmwareEscNode(EscNodeParams(status_period_us=1 << 64), 0, NODE_ID, telemetry, 0)
    node = FirmwareEscNode(EscNodeParams(), 0, NODE_ID, telemetry, 0)
    with pytest.raises(ValueError, match="uint64"):
        node.poll(-1)
    with pytest.raises(ValueError, match="uint64"):
        node.on_frame(1 << 64, 0, b"")


def test_a_missing_library_is_a_one_line_user_error(tmp_path) -> None:
    with pytest.raises(UserError, match=r"not found; build it with `make -C .*firmware_proto`"):
        library(tmp_path / "libescfw.so")


@pytest.mark.parametrize("name", sorted(n for n in dir(python_node_spec) if n.startswith("test_")))
def test_the_python_node_spec_holds_for_the_firmware_node(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # GIVEN the Python node's own spec tests (tests/test_esc_node.py) with the C node in its place
    made: list[FirmwareEscNode] = []

    def firmware_node(*args, **kwargs) -> FirmwareEscNode:
        made.append(FirmwareEscNode(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(python_node_spec, "EscNode", firmware_node)
    # WHEN one runs THEN it passes, and it did run the C node
    getattr(python_node_spec, name)()
    assert made
