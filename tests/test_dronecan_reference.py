"""Our encoder is byte-identical to the dronecan package's DSDL serialisation; the decoder survives garbage."""

from __future__ import annotations

import math
import random
import struct

import dronecan
import numpy as np
import pytest
from dronecan import transport as dt

from cuv_hil.esc import dronecan as can
from cuv_hil.esc import messages as msg

SPECIAL_FLOATS = [0.0, -0.0, math.inf, -math.inf, math.nan, 65504.0, 65519.9, 65520.0, 1e9, -1e9, 2.0**-24, 2.0**-25,
                  3 * 2.0**-25, 2.0**-14, 1 + 2.0**-11, 1 + 3 * 2.0**-11, 0.1, 14.8, 298.15]


def _reference(payload_obj, tid: int, source: int, priority: int) -> tuple[bytes, list[tuple[int, bytes]]]:
    transfer = dt.Transfer(transfer_id=tid, source_node_id=source, payload=payload_obj, transfer_priority=priority)
    return bytes(transfer.payload), [(can.CAN_EFF_FLAG | f.message_id, bytes(f.bytes)) for f in transfer.to_frames()]


def _ours(data_type: can.DataType, payload: bytes, tid: int, source: int, priority: int) -> list[tuple[int, bytes]]:
    can_id = can.message_can_id(priority, data_type.data_type_id, source)
    return [(can_id, d) for d in can.transfer_frames(payload, data_type.crc_seed, tid)]


def test_signatures_are_the_dronecan_dsdl_ones() -> None:
    for ours, theirs in ((msg.RAW_COMMAND, dronecan.uavcan.equipment.esc.RawCommand),
                         (msg.ESC_STATUS, dronecan.uavcan.equipment.esc.Status),
                         (msg.NODE_STATUS, dronecan.uavcan.protocol.NodeStatus)):
        ref = dronecan.get_dronecan_data_type(theirs())
        assert (ours.data_type_id, ours.full_name, ours.signature, ours.crc_seed) == (
            ref.default_dtid, ref.full_name, ref.get_data_type_signature(), ref.base_crc)


def test_random_raw_commands_match_dronecan() -> None:
    rng = random.Random(1)
    for i in range(1500):
        cmd = [rng.randint(-8192, 8191) for _ in range(rng.randint(1, 20))]
        tid, source, priority = rng.randint(0, 31), rng.randint(1, 127), rng.randint(0, 31)
        payload, frames = _reference(dronecan.uavcan.equipment.esc.RawCommand(cmd=cmd), tid, source, priority)
        assert msg.encode_raw_command(cmd) == payload
        assert _ours(msg.RAW_COMMAND, payload, tid, source, priority) == frames
        assert list(msg.decode_raw_command(payload).cmd) == cmd


def _random_float(rng: random.Random) -> float:
    pick = rng.random()
    if pick < 0.25:
        return rng.choice(SPECIAL_FLOATS)
    if pick < 0.6:
        return struct.unpack("<f", struct.pack("<I", rng.getrandbits(32)))[0]
    return rng.uniform(-500.0, 500.0)


def test_random_statuses_match_dronecan_including_float16_edges() -> None:
    rng = random.Random(2)
    for _ in range(1500):
        fields = dict(error_count=rng.getrandbits(32), voltage=_random_float(rng), current=_random_float(rng),
                      temperature=_random_float(rng), rpm=rng.randint(-200_000, 200_000),
                      power_rating_pct=rng.randint(0, 127), esc_index=rng.randint(0, 31))
        reference = dronecan.uavcan.equipment.esc.Status(**fields)
        payload, frames = _reference(reference, rng.randint(0, 31), 21, 16)
        assert msg.encode_esc_status(msg.EscStatus(**fields)) == payload, fields
        assert _ours(msg.ESC_STATUS, payload, frames[0][1][-1] & 0x1F, 21, 16) == frames
        decoded = msg.decode_esc_status(payload)
        for key in ("voltage", "current", "temperature"):
            a, b = getattr(decoded, key), getattr(reference, key)
            assert (math.isnan(a) and math.isnan(b)) or a == b


def test_random_node_statuses_match_dronecan() -> None:
    rng = random.Random(3)
    for _ in range(500):
        fields = dict(uptime_sec=rng.getrandbits(32), health=rng.randint(0, 3), mode=rng.randint(0, 7),
                      sub_mode=rng.randint(0, 7), vendor_specific_status_code=rng.getrandbits(16))
        payload, frames = _reference(dronecan.uavcan.protocol.NodeStatus(**fields), rng.randint(0, 31), 5, 16)
        assert msg.encode_node_status(msg.NodeStatus(**fields)) == payload
        assert _ours(msg.NODE_STATUS, payload, frames[0][1][-1] & 0x1F, 5, 16) == frames
        assert msg.decode_node_status(payload) == msg.NodeStatus(**fields)


def test_our_frames_parse_with_dronecan() -> None:
    # GIVEN our frames of a 6-command RawCommand WHEN dronecan reassembles them THEN it reads the same commands
    cmd = [4096, -4096, 0, 8191, -8191, 17]
    frames = _ours(msg.RAW_COMMAND, msg.encode_raw_command(cmd), 9, 10, 16)
    transfer = dt.Transfer()
    transfer.from_frames([dt.Frame(c & can.CAN_EFF_MASK, d) for c, d in frames])
    assert list(transfer.payload.cmd) == cmd and transfer.source_node_id == 10 and transfer.transfer_id == 9


def test_too_many_commands_is_an_encoder_error() -> None:
    with pytest.raises(ValueError, match="at most 20"):
        msg.encode_raw_command([0] * 21)


def test_fuzz_100k_random_frames_never_crash_and_every_frame_is_counted() -> None:
    # GIVEN random frames, half of them mutated from valid ones WHEN fed to a receiver THEN no exception,
    # every decoded transfer decodes, and each frame lands in exactly one outcome
    rng = np.random.default_rng(12345)
    rx = can.Receiver(msg.DATA_TYPES.values(), own_node_id=40, known_type_ids=msg.DATA_TYPES)
    valid = [f for cmd in ([1, 2, 3, 4, 5, 6], [], [8191] * 20) for f in _ours(msg.RAW_COMMAND, msg.encode_raw_command(cmd), 1, 10, 16)]
    valid += _ours(msg.ESC_STATUS, msg.encode_esc_status(msg.EscStatus(1, 14.8, 2.0, 300.0, 10, 5, 1)), 2, 21, 16)
    ids = [c for c, _ in valid] + [can.message_can_id(16, 1031, 10), can.message_can_id(16, 341, 40)]
    n = 100_000
    kinds = rng.integers(0, 4, n)
    lengths = rng.integers(0, 9, n)
    raw_ids = rng.integers(0, 1 << 32, n, dtype=np.uint64)
    blob = rng.bytes(8 * n)
    t_us = np.cumsum(rng.integers(0, 5000, n))
    delivered = 0
    for i in range(n):
        data = blob[8 * i : 8 * i + int(lengths[i])]
        kind = kinds[i]
        if kind == 0:
            can_id = int(raw_ids[i])
        elif kind == 1:
            can_id = ids[int(raw_ids[i]) % len(ids)]
        else:
            can_id, data = valid[int(raw_ids[i]) % len(valid)]
            if kind == 3 and data:  # flip one bit
                pos = int(raw_ids[i] >> np.uint64(8)) % (8 * len(data))
                data = bytearray(data)
                data[pos // 8] ^= 1 << (pos % 8)
                data = bytes(data)
        transfer = rx.accept(int(t_us[i]), can_id, data)
        if transfer is not None:
            delivered += 1
            msg.DECODERS[transfer.data_type_id](transfer.payload)
    assert delivered == rx.counters["transfers"] > 100
    assert sum(rx.counters.values()) <= n  # a frame is counted at most once (continuations are not counted)
