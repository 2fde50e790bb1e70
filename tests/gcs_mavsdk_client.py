"""Run by tests/test_gcs_mavsdk.py in its own process (MAVSDK is C++ behind ctypes: a
crash or hang must not take pytest with it). Connects to the vehicle on udpin
127.0.0.1:PORT, reads every parameter, sets one, uploads and downloads a mission,
arms, and prints one JSON object with what it saw."""

from __future__ import annotations

import json
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import Telemetry


def main(port: int) -> None:
    out: dict = {}
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    out["connection"] = str(sdk.add_any_connection(f"udpin://127.0.0.1:{port}"))
    system = sdk.first_autopilot(10.0)
    if system is None:
        print(json.dumps({"error": "no autopilot found", **out}))
        return
    out["connected"] = system.is_connected()
    param, mission, action, telemetry = Param(system), MissionRaw(system), Action(system), Telemetry(system)
    t0 = time.monotonic()
    all_params = param.get_all_params()
    out["params_s"] = time.monotonic() - t0
    out["float_params"] = {p.name: p.value for p in all_params.float_params}
    out["int_params"] = {p.name: p.value for p in all_params.int_params}
    param.set_param_float("HDG_KP", 3.25)
    out["hdg_kp_after_set"] = param.get_param_float("HDG_KP")
    items = [
        MissionItem(i, 6, 16, int(i == 0), 1, 0.0, 1.0, 0.0, float("nan"),
                    -435225000 + 1000 * i, 1725808000 + 1000 * i, -1.0 - i, 0)  # fmt: skip
        for i in range(4)
    ]
    mission.upload_mission(items)
    down = mission.download_mission()
    out["downloaded"] = [[m.seq, m.frame, m.command, m.x, m.y, m.z, m.mission_type] for m in down]
    action.arm()
    deadline = time.monotonic() + 5.0
    while not telemetry.armed() and time.monotonic() < deadline:
        time.sleep(0.05)
    out["armed"] = telemetry.armed()
    print(json.dumps(out))
    sys.stdout.flush()


if __name__ == "__main__":
    main(int(sys.argv[1]))
