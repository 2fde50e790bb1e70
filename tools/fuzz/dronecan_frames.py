"""Fuzz the DroneCAN side: CAN frames into the transfer Receiver, the payload decoders
(``cuv_hil.esc.messages``), and the ESC node's ``on_frame``/``poll`` — differentially, the
Python node against the compiled C firmware (``firmware_proto/build/libescfw.so``, when
built: ``make -C firmware_proto``), which must agree frame for frame and counter for counter.

Property: nothing raises on wire input; every transfer the receiver delivers decodes; both
nodes send the same frames and hold the same duty and counters.

    .venv/bin/python tools/fuzz/dronecan_frames.py -atheris_runs=200000
"""

from __future__ import annotations

import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=harness.INSTRUMENTED):
    from cuv_hil.esc.dronecan import Receiver
    from cuv_hil.esc.firmware import LIBRARY_PATH, FirmwareEscNode
    from cuv_hil.esc.messages import DATA_TYPES, DECODERS
    from cuv_hil.esc.node import EscNode
    from cuv_hil.esc.params import EscNodeParams

NODE_ID = 21
CONFIGS = (EscNodeParams(), EscNodeParams(command_timeout_us=250_000, command_source_node_ids=(10,)))
FIRMWARE = LIBRARY_PATH.exists()


def telemetry(duty_raw: int) -> tuple[float, float, float, int]:
    return (14.8, abs(duty_raw) / 1000.0, 25.0, duty_raw * 3)


def frames(data: bytes):
    """Input after the flags byte: records of (dt byte: dt = b² × 40 µs, can_id u32 LE, len, data)."""
    pos, t_us = 1, 0
    while pos + 6 <= len(data):
        t_us += data[pos] ** 2 * 40
        can_id = int.from_bytes(data[pos + 1 : pos + 5], "little")
        n = data[pos + 5]
        yield t_us, can_id, data[pos + 6 : pos + 6 + min(n, 15)]
        pos += 6 + min(n, 15)


def test_one_input(data: bytes) -> None:
    """Input: flags (bit 0 config with an allow-list, bits 1-3 the node's ESC index), then frames."""
    flags = data[0] if data else 0
    config = CONFIGS[flags & 1]
    esc_index = (flags >> 1) & 7
    rx = Receiver(DATA_TYPES.values(), own_node_id=NODE_ID)
    nodes = [EscNode(config, esc_index, NODE_ID, telemetry, 0)]
    if FIRMWARE:
        nodes.append(FirmwareEscNode(config, esc_index, NODE_ID, telemetry, 0))
    for t_us, can_id, payload in frames(data):
        transfer = rx.accept(t_us, can_id, payload)
        if transfer is not None:
            DECODERS[transfer.data_type_id](transfer.payload)
        sent = []
        for node in nodes:
            node.on_frame(t_us, can_id, payload)
            sent.append((node.poll(t_us), node.duty_raw))
        if sent.count(sent[0]) != len(sent):
            raise AssertionError(f"Python and C nodes differ at t={t_us} us: {sent}")
    if len(nodes) == 2 and nodes[0].counters != nodes[1].counters:
        raise AssertionError(f"counters differ: {nodes[0].counters} vs {nodes[1].counters}")


if __name__ == "__main__":
    harness.main("dronecan_frames", test_one_input)
