"""MAVSDK (its C++ core) against the REAL autopilot process of a lockstep `cuv-hil run`: it
reads every parameter (all as float), sets one, arms and sees the vehicle armed. MAVSDK runs
in its own process (tests/gcs_mavsdk_autopilot_client.py), the run in two more; all bounded."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path

from test_gcs_flight import start_run

from cuv_hil.autopilot.param_store import PARAMETERS
from cuv_hil.launch import free_udp_port
from cuv_hil.system import load_run_config

CLIENT = Path(__file__).with_name("gcs_mavsdk_autopilot_client.py")


def test_mavsdk_reads_every_parameter_sets_one_and_arms_the_real_autopilot():
    port = free_udp_port()
    client = subprocess.Popen([sys.executable, str(CLIENT), str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)  # fmt: skip
    run = start_run(port)
    try:
        out, err = client.communicate(timeout=90)
    finally:
        if client.poll() is None:
            client.kill()
            client.communicate()
        run.send_signal(signal.SIGINT)
        run_out, run_err = run.communicate(timeout=30)
    assert client.returncode == 0, err[-2000:]
    seen = json.loads(out.strip().splitlines()[-1])
    # every parameter of the autopilot's store, as float (REAL32), none misread as an integer
    assert seen["int_params"] == {}
    names = {name for name, _, _ in PARAMETERS} | {"FS_GCS_ACTION"}
    assert seen["float_params"].keys() == names
    nav = load_run_config().autopilot.navigation
    assert math.isclose(seen["float_params"]["DEPTH_KP"], nav.control.depth.kp, rel_tol=1e-6)
    assert seen["surge_kp_after_set"] == 22.5
    # armed: MAVSDK read it from the heartbeat's base_mode
    assert seen["armed"] is True
    assert run.returncode in (0, 130), run_err[-2000:]
    assert json.loads(run_out)["ok"]
