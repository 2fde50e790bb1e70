#!/usr/bin/env python3
"""Turn the shared DroneCAN vectors (tests/vectors/*.json) into a C include for the host tests.

The C tests then need no JSON parser, and the JSON stays the one source both languages
read. Standard library only (the firmware builds from a fresh clone with Python 3.11+).

usage: vectors_to_c.py VECTOR_DIR OUT.inc
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

FRAME_DATA_MAX = 64  # CAN FD sized, so garbage vectors with long frames fit
STATUS_FIELDS = ("error_count", "voltage", "current", "temperature", "rpm", "power_rating_pct", "esc_index")
NODE_STATUS_FIELDS = ("uptime_sec", "health", "mode", "sub_mode", "vendor_specific_status_code")
FLOATS = ("voltage", "current", "temperature")


def num(value: str | int) -> int:
    return int(value, 16) if isinstance(value, str) else int(value)


def c_bytes(data: bytes) -> str:
    return "{" + ", ".join(f"0x{b:02x}" for b in data) + "}" if data else "{0}"


def c_string(text: str) -> str:
    return json.dumps(text)  # a JSON string literal is a valid C string literal for ASCII


def c_frame(can_id: str, data_hex: str) -> str:
    data = bytes.fromhex(data_hex)
    if len(data) > FRAME_DATA_MAX:
        raise SystemExit(f"vectors_to_c: frame of {len(data)} bytes")
    return f"{{0x{num(can_id):08x}u, {len(data)}u, {c_bytes(data)}}}"


def f32_bits_of(value: float | str) -> int:
    named = {"inf": float("inf"), "-inf": float("-inf"), "nan": float("nan"), "-nan": -float("nan")}
    v = named[value] if isinstance(value, str) else float(value)
    return struct.unpack("<I", struct.pack("<f", v))[0]


def float16_rows(doc: dict) -> list[str]:
    rows = []
    for case in doc["float16"]:
        decoded = case["decoded"]
        is_nan = isinstance(decoded, str) and decoded.endswith("nan")
        rows.append(
            f"    {{{c_string(case['name'])}, 0x{num(case['f32_bits']):08x}u, 0x{num(case['f16_bits']):04x}u, "
            f"0x{num(case['f16_saturated_bits']):04x}u, 0x{0 if is_nan else f32_bits_of(decoded):08x}u, {int(is_nan)}}},"
        )
    return rows


def message_fields(case: dict) -> tuple[list[int], list[int], list[int], list[int]]:
    """(cmd_in, cmd, in[7], out[7]) of one transfer case."""
    msg = case["message"]
    given = case.get("input") or msg
    if case["data_type_id"] == 1030:
        return [int(v) for v in given["cmd"]], [int(v) for v in msg["cmd"]], [], []
    if case["data_type_id"] == 1034:
        ins = [f32_bits_of(given[f]) if f in FLOATS else int(given[f]) for f in STATUS_FIELDS]
        if "f32_bits" in given:
            ins = [num(given["f32_bits"][f]) if f in FLOATS else v for f, v in zip(STATUS_FIELDS, ins)]
        outs = [num(msg["f16_bits"][f]) if f in FLOATS else int(msg[f]) for f in STATUS_FIELDS]
        return [], [], ins, outs
    return [], [], [int(given[f]) for f in NODE_STATUS_FIELDS], [int(msg[f]) for f in NODE_STATUS_FIELDS]


def transfer_rows(doc: dict) -> list[str]:
    rows = []
    for case in doc["transfers"]:
        cmd_in, cmd, ins, outs = message_fields(case)
        payload = bytes.fromhex(case["payload_hex"])
        frames = ", ".join(c_frame(f["can_id"], f["data_hex"]) for f in case["frames"])
        rows.append(
            f"    {{{c_string(case['name'])}, {case['data_type_id']}u, 0x{num(case['data_type_signature']):016x}ull, "
            f"0x{num(case['crc_seed']):04x}u, {case['priority']}u, {case['source_node_id']}u, {case['transfer_id']}u, "
            f"{len(payload)}u, {c_bytes(payload)}, {len(case['frames'])}u, {{{frames}}}, "
            f"{len(cmd_in)}u, {{{', '.join(map(str, cmd_in)) or '0'}}}, {len(cmd)}u, {{{', '.join(map(str, cmd)) or '0'}}}, "
            f"{{{', '.join(f'{v}ll' for v in ins) or '0'}}}, {{{', '.join(f'{v}ll' for v in outs) or '0'}}}}},"
        )
    return rows


def reassembly_rows(doc: dict) -> tuple[list[str], list[str]]:
    arrays, rows = [], []
    names = doc["counter_names"]
    for i, case in enumerate(doc["reassembly"]):
        frames = ",\n".join(f"    {{{f['t_us']}ull, {c_frame(f['can_id'], f['data_hex'])}}}" for f in case["frames"])
        arrays.append(f"static const vec_timed_frame reassembly_{i}_frames[] = {{\n{frames}\n}};")
        delivered = case["expect"]["transfers"]
        if delivered:
            items = ",\n".join(
                f"    {{{t['source_node_id']}u, {t['data_type_id']}u, {t['transfer_id']}u, "
                f"{len(bytes.fromhex(t['payload_hex']))}u, {c_bytes(bytes.fromhex(t['payload_hex']))}}}"
                for t in delivered
            )
            arrays.append(f"static const vec_delivery reassembly_{i}_transfers[] = {{\n{items}\n}};")
        counters = ", ".join(f"{case['expect']['counters'][n]}u" for n in names)
        subscribed = ", ".join(f"{s}u" for s in case["subscribed"])
        rows.append(
            f"    {{{c_string(case['name'])}, {case['own_node_id']}u, {len(case['subscribed'])}u, {{{subscribed}}}, "
            f"{len(case['frames'])}u, reassembly_{i}_frames, {case['end_us']}ull, {len(delivered)}u, "
            f"{f'reassembly_{i}_transfers' if delivered else 'NULL'}, {{{counters}}}}},"
        )
    return arrays, rows


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    vector_dir, out = Path(argv[1]), Path(argv[2])
    files = {name: vector_dir / f"{name}.json" for name in ("float16", "transfers", "reassembly")}
    lines = ["/* Generated by firmware_proto/tools/vectors_to_c.py from tests/vectors: do not edit. */"]
    if not all(p.is_file() for p in files.values()):
        lines.append("#define VEC_HAVE_VECTORS 0")
        out.write_text("\n".join(lines) + "\n")
        return 0
    docs = {name: json.loads(p.read_text()) for name, p in files.items()}
    crc = docs["transfers"]["crc_check"]
    arrays, reassembly = reassembly_rows(docs["reassembly"])
    lines += [
        "#define VEC_HAVE_VECTORS 1",
        f"#define VEC_CRC_CHECK_ASCII {c_string(crc['ascii'])}",
        f"#define VEC_CRC_CHECK 0x{num(crc['crc16']):04x}u",
        f"#define VEC_TRANSFER_TIMEOUT_US {docs['reassembly']['timeout_us']}ull",
        "static const char *const vec_counter_names[] = {"
        + ", ".join(c_string(n) for n in docs["reassembly"]["counter_names"])
        + "};",
        f"#define VEC_COUNTER_COUNT {len(docs['reassembly']['counter_names'])}u",
        "static const vec_float16 vec_float16_cases[] = {",
        *float16_rows(docs["float16"]),
        "};",
        "static const vec_transfer vec_transfer_cases[] = {",
        *transfer_rows(docs["transfers"]),
        "};",
        *arrays,
        "static const vec_reassembly vec_reassembly_cases[] = {",
        *reassembly,
        "};",
    ]
    out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
