"""Fuzz the plant's side of the HIL link: raw UDP datagrams into the bridge while it waits
for a tick's answer (``PlantBridge.run_lockstep``): parser, actuator parsing, sanitising,
the PWM→DroneCAN gateway, the ESC nodes and the vehicle step behind them.

One plant serves the whole run (its state carries over between inputs; a crash
input is replayed on a fresh one by the regression tests). Each tick the harness sends the input's next datagram, then the real answer to the tick
(so the tick ends whatever the datagram was). Property: nothing raises, no hang,
the vehicle's state stays finite (garbage must not reach the physics), and the link's
fast codec parses each datagram it takes as pymavlink does (``harness.check_fast_codec``).

    .venv/bin/python tools/fuzz/hil_plant.py -atheris_runs=20000
"""

from __future__ import annotations

import math
import socket
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=harness.INSTRUMENTED):
    import cuv_hil.mavlink  # noqa: F401
    from pymavlink.dialects.v20 import common as mavlink2
    from cuv_hil.config import with_overrides
    from cuv_hil.mavlink import hil
    from cuv_hil.system import build_plant, load_run_config

CONFIG = with_overrides(load_run_config(), {"bridge.link": "udpin:127.0.0.1:0", "bridge.peer_timeout_s": 2.0})
A = CONFIG.autopilot
PACKER = mavlink2.MAVLink(None, srcSystem=A.system_id, srcComponent=A.component_id)
BRIDGE, _CLOSERS = build_plant(CONFIG)  # one plant for the whole run: building one takes ~60 ms
SENDER = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
SENDER.setblocking(False)


def _drain() -> None:
    while True:
        try:
            SENDER.recv(65536)
        except BlockingIOError:
            return


def test_one_input(data: bytes) -> None:
    """Input: flags (bit 1: checksums left as they are), then one datagram per tick."""
    flags, items = harness.datagrams(data)
    bridge = BRIDGE
    port = bridge.link.local_port
    for datagram in items[:8]:
        if not flags & 2:
            datagram = harness.fix_checksums(datagram)
        harness.check_fast_codec(datagram)
        time_usec = hil.t_ns_to_usec(bridge.t_ns)
        answer = hil.servo_output_raw(time_usec, (1500,) * 6).pack(PACKER)

        def peer_step(datagram=datagram, answer=answer) -> None:
            if datagram:
                SENDER.sendto(datagram, ("127.0.0.1", port))
            SENDER.sendto(answer, ("127.0.0.1", port))

        bridge.run_lockstep(bridge.t_ns + bridge.params.tick_ns, peer_step=peer_step)
        _drain()
    truth = bridge.vehicle.truth()
    if not all(math.isfinite(v) for v in (*truth.eta, *truth.nu)):
        raise AssertionError(f"non-finite vehicle state after peer garbage: {truth}")
    bridge.summary()


if __name__ == "__main__":
    harness.main("hil_plant", test_one_input)
