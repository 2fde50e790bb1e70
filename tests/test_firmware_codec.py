"""The firmware's C codec through ctypes: the shared vectors, and the Python codec as a
second opinion on random input (the C host tests read the same vectors under ASan/UBSan)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.esc import messages as msg
from cuv_hil.esc.dronecan import CAN_EFF_FLAG, Receiver, message_can_id, transfer_frames
from cuv_hil.esc.firmware import FirmwareCodec, library
from firmware_support import build_library

VECTORS = Path(__file__).parent / "vectors"


@pytest.fixture(scope="module", autouse=True)
def _firmware_built() -> None:
    build_library()


def _load(name: str) -> dict:
    return json.loads((VECTORS / f"{name}.json").read_text())


def _frames(items: list[dict]) -> list[tuple[int, bytes]]:
    return [(int(f["can_id"], 16), bytes.fromhex(f["data_hex"])) for f in items]


def test_raw_command_vectors_encode_to_the_same_frames() -> None:
    cases = [c for c in _load("transfers")["transfers"] if c["data_type_id"] == msg.RAW_COMMAND.data_type_id]
    codec = FirmwareCodec()
    for case in cases:
        got = codec.raw_command_frames(case["input"]["cmd"], priority=case["priority"],
                                       source_node_id=case["source_node_id"], transfer_id=case["transfer_id"])
        assert got == _frames(case["frames"]), case["name"]
    assert len(cases) > 20


def test_reassembly_vectors_give_the_same_transfers_and_counters() -> None:
    doc = _load("reassembly")
    for case in doc["reassembly"]:
        codec = FirmwareCodec(tuple(case["subscribed"]), case["own_node_id"])
        delivered = []
        for frame in case["frames"]:
            t = codec.accept(frame["t_us"], int(frame["can_id"], 16), bytes.fromhex(frame["data_hex"]))
            if t is not None:
                delivered.append({"source_node_id": t.source_node_id, "data_type_id": t.data_type_id,
                                  "transfer_id": t.transfer_id, "payload_hex": t.payload.hex()})
        codec.expire(case["end_us"])
        assert delivered == case["expect"]["transfers"], case["name"]
        assert codec.counters == case["expect"]["counters"], case["name"]
    assert list(codec.counters) == doc["counter_names"]


def _random_frames(rng: np.random.Generator, n: int) -> list[tuple[int, int, bytes]]:
    """(t_us, can_id, data): real transfers of all three types, cut, mutated and interleaved
    from a few sources, plus noise — so the receivers' state machines go everywhere."""
    out: list[tuple[int, int, bytes]] = []
    t_us = 0
    types = (msg.RAW_COMMAND, msg.ESC_STATUS, msg.NODE_STATUS)
    while len(out) < n:
        t_us += int(rng.integers(0, 400_000))
        if rng.random() < 0.7:
            kind = types[int(rng.integers(0, 3))]
            length = int(rng.integers(0, 40)) if kind is msg.RAW_COMMAND else int(rng.choice([kind.max_payload_bytes, 7, 15]))
            can_id = message_can_id(int(rng.integers(0, 32)), kind.data_type_id, int(rng.integers(1, 5)))
            for data in transfer_frames(rng.bytes(length), kind.crc_seed, int(rng.integers(0, 32))):
                if rng.random() < 0.1:
                    continue  # lost
                data = bytearray(data)
                if rng.random() < 0.1:
                    data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
                out.append((t_us, can_id, bytes(data)))
                if rng.random() < 0.05:
                    out.append((t_us, can_id, bytes(data)))  # repeated
                t_us += int(rng.integers(0, 300))
        else:
            can_id = int(rng.integers(0, 1 << 32)) if rng.random() < 0.3 else (
                CAN_EFF_FLAG | int(rng.integers(0, 1 << 29)))
            out.append((t_us, can_id, rng.bytes(int(rng.integers(0, 13)))))
    return out[:n]


def test_c_and_python_receivers_agree_on_random_traffic() -> None:
    # GIVEN the C and the Python receivers, subscribed to all three types, own node 3
    rng = np.random.default_rng(20261214)
    subscribed = (msg.RAW_COMMAND, msg.ESC_STATUS, msg.NODE_STATUS)
    python = Receiver(subscribed, own_node_id=3, known_type_ids=msg.DATA_TYPES)
    firmware = FirmwareCodec(tuple(t.data_type_id for t in subscribed), 3)
    # WHEN 20 000 seeded frames of cut, mutated and noisy traffic go into both
    delivered = 0
    for k, (t_us, can_id, data) in enumerate(_random_frames(rng, 20_000)):
        want, got = python.accept(t_us, can_id, data), firmware.accept(t_us, can_id, data)
        # THEN they deliver the same transfers frame by frame, and count the same drops
        assert got == want, f"frame {k}"
        delivered += want is not None
        if k % 97 == 0:
            python.expire(t_us)
            firmware.expire(t_us)
    assert firmware.counters == python.counters
    assert delivered > 1000 and all(v > 0 for k, v in python.counters.items() if k != "not_subscribed")


def test_float16_matches_the_python_codec_on_random_bit_patterns() -> None:
    # GIVEN 100 000 random float32 bit patterns (NaNs, infinities, subnormals included) and the edges
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 1 << 32, 100_000, dtype=np.uint64).tolist()
    bits += [0x477FF000, 0x477FEFFF, 0x33000000, 0x33000001, 0x387FF000, 0x3F801000, 0xBF801000, 0x7F800001]
    f16 = library().f16_from_f32
    # WHEN each goes through the firmware's and the Python codec's conversion
    mismatches = []
    for b in bits:
        value = struct.unpack("<f", struct.pack("<I", b))[0]
        if f16(value) != msg.float16_bits(value):
            mismatches.append(hex(b))
    # THEN the bits agree everywhere (signalling NaNs are quieted on the way: both give 0x7FFF)
    assert mismatches == []
