"""MAVProxy (headless, default settings) against the GCS link: it tries MAVLink FTP for
the parameters, gets a NAK and falls back to PARAM_REQUEST_LIST, saves every parameter,
then loads a mission from a QGC WPL 110 file. Its process is started and ended here,
bounded in time; commands go in on its standard input."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from gcs_support import SimpleStore, SimpleVehicle, default_defs, gcs_params, running

from cuv_hil.mavlink.gcs.server import GcsServer

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))

# No home line: for a generic autopilot seq 0 is the first real item. z = -depth.
WPL = """QGC WPL 110
0\t1\t6\t16\t0\t1\t0\tnan\t-43.5225000\t172.5808000\t-1.5\t1
1\t0\t6\t16\t0\t1\t0\tnan\t-43.5224000\t172.5809000\t-2.5\t1
2\t0\t6\t178\t0\t0.5\t-1\t0\t0\t0\t0\t1
3\t0\t6\t16\t0\t1\t0\tnan\t-43.5223000\t172.5810000\t-3.5\t1
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(pred, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_mavproxy_fetches_all_parameters_and_loads_a_wpl_mission(tmp_path):
    assert MAVPROXY is not None, "mavproxy.py is missing: `make` installs it (pip install --no-deps mavproxy)"
    port = _free_udp_port()
    mission_file = tmp_path / "mission.txt"
    mission_file.write_text(WPL)
    vehicle = SimpleVehicle()
    store = SimpleStore(vehicle, default_defs(20))
    server = GcsServer(gcs_params(port), vehicle, store)
    parm = tmp_path / "state" / "mav.parm"
    with running(server, lifetime_s=60):
        proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path / 'state'}"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "HOME": str(tmp_path)},  # its ~/.mavproxy files stay in the test's folder
        )  # fmt: skip
        try:
            fetched = _wait(parm.exists, 30.0)
            proc.stdin.write(f"wp load {mission_file}\n")
            proc.stdin.flush()
            loaded = _wait(lambda: len(vehicle.mission) == 4, 20.0)
            proc.stdin.write("exit\n")
            proc.stdin.flush()
            out, _ = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert fetched, "MAVProxy never saved its parameters"
    # every parameter with its value, fetched after the FTP NAK
    saved = dict(line.split()[:2] for line in parm.read_text().splitlines() if line.strip() and not line.startswith("#"))
    assert saved.keys() == store.values.keys()
    assert all(abs(float(saved[k]) - v) <= 1e-6 * max(1.0, abs(v)) for k, v in store.values.items())
    assert server.ftp.naks >= 1 and f"Received {len(store.values)} parameters" in out
    # the mission, depths as z = -depth, a speed change in the middle
    assert loaded, out[-2000:]
    assert [(i.command, i.depth_m) for i in vehicle.mission] == [(16, 1.5), (16, 2.5), (178, 0.0), (16, 3.5)]
    assert "ACCEPTED" in out and server.link.counters.bad == 0
