"""The Python ESC node against docs/esc_node.md: arming, ramp, timeout, publications, bad input."""

from __future__ import annotations

import pytest

from cuv_hil.esc import dronecan as can
from cuv_hil.esc import messages as msg
from cuv_hil.esc.node import EscNode
from cuv_hil.esc.params import EscNodeParams

GATEWAY = 10
NODE_ID = 23
INDEX = 2


def _telemetry(duty_raw: int) -> tuple[float, float, float, int]:
    return 14.8, abs(duty_raw) / 1000.0, 300.0, duty_raw // 2


def _node(**config) -> EscNode:
    return EscNode(EscNodeParams(**config), INDEX, NODE_ID, _telemetry, start_us=0)


def _command(node: EscNode, t_us: int, cmd: list[int], *, source: int = GATEWAY, tid: int = 0) -> None:
    can_id = can.message_can_id(16, 1030, source)
    for data in can.transfer_frames(msg.encode_raw_command(cmd), msg.RAW_COMMAND.crc_seed, tid):
        node.on_frame(t_us, can_id, data)


def _six(value: int) -> list[int]:
    return [0, 0, value, 0, 0, 0]


def _decode(frames: list[tuple[int, bytes]]) -> list[tuple[int, object]]:
    rx = can.Receiver(msg.DATA_TYPES.values())
    out = []
    for can_id, data in frames:
        transfer = rx.accept(0, can_id, data)
        if transfer is not None:
            out.append((transfer.data_type_id, msg.DECODERS[transfer.data_type_id](transfer.payload)))
    return out


def test_disarmed_node_ignores_zero_commands_and_arms_on_non_zero() -> None:
    node = _node()
    node.poll(0)
    _command(node, 1000, _six(0))
    node.poll(100_000)
    assert not node.armed and node.duty_raw == 0
    _command(node, 100_000, _six(4000))
    assert node.armed


def test_ramp_reaches_full_scale_in_a_quarter_second_at_the_default_rate() -> None:
    # GIVEN an armed node commanded to full forward WHEN polled every 1 ms THEN the duty rises 32.764 raw/ms
    node = _node()
    node.poll(0)
    _command(node, 0, _six(8191))
    duties = []
    for k in range(1, 300):
        _command(node, k * 1000, _six(8191), tid=k % 32)
        node.poll(k * 1000)
        duties.append(node.duty_raw)
    assert duties[0] == 32 and duties[9] == 327  # integer accumulator: 10 ms → 327.64 → 327
    assert all(b >= a for a, b in zip(duties, duties[1:]))
    first_full = duties.index(8191) + 1
    assert 250 <= first_full <= 251  # 8191 / 32764 s = 0.25 s


def test_ramp_accumulator_carries_fractions_between_polls() -> None:
    node = _node(ramp_rate_raw_per_s=1000)  # 1 raw per ms
    node.poll(0)
    _command(node, 0, _six(100))
    for k in range(1, 11):
        node.poll(k * 300)  # 0.3 raw per poll
    assert node.duty_raw == 3  # 3000 us → 3 raw, not 0


def test_timeout_sets_duty_zero_at_once_disarms_and_counts_once() -> None:
    # GIVEN an armed node at full duty WHEN no command for 0.5 s THEN duty 0 at once, one error
    node = _node()
    node.poll(0)
    _command(node, 0, _six(8191))
    for k in range(1, 300):
        _command(node, k * 1000, _six(8191), tid=k % 32)
        node.poll(k * 1000)
    last_cmd_us = 299_000
    node.poll(last_cmd_us + 499_999)
    assert node.duty_raw == 8191
    node.poll(last_cmd_us + 500_000)
    assert node.duty_raw == 0 and not node.armed
    for t in range(last_cmd_us + 500_001, last_cmd_us + 900_000, 50_000):
        node.poll(t)
    assert node.counters["timeouts"] == 1


def test_status_and_node_status_publications() -> None:
    # GIVEN a node started at t=0 WHEN polled every 10 ms for 2 s THEN 20 Status (10 Hz) and 2 NodeStatus (1 Hz)
    node = _node()
    frames = []
    for k in range(200):
        frames += node.poll(k * 10_000)
    decoded = _decode(frames)
    statuses = [m for t, m in decoded if t == 1034]
    node_statuses = [m for t, m in decoded if t == 341]
    assert len(statuses) == 20 and len(node_statuses) == 2
    assert decoded[0][0] == 1034 and decoded[1][0] == 341  # both due at start: Status first
    assert statuses[0] == msg.EscStatus(0, msg.float16_value(msg.float16_bits(14.8)), 0.0, 300.0, 0, 0, INDEX)
    assert [n.uptime_sec for n in node_statuses] == [0, 1]
    tids = [data[-1] & 0x1F for can_id, data in frames if (can_id >> 8) & 0xFFFF == 1034 and data[-1] & 0x80]
    assert tids == list(range(20))
    assert all(can_id == can.message_can_id(16, (can_id >> 8) & 0xFFFF, NODE_ID) for can_id, _ in frames)


def test_status_reports_duty_telemetry_and_error_count() -> None:
    node = _node()
    node.poll(0)
    _command(node, 0, _six(-8191))
    frames = []
    for k in range(1, 60):
        _command(node, k * 10_000, _six(-8191), tid=k % 32)
        frames += node.poll(k * 10_000)
    status = [m for t, m in _decode(frames) if t == 1034][-1]
    assert status.power_rating_pct == 100 and status.rpm == -4096
    assert status.current == pytest.approx(8.191, rel=1e-3)  # float16 of 8.191
    # timeout → WARNING and error_count 1
    frames = []
    for t in range(600_000, 2_200_000, 100_000):
        frames += node.poll(t)
    decoded = _decode(frames)
    assert [m for t, m in decoded if t == 1034][-1].error_count == 1
    assert [m for t, m in decoded if t == 341][-1].health == msg.HEALTH_WARNING


def test_bad_commands_are_counted_and_never_stick_the_node() -> None:
    node = _node(command_source_node_ids=(GATEWAY,))
    node.poll(0)
    _command(node, 0, _six(5000), source=99)  # unexpected source
    _command(node, 0, [1, 2], tid=1)  # too short for index 2
    _command(node, 0, _six(-8192), tid=2)  # the one int14 beyond −8191
    _command(node, 0, _six(100), source=NODE_ID)  # our own node ID
    node.on_frame(0, 0x123, b"\x00")  # standard frame
    node.on_frame(0, can.message_can_id(16, 1034, 21), b"\x00" * 7 + b"\xc0")  # another ESC's Status
    counters = node.counters
    assert (counters["unexpected_source"], counters["short_command"], counters["out_of_range"],
            counters["own_node"], counters["not_extended"], counters["not_subscribed"]) == (1, 1, 1, 2, 1, 1)
    for k in range(1, 400):
        node.poll(k * 1000)
    assert node.duty_raw == -8191  # the clamped command was applied
    node.poll(600_000)
    assert node.duty_raw == 0  # and the timeout still stops it


def test_fuzz_random_frames_between_commands_never_crash_or_stick_the_node() -> None:
    # GIVEN 50k random and mutated frames mixed with valid commands WHEN fed to a node
    # THEN no exception, the duty stays within ±8191, and once commands stop the timeout zeroes it
    import numpy as np

    rng = np.random.default_rng(7)
    node = _node()
    valid_id = can.message_can_id(16, 1030, GATEWAY)
    t_us = 0
    node.poll(0)
    for k in range(50_000):
        t_us += int(rng.integers(0, 200))
        pick = rng.random()
        if pick < 0.05:
            _command(node, t_us, [int(v) for v in rng.integers(-8192, 8192, 6)], tid=k % 32)
        elif pick < 0.5:
            data = bytes(rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8))
            node.on_frame(t_us, valid_id, data)
        else:
            node.on_frame(t_us, int(rng.integers(0, 1 << 32)), rng.bytes(int(rng.integers(0, 9))))
        if k % 10 == 0:
            node.poll(t_us)
            assert -8191 <= node.duty_raw <= 8191
    node.poll(t_us + 500_000)
    assert node.duty_raw == 0 and not node.armed
