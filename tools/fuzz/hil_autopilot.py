"""Fuzz the autopilot's side of the HIL link: raw UDP datagrams into a real Link, through
``AutopilotProcess.serve_once`` (parser, HilDecoder, the navigator's EKF, modes, the answer).

Property: nothing raises (a peer's garbage is counted and dropped), no hang, and the
link's fast codec parses each datagram it takes as pymavlink does (``harness.check_fast_codec``).
Each input gets a fresh process (and navigator) on the same socket, so an input's
outcome does not depend on the ones before it.

    .venv/bin/python tools/fuzz/hil_autopilot.py -atheris_runs=100000
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=harness.INSTRUMENTED):
    from cuv_hil.autopilot.modes import Mode
    from cuv_hil.autopilot.process import AutopilotProcess
    from cuv_hil.config import with_overrides
    from cuv_hil.mavlink import hil
    from cuv_hil.mavlink.connection import Link
    from cuv_hil.system import build_navigator, load_run_config

CONFIG = with_overrides(load_run_config(), {"autopilot.link": "udpin:127.0.0.1:0"}).autopilot
LINK = Link(CONFIG.link, name="fuzz autopilot", source_system=CONFIG.system_id,
            source_component=CONFIG.component_id, peer=(CONFIG.plant_system_id, CONFIG.plant_component_id))
SENDER = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
SENDER.setblocking(False)
MODES = list(Mode)


def _drain() -> None:
    while True:
        try:
            SENDER.recv(65536)
        except BlockingIOError:
            return


def test_one_input(data: bytes) -> None:
    """Input: flags (bit 0 perfect sensors, bit 1 checksums left as they are, bits 2-4 a
    mode requested after the first datagram), then datagrams (see harness.datagrams)."""
    flags, items = harness.datagrams(data)
    perfect = bool(flags & 1)
    params = CONFIG.model_copy(update={"perfect_sensors": perfect}) if perfect != CONFIG.perfect_sensors else CONFIG
    process = AutopilotProcess(params, link=LINK, navigator=build_navigator(params.navigation, params.estimator))
    mode = (flags >> 2) & 7
    for n, datagram in enumerate(items[:32]):
        if n == 1 and mode < len(MODES):
            process.request_mode(MODES[mode])
        if not flags & 2:
            datagram = harness.fix_checksums(datagram)
        harness.check_fast_codec(datagram)
        if datagram:
            SENDER.sendto(datagram, ("127.0.0.1", LINK.local_port))
            process.serve_once(0.05)  # on loopback the datagram is readable at once
    process.summary()
    _drain()


if __name__ == "__main__":
    harness.main("hil_autopilot", test_one_input)
