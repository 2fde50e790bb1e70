"""The Python DroneCAN codec against the shared vectors (tests/vectors/, also read by the C tests)."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from cuv_hil.esc import dronecan as can
from cuv_hil.esc import messages as msg

VECTORS = Path(__file__).parent / "vectors"
ROOT = Path(__file__).parent.parent
TRANSFERS = json.loads((VECTORS / "transfers.json").read_text())
FLOAT16 = json.loads((VECTORS / "float16.json").read_text())["float16"]
REASSEMBLY = json.loads((VECTORS / "reassembly.json").read_text())


def _float(value: float | str) -> float:
    return float(value)  # "nan", "inf", "-inf" parse too


def _f32(bits: str) -> float:
    return struct.unpack("<f", struct.pack("<I", int(bits, 16)))[0]


def _frames(transfer: dict) -> list[tuple[int, bytes]]:
    return [(int(f["can_id"], 16), bytes.fromhex(f["data_hex"])) for f in transfer["frames"]]


def _encode(transfer: dict) -> bytes:
    given = transfer.get("input", {})
    if transfer["data_type_id"] == 1030:
        return msg.encode_raw_command(given["cmd"])
    if transfer["data_type_id"] == 1034:
        fields = {k: v for k, v in given.items() if k != "f32_bits"}
        fields.update({k: _f32(bits) for k, bits in given["f32_bits"].items()})
        return msg.encode_esc_status(msg.EscStatus(**fields))
    return msg.encode_node_status(msg.NodeStatus(**transfer["message"]))


def test_the_vectors_are_what_the_generator_makes() -> None:
    # GIVEN the committed vector files WHEN regenerated THEN nothing differs
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_vectors.py"), "--check"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_crc_check_value() -> None:
    assert can.crc16_ccitt(b"123456789") == int(TRANSFERS["crc_check"]["crc16"], 16) == 0x29B1


@pytest.mark.parametrize("transfer", TRANSFERS["transfers"], ids=lambda t: t["name"])
def test_transfer_encodes_to_the_vector_payload_and_frames(transfer: dict) -> None:
    data_type = msg.DATA_TYPES[transfer["data_type_id"]]
    assert f"0x{data_type.signature:016x}" == transfer["data_type_signature"]
    assert f"0x{data_type.crc_seed:04x}" == transfer["crc_seed"]
    payload = _encode(transfer)
    assert payload.hex() == transfer["payload_hex"]
    tx = can.Transmitter(transfer["source_node_id"], transfer["priority"])
    for _ in range(transfer["transfer_id"]):
        tx.frames(data_type, payload)
    assert tx.frames(data_type, payload) == _frames(transfer)


@pytest.mark.parametrize("transfer", TRANSFERS["transfers"], ids=lambda t: t["name"])
def test_transfer_frames_reassemble_and_decode_to_the_message(transfer: dict) -> None:
    rx = can.Receiver(msg.DATA_TYPES.values(), own_node_id=None)
    results = [rx.accept(100 * i, can_id, data) for i, (can_id, data) in enumerate(_frames(transfer))]
    assert all(r is None for r in results[:-1])
    got = results[-1]
    assert got is not None and got.payload.hex() == transfer["payload_hex"]
    assert (got.source_node_id, got.transfer_id, got.priority) == (
        transfer["source_node_id"], transfer["transfer_id"], transfer["priority"])
    decoded = msg.DECODERS[transfer["data_type_id"]](got.payload)
    expected = transfer["message"]
    if transfer["data_type_id"] == 1030:
        assert list(decoded.cmd) == expected["cmd"]
    elif transfer["data_type_id"] == 341:
        assert decoded == msg.NodeStatus(**expected)
    else:
        for key in ("error_count", "rpm", "power_rating_pct", "esc_index"):
            assert getattr(decoded, key) == expected[key]
        for key in ("voltage", "current", "temperature"):
            want, have = _float(expected[key]), getattr(decoded, key)
            assert (math.isnan(want) and math.isnan(have)) or want == have


@pytest.mark.parametrize("case", FLOAT16, ids=lambda c: c["name"])
def test_float16_conversions(case: dict) -> None:
    value = _f32(case["f32_bits"])
    assert f"0x{msg.float16_bits(value):04x}" == case["f16_bits"]
    assert f"0x{msg.float16_saturated(value):04x}" == case["f16_saturated_bits"]
    decoded, want = msg.float16_value(int(case["f16_bits"], 16)), _float(case["decoded"])
    assert (math.isnan(want) and math.isnan(decoded)) or decoded == want


@pytest.mark.parametrize("case", REASSEMBLY["reassembly"], ids=lambda c: c["name"])
def test_reassembly_case(case: dict) -> None:
    # GIVEN a receiver as the case configures it WHEN the frames arrive THEN the same transfers and counters
    rx = can.Receiver([msg.DATA_TYPES[i] for i in case["subscribed"]], own_node_id=case["own_node_id"],
                      known_type_ids=msg.DATA_TYPES)
    delivered = []
    for frame in case["frames"]:
        got = rx.accept(frame["t_us"], int(frame["can_id"], 16), bytes.fromhex(frame["data_hex"]))
        if got is not None:
            delivered.append({"source_node_id": got.source_node_id, "data_type_id": got.data_type_id,
                              "transfer_id": got.transfer_id, "payload_hex": got.payload.hex()})
    rx.expire(case["end_us"])
    assert delivered == case["expect"]["transfers"]
    assert rx.counters == case["expect"]["counters"]


def test_counter_names_are_the_documented_ones() -> None:
    readme = (VECTORS / "README.md").read_text()
    assert REASSEMBLY["counter_names"] == list(can.COUNTER_NAMES)
    assert all(f"`{name}`" in readme for name in can.COUNTER_NAMES)


def test_every_error_counter_is_exercised_by_some_case() -> None:
    hit = {k for case in REASSEMBLY["reassembly"] for k, v in case["expect"]["counters"].items() if v}
    assert set(can.COUNTER_NAMES) <= hit


def test_a_publisher_cuts_every_payload_as_message_frames_does() -> None:
    # the publisher writes the 2- and 3-frame cases out; every length up to the longest type, every transfer ID
    import random

    from cuv_hil.esc.dronecan import Publisher, message_frames

    rng = random.Random(5)
    for n_bytes in range(36):
        for tid in range(32):
            publisher = Publisher(0x9004060A, 0x1234)
            publisher.next_transfer_id = tid
            payload = bytes(rng.randrange(256) for _ in range(n_bytes))
            assert publisher.frames(payload) == message_frames(0x9004060A, payload, 0x1234, tid), (n_bytes, tid)
            assert publisher.frames(bytearray(payload)) == message_frames(0x9004060A, payload, 0x1234, (tid + 1) % 32)
