"""No socket of a run listens beyond loopback unless configured: the bound address of every
socket `cuv-hil run` opens (launcher and children), read from /proc."""

from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _socket_inodes(pid: int) -> set[str]:
    out = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                out.add(target[8:-1])
    except OSError:
        pass
    return out


def _bound(inodes: set[str]) -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of the inet sockets among ``inodes`` that have an address."""
    found = []
    for proto in ("udp", "tcp", "udp6", "tcp6"):
        for line in Path(f"/proc/net/{proto}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            host_hex, port_hex = fields[1].split(":")
            raw = bytes.fromhex(host_hex)
            # /proc/net prints each 32-bit word in host (little-endian) order
            addr = ipaddress.ip_address(b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4)))
            found.append((proto, str(addr), int(port_hex, 16)))
    return found


def _children(pid: int) -> list[int]:
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_every_socket_of_a_run_is_bound_to_loopback():
    # GIVEN a two-process run with the shipped config (HIL link, GCS link on its default)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cuv_hil", "run", "--duration", "600", "--no-log", "--json"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 180
        bound: dict[int, list] = {}
        while time.monotonic() < deadline:
            kids = _children(proc.pid)
            bound = {pid: _bound(_socket_inodes(pid)) for pid in [proc.pid, *kids]}
            # the autopilot: HIL link (listening) and GCS link (bound at its first heartbeat); the plant: HIL link
            if len(kids) == 2 and sorted(len(bound[k]) for k in kids) == [1, 2]:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    sockets = [s for found in bound.values() for s in found]
    # THEN each socket the run opened has an address, and it is a loopback one
    assert len(sockets) == 3, bound
    assert all(ipaddress.ip_address(addr).is_loopback for _, addr, _ in sockets), bound
