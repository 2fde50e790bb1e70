"""Generate tests/vectors/*.json: DroneCAN transfers, float16 conversions and reassembly cases.

Deterministic (seeded); every transfer's payload and frames are checked against the
``dronecan`` package's own DSDL serialisation before anything is written, so the
vectors are a reference for the Python codec and the C firmware alike.

    .venv/bin/python tools/gen_vectors.py [--out tests/vectors] [--check]

``--check`` regenerates in memory and fails if the committed files differ.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import struct
import sys
from pathlib import Path
from typing import Any

import dronecan
from dronecan import transport as dt

from cuv_hil.esc import dronecan as can
from cuv_hil.esc import messages as msg

SEED = 20261214
PRIORITY = 16
OWN_NODE_ID = 40  # the receiver's own node ID in the reassembly cases
GATEWAY = 10  # a command source
ESC = 21  # a status source


def _hex(data: bytes) -> str:
    return bytes(data).hex()


def _f32_bits(value: float) -> str:
    return f"0x{struct.unpack('<I', struct.pack('<f', value))[0]:08x}"


def _frames_json(frames: list[tuple[int, bytes]]) -> list[dict[str, str]]:
    return [{"can_id": f"0x{can_id:08x}", "data_hex": _hex(data)} for can_id, data in frames]


def _dronecan_frames(payload_obj: Any, tid: int, source: int, priority: int) -> tuple[bytes, list[tuple[int, bytes]]]:
    transfer = dt.Transfer(transfer_id=tid, source_node_id=source, payload=payload_obj, transfer_priority=priority)
    payload = bytes(transfer.payload or b"")
    if not payload:  # the package skips empty payloads; an empty transfer is one frame with a tail byte
        return payload, [(can.CAN_EFF_FLAG | transfer.message_id, bytes((0xC0 | tid,)))]
    return payload, [(can.CAN_EFF_FLAG | f.message_id, bytes(f.bytes)) for f in transfer.to_frames()]


# --------------------------------------------------------------------------- transfers


def _transfer(name: str, data_type: can.DataType, payload: bytes, reference: Any, message: dict, *,
              source: int, tid: int, priority: int = PRIORITY, inputs: dict | None = None) -> dict:
    ref_payload, ref_frames = _dronecan_frames(reference, tid, source, priority)
    frames = [(can.message_can_id(priority, data_type.data_type_id, source), d)
              for d in can.transfer_frames(payload, data_type.crc_seed, tid)]
    if ref_payload != payload or ref_frames != frames:
        raise SystemExit(f"{name}: our encoding differs from the dronecan package's")
    out = {
        "name": name,
        "data_type_id": data_type.data_type_id,
        "data_type_name": data_type.full_name,
        "data_type_signature": f"0x{data_type.signature:016x}",
        "crc_seed": f"0x{data_type.crc_seed:04x}",
        "priority": priority,
        "source_node_id": source,
        "transfer_id": tid,
        "payload_hex": _hex(payload),
    }
    if inputs is not None:
        out["input"] = inputs
    out["message"] = message
    out["frames"] = _frames_json(frames)
    return out


def _raw(name: str, cmd: list[int], rng: random.Random | None = None, *, tid: int = 0, source: int = GATEWAY,
         priority: int = PRIORITY) -> dict:
    payload = msg.encode_raw_command(cmd)
    decoded = list(msg.decode_raw_command(payload).cmd)
    reference = dronecan.uavcan.equipment.esc.RawCommand(cmd=cmd)
    return _transfer(name, msg.RAW_COMMAND, payload, reference, {"cmd": decoded}, source=source, tid=tid,
                     priority=priority, inputs={"cmd": cmd})


def _status(name: str, fields: dict, *, tid: int = 0, source: int = ESC) -> dict:
    payload = msg.encode_esc_status(msg.EscStatus(**fields))
    decoded = msg.decode_esc_status(payload)
    reference = dronecan.uavcan.equipment.esc.Status(**fields)
    inputs = {k: msg.float_repr(v) if isinstance(v, float) else v for k, v in fields.items()}
    inputs["f32_bits"] = {k: _f32_bits(fields[k]) for k in ("voltage", "current", "temperature")}
    message = {
        "error_count": decoded.error_count,
        "voltage": msg.float_repr(decoded.voltage),
        "current": msg.float_repr(decoded.current),
        "temperature": msg.float_repr(decoded.temperature),
        "rpm": decoded.rpm,
        "power_rating_pct": decoded.power_rating_pct,
        "esc_index": decoded.esc_index,
        "f16_bits": {k: f"0x{msg.float16_saturated(fields[k]):04x}" for k in ("voltage", "current", "temperature")},
    }
    return _transfer(name, msg.ESC_STATUS, payload, reference, message, source=source, tid=tid, inputs=inputs)


def _node_status(name: str, fields: dict, *, tid: int = 0, source: int = ESC) -> dict:
    payload = msg.encode_node_status(msg.NodeStatus(**fields))
    reference = dronecan.uavcan.protocol.NodeStatus(**fields)
    return _transfer(name, msg.NODE_STATUS, payload, reference, dict(fields), source=source, tid=tid)


def _status_fields(**over: Any) -> dict:
    base = dict(error_count=0, voltage=14.8, current=3.25, temperature=298.15, rpm=1500, power_rating_pct=50, esc_index=2)
    base.update(over)
    return base


F16_EDGES = {
    "zero": 0.0, "neg_zero": -0.0, "one": 1.0, "max_normal": 65504.0, "above_max": 65519.0, "tie_to_inf": 65520.0,
    "huge": 1e9, "inf": math.inf, "neg_inf": -math.inf, "nan": math.nan, "neg_nan": -math.nan,
    "min_normal": 2.0**-14, "max_subnormal": 2.0**-14 - 2.0**-24, "min_subnormal": 2.0**-24,
    "half_min_subnormal": 2.0**-25, "below_half_min_subnormal": 2.0**-26, "tie_subnormal": 3 * 2.0**-25,
    "tie_even_down": 1 + 2.0**-11, "tie_odd_up": 1 + 3 * 2.0**-11, "just_below_tie": 1 + 2.0**-11 - 2.0**-23,
    "negative_tie": -(1 + 2.0**-11), "pi": math.pi, "f32_rounding": 0.1, "kelvin": 373.15,
}


def transfers(rng: random.Random) -> list[dict]:
    out = [
        _raw("raw_empty", []),
        _raw("raw_one", [1234]),
        _raw("raw_four_single_frame", [1, -1, 8191, -8191]),
        _raw("raw_five_two_frames", [100, -200, 300, -400, 500]),
        _raw("raw_six_typical", [4096, -4096, 0, 8191, -8191, 123]),
        _raw("raw_limits", [8191, -8191, -8192, 0, -1, 1]),
        _raw("raw_saturated_inputs", [9000, -9000, 20000, -20000, 8192, -8193]),
        _raw("raw_twenty", [rng.randint(-8192, 8191) for _ in range(20)]),
        _raw("raw_priority_0_node_1", [1, 2, 3, 4, 5, 6], priority=0, source=1),
        _raw("raw_priority_31_node_127", [1, 2, 3, 4, 5, 6], priority=31, source=127),
    ]
    out += [_raw(f"raw_tid_wrap_{tid}", [7, 7, 7, 7, 7, 7], tid=tid) for tid in (30, 31, 0)]
    out += [_raw(f"raw_random_{i}", [rng.randint(-8192, 8191) for _ in range(rng.randint(0, 20))], tid=rng.randint(0, 31))
            for i in range(24)]

    out.append(_status("status_typical", _status_fields()))
    for key, value in F16_EDGES.items():
        out.append(_status(f"status_f16_{key}", _status_fields(voltage=value, current=-value, temperature=value)))
    out += [
        _status("status_rpm_max", _status_fields(rpm=131071)),
        _status("status_rpm_min_plus_one", _status_fields(rpm=-131071)),
        _status("status_rpm_min", _status_fields(rpm=-131072)),
        _status("status_rpm_saturated", _status_fields(rpm=500000)),
        _status("status_counts_at_limits", _status_fields(error_count=0xFFFFFFFF, power_rating_pct=127, esc_index=31)),
        _status("status_power_saturated", _status_fields(power_rating_pct=200, esc_index=5)),
        _status("status_zeros", _status_fields(error_count=0, voltage=0.0, current=0.0, temperature=0.0, rpm=0,
                                               power_rating_pct=0, esc_index=0)),
    ]
    for i in range(16):
        out.append(_status(f"status_random_{i}", dict(
            error_count=rng.getrandbits(32), voltage=rng.uniform(0, 30), current=rng.uniform(-50, 50),
            temperature=rng.uniform(250, 400), rpm=rng.randint(-131072, 131071), power_rating_pct=rng.randint(0, 127),
            esc_index=rng.randint(0, 31)), tid=rng.randint(0, 31)))

    out += [
        _node_status("node_status_typical", dict(uptime_sec=12, health=0, mode=0, sub_mode=0, vendor_specific_status_code=0)),
        _node_status("node_status_warning", dict(uptime_sec=3600, health=1, mode=0, sub_mode=0, vendor_specific_status_code=0)),
        _node_status("node_status_limits", dict(uptime_sec=0xFFFFFFFF, health=3, mode=7, sub_mode=7,
                                                 vendor_specific_status_code=0xFFFF), tid=31),
    ]
    out += [_node_status(f"node_status_random_{i}", dict(
        uptime_sec=rng.getrandbits(32), health=rng.randint(0, 3), mode=rng.randint(0, 7), sub_mode=rng.randint(0, 7),
        vendor_specific_status_code=rng.getrandbits(16)), tid=rng.randint(0, 31), source=rng.randint(1, 127))
        for i in range(6)]
    return out


def float16_table(rng: random.Random) -> list[dict]:
    values = list(F16_EDGES.items())
    values += [(f"random_{i}", struct.unpack("<f", struct.pack("<I", rng.getrandbits(32)))[0]) for i in range(40)]
    values += [(f"random_small_{i}", rng.uniform(-1e-4, 1e-4)) for i in range(20)]
    out = []
    for name, value in values:
        bits = msg.float16_bits(value)
        reference = dt.f16_from_f32(value)
        if bits != reference:
            raise SystemExit(f"float16 {name}: ours 0x{bits:04x}, dronecan 0x{reference:04x}")
        out.append({"name": name, "f32_bits": _f32_bits(value), "f16_bits": f"0x{bits:04x}",
                    "f16_saturated_bits": f"0x{msg.float16_saturated(value):04x}",
                    "decoded": msg.float_repr(msg.float16_value(bits))})
    return out


# --------------------------------------------------------------------------- reassembly


def _tx(data_type: can.DataType, payload: bytes, *, source: int, tid: int) -> list[tuple[int, bytes]]:
    can_id = can.message_can_id(PRIORITY, data_type.data_type_id, source)
    return [(can_id, d) for d in can.transfer_frames(payload, data_type.crc_seed, tid)]


SIX = msg.encode_raw_command([1000, -1000, 2000, -2000, 3000, -3000])
STATUS = msg.encode_esc_status(msg.EscStatus(**_status_fields()))
NODE = msg.encode_node_status(msg.NodeStatus(5, 0, 0, 0, 0))
TWENTY = msg.encode_raw_command(list(range(-10, 10)))


def _case(name: str, timed: list[tuple[int, int, bytes]], *, end_us: int | None = None,
          subscribed: tuple[int, ...] = (1030, 1034, 341), own: int = OWN_NODE_ID, note: str = "") -> dict:
    receiver = can.Receiver([msg.DATA_TYPES[i] for i in subscribed], own_node_id=own,
                            known_type_ids=msg.DATA_TYPES)
    delivered = []
    for t_us, can_id, data in timed:
        transfer = receiver.accept(t_us, can_id, data)
        if transfer is not None:
            delivered.append({"source_node_id": transfer.source_node_id, "data_type_id": transfer.data_type_id,
                              "transfer_id": transfer.transfer_id, "payload_hex": _hex(transfer.payload)})
    end_us = end_us if end_us is not None else (timed[-1][0] if timed else 0)
    receiver.expire(end_us)
    return {
        "name": name,
        "note": note,
        "own_node_id": own,
        "subscribed": list(subscribed),
        "frames": [{"t_us": t, "can_id": f"0x{c:08x}", "data_hex": _hex(d)} for t, c, d in timed],
        "end_us": end_us,
        "expect": {"transfers": delivered, "counters": dict(receiver.counters)},
    }


def _at(frames: list[tuple[int, bytes]], t0_us: int = 0, step_us: int = 100) -> list[tuple[int, int, bytes]]:
    return [(t0_us + i * step_us, c, d) for i, (c, d) in enumerate(frames)]


def _with_data(frame: tuple[int, bytes], data: bytes) -> tuple[int, bytes]:
    return frame[0], data


def reassembly() -> list[dict]:
    raw = _tx(msg.RAW_COMMAND, SIX, source=GATEWAY, tid=3)
    st = _tx(msg.ESC_STATUS, STATUS, source=ESC, tid=7)
    st_next = _tx(msg.ESC_STATUS, STATUS, source=ESC, tid=8)
    node = _tx(msg.NODE_STATUS, NODE, source=ESC, tid=0)
    twenty = _tx(msg.RAW_COMMAND, TWENTY, source=GATEWAY, tid=5)
    bad_crc = [raw[0], _with_data(raw[1], bytes((raw[1][1][0] ^ 0x01,)) + raw[1][1][1:])]
    crc_byte = [_with_data(raw[0], bytes((raw[0][1][0] ^ 0x80,)) + raw[0][1][1:]), raw[1]]
    toggled_single = [_with_data(node[0], node[0][1][:-1] + bytes((node[0][1][-1] | 0x20,)))]
    toggled_start = [_with_data(st[0], st[0][1][:-1] + bytes((st[0][1][-1] | 0x20,)))] + st[1:]
    oversize = _tx(msg.RAW_COMMAND, bytes(range(36)), source=GATEWAY, tid=1)
    node_oversize = _tx(msg.NODE_STATUS, bytes(8), source=ESC, tid=1)
    short_start = [_with_data(st[0], st[0][1][:5] + st[0][1][-1:])] + st[1:]
    short_middle = [st[0], _with_data(st[1], st[1][1][:4] + st[1][1][-1:]), st[2]]
    wrong_tid = [st[0], _with_data(st[1], st[1][1][:-1] + bytes(((st[1][1][-1] & 0xE0) | 9,))), st[1], st[2]]
    service = (can.CAN_EFF_FLAG | (PRIORITY << 24) | (1 << 16) | (1 << 15) | (ESC << 8) | 0x80 | GATEWAY, bytes((0xC0,)))
    anonymous = (can.CAN_EFF_FLAG | (PRIORITY << 24) | (0x1234 << 10) | (1 << 8), bytes((1, 2, 0xC0)))
    unknown = _tx(can.DataType(1031, "x", 0x1234, 7, lambda n: True), b"\x01\x02", source=GATEWAY, tid=0)
    own = _tx(msg.RAW_COMMAND, SIX, source=OWN_NODE_ID, tid=0)
    st_other = _tx(msg.ESC_STATUS, STATUS, source=ESC + 1, tid=2)
    return [
        _case("good_single_and_multi", _at(node + raw + st), note="one NodeStatus, one RawCommand, one Status"),
        _case("good_twenty_commands", _at(twenty)),
        _case("tid_wrap_31_to_0", _at(_tx(msg.RAW_COMMAND, SIX, source=GATEWAY, tid=31)
                                      + _tx(msg.RAW_COMMAND, SIX, source=GATEWAY, tid=0))),
        _case("empty_raw_command", _at(_tx(msg.RAW_COMMAND, b"", source=GATEWAY, tid=4)),
              note="an empty command array: one frame holding only the tail byte"),
        _case("interleaved_sources", _at([st[0], st_other[0], st[1], st_other[1], st[2], st_other[2]]),
              note="two nodes' multi-frame transfers interleaved: both complete"),
        _case("wrong_crc_payload_bit", _at(bad_crc)),
        _case("wrong_crc_field", _at(crc_byte)),
        _case("missing_middle_frame", _at([st[0], st[2]]), note="the last frame carries the wrong toggle"),
        _case("missing_two_frames", _at([twenty[0], twenty[3], twenty[4], twenty[5]]),
              note="toggles line up again; the CRC catches it"),
        _case("missing_last_frame", _at(st[:2]), end_us=3_000_000, note="never completes: timed out at end_us"),
        _case("out_of_order", _at([st[0], st[2], st[1]])),
        _case("wrong_toggle_single", _at(toggled_single)),
        _case("wrong_toggle_start", _at(toggled_start)),
        _case("repeated_frame", _at([st[0], st[1], st[1], st[2]])),
        _case("unknown_data_type", _at(unknown)),
        _case("not_subscribed", _at(st + node), subscribed=(1030,), note="an ESC node's view of another ESC's Status"),
        _case("oversize_raw_command", _at(oversize)),
        _case("oversize_node_status", _at(node_oversize)),
        _case("own_node_id", _at(own + raw)),
        _case("start_during_transfer", _at([st[0], st[1]] + st_next), note="the new transfer replaces the old one"),
        _case("not_extended", [(0, 0x123, bytes((1, 2, 0xC0))), (100, can.CAN_EFF_FLAG | can.CAN_RTR_FLAG | raw[0][0], b""),
                               (200, can.CAN_EFF_FLAG | can.CAN_ERR_FLAG | 0x1, bytes(8))]),
        _case("dlc_zero", [(0, node[0][0], b"")] + _at(node, 100)),
        _case("can_fd_frame", [(0, raw[0][0], raw[0][1] + bytes(4))] + _at(raw, 100),
              note="12 data bytes: classic CAN only"),
        _case("short_start_frame", _at(short_start)),
        _case("short_middle_frame", _at(short_middle)),
        _case("status_in_one_frame", _at(_tx(msg.ESC_STATUS, STATUS[:7], source=ESC, tid=1)),
              note="a payload length the type cannot have"),
        _case("raw_command_bad_length", _at(_tx(msg.RAW_COMMAND, b"\x01\x02\x03", source=GATEWAY, tid=1)),
              note="3 bytes = one int14 and 10 bits: not a whole tail array"),
        _case("continuation_without_start", _at(st[1:])),
        _case("wrong_transfer_id_mid_transfer", _at(wrong_tid)),
        _case("timeout_then_continuation", [(0, *st[0]), (2_000_001, *st[1]), (2_000_101, *st[2])]),
        _case("just_inside_timeout", [(0, *st[0]), (1_000_000, *st[1]), (2_000_000, *st[2])]),
        _case("service_and_anonymous_ignored", _at([service, anonymous] + node)),
    ]


def generate() -> dict[str, Any]:
    rng = random.Random(SEED)
    return {
        "transfers.json": {
            "crc_check": {"ascii": "123456789", "crc16": f"0x{can.crc16_ccitt(b'123456789'):04x}"},
            "transfers": transfers(rng),
        },
        "float16.json": {"float16": float16_table(rng)},
        "reassembly.json": {"timeout_us": can.TRANSFER_TIMEOUT_US, "counter_names": list(can.COUNTER_NAMES),
                            "reassembly": reassembly()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "tests" / "vectors")
    parser.add_argument("--check", action="store_true", help="fail if the files on disk differ")
    args = parser.parse_args()
    stale = []
    for name, content in generate().items():
        text = json.dumps(content, indent=1, allow_nan=False) + "\n"
        path = args.out / name
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
    if stale:
        print(f"stale vectors: {', '.join(stale)}; run tools/gen_vectors.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
