"""MAVSDK (the real C++ core, through its Python binding) against the GCS link: it reads
every parameter, sets one, uploads and downloads a mission and sees the vehicle armed.
MAVSDK runs in its own process (tests/gcs_mavsdk_client.py), bounded in time."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from pathlib import Path

from gcs_support import SimpleStore, SimpleVehicle, default_defs, gcs_params, running

from cuv_hil.autopilot.modes import Mode
from cuv_hil.mavlink.gcs.server import GcsServer

CLIENT = Path(__file__).with_name("gcs_mavsdk_client.py")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_mavsdk_reads_and_sets_params_round_trips_a_mission_and_arms():
    port = _free_udp_port()
    vehicle = SimpleVehicle(hil_timeout_ns=10**15)  # the HIL link counts as alive for the whole test
    store = SimpleStore(vehicle, default_defs(12))
    server = GcsServer(gcs_params(port), vehicle, store)
    with running(server, lifetime_s=60):
        proc = subprocess.run([sys.executable, str(CLIENT), str(port)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    # every parameter, as float (REAL32), none misread as an integer
    assert seen["int_params"] == {}
    defaults = {d.name: d.default for d in store.definitions()}
    assert seen["float_params"].keys() == defaults.keys()
    assert all(math.isclose(seen["float_params"][k], v, rel_tol=1e-6) for k, v in defaults.items())
    # a set reaches the store and reads back
    assert seen["hdg_kp_after_set"] == 3.25 and store.values["HDG_KP"] == 3.25
    # the mission went up (depths as z = -depth) and came back identical
    assert [it.depth_m for it in vehicle.mission] == [1.0, 2.0, 3.0, 4.0]
    assert seen["downloaded"] == [
        [i, 6, 16, -435225000 + 1000 * i, 1725808000 + 1000 * i, -1.0 - i, 0] for i in range(4)
    ]
    # armed: MAVSDK read it from the heartbeat's base_mode
    assert seen["armed"] is True and vehicle.mode is Mode.MANUAL
    assert server.link.counters.bad == 0 and server.missions.counters.uploads_accepted == 1
