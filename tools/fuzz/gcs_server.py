"""Fuzz the GCS microservices: raw UDP datagrams into a real GcsServer (``step``): parser,
signing guard, routing, heartbeat, commands, parameters, missions, FTP, manual control.

Two servers on loopback, one with signing on (flag bit 0 picks it: its inputs reach the
signature checks, unsigned ones the rejection path). The vehicle and parameter store
behind them are the GCS tests' small real ones (tests/gcs_support.py). The servers'
state carries over between inputs, as a real session's does.

Property: ``step`` never raises, and no service raises on a message (the server counts
that in ``handler_errors`` and keeps serving; for the fuzzer it is a crash).

    .venv/bin/python tools/fuzz/gcs_server.py -atheris_runs=50000
"""

from __future__ import annotations

import socket
import sys
import tempfile
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

sys.path.insert(0, str(harness.ROOT / "tests"))

with atheris.instrument_imports(include=harness.INSTRUMENTED):
    from cuv_hil.config import with_overrides
    from cuv_hil.mavlink.gcs.gcs_params import GcsParams
    from cuv_hil.mavlink.gcs.server import GcsServer
    from gcs_support import SimpleStore, SimpleVehicle, default_defs

_KEY_DIR = tempfile.TemporaryDirectory()
_KEY = Path(_KEY_DIR.name) / "gcs.key"
_KEY.write_text("fuzzing passphrase\n")


def _server(**overrides) -> GcsServer:
    vehicle = SimpleVehicle()
    params = with_overrides(GcsParams(), {"connection": "udpin:127.0.0.1:0", **overrides})
    return GcsServer(params, vehicle, SimpleStore(vehicle, default_defs()))


SERVERS = (_server(), _server(**{"signing.passphrase_file": str(_KEY)}))
SENDER = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
SENDER.setblocking(False)
_now_ns = 0


def _drain() -> None:
    while True:
        try:
            SENDER.recv(65536)
        except BlockingIOError:
            return


def test_one_input(data: bytes) -> None:
    """Input: flags (bit 0 the signed server, bit 1 checksums left as they are), then datagrams."""
    global _now_ns
    flags, items = harness.datagrams(data)
    server = SERVERS[flags & 1]
    errors = server.counters.handler_errors
    for datagram in items[:32]:
        if not flags & 2:
            datagram = harness.fix_checksums(datagram)
        if datagram:
            SENDER.sendto(datagram, ("127.0.0.1", server.local_port))
            server.link.wait(0.05)  # on loopback the datagram is readable at once
        _now_ns += 20_000_000  # 20 ms a datagram: timeouts and streams run too
        server.step(_now_ns)
    _drain()
    if server.counters.handler_errors != errors:
        raise AssertionError("a GCS service raised on a message (logged above)")


if __name__ == "__main__":
    harness.main("gcs_server", test_one_input)
