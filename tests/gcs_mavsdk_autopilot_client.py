"""Run by tests/test_gcs_autopilot_mavsdk.py in its own process: MAVSDK against the real
autopilot of a `cuv-hil run`. Connects on udpin 127.0.0.1:PORT, reads every parameter, sets
SURGE_KP, arms (retrying while the pre-arm checks refuse: the estimator needs a few seconds),
and prints one JSON object with what it saw."""

from __future__ import annotations

import json
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import Telemetry


def main(port: int) -> None:
    out: dict = {}
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = sdk.first_autopilot(30.0)
    if system is None:
        print(json.dumps({"error": "no autopilot found"}))
        return
    param, action, telemetry = Param(system), Action(system), Telemetry(system)
    all_params = param.get_all_params()
    out["float_params"] = {p.name: p.value for p in all_params.float_params}
    out["int_params"] = {p.name: p.value for p in all_params.int_params}
    param.set_param_float("SURGE_KP", 22.5)
    out["surge_kp_after_set"] = param.get_param_float("SURGE_KP")
    refusals = []
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        try:
            action.arm()
            break
        except ActionError as exc:
            refusals.append(str(exc))
            time.sleep(0.5)
    out["arm_refusals"] = len(refusals)
    deadline = time.monotonic() + 5.0
    while not telemetry.armed() and time.monotonic() < deadline:
        time.sleep(0.05)
    out["armed"] = telemetry.armed()
    print(json.dumps(out))
    sys.stdout.flush()


if __name__ == "__main__":
    main(int(sys.argv[1]))
