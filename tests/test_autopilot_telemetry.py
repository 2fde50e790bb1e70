"""The autopilot's per-step records are the messages they stand for (cuv_hil/autopilot/telemetry.py).

The step packs its records (output, estimate, pose, fix) with precompiled structs and keeps the
mode and the estimator's kind between steps; these tests build, from the estimator and the
navigator themselves, the JSON messages the step stands for and compare them with the finished
log, message by message, over steps that change mode, estimator state and depth availability.
"""

from __future__ import annotations

import math

import pytest

from cuv_hil.autopilot.measurements import new_depth, new_heading, new_imu, new_position_fix
from cuv_hil.autopilot.modes import Mode
from cuv_hil.autopilot.telemetry import AutopilotTelemetry, hil_sensor_time_ns
from cuv_hil.clock import SimClock
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.log import open_log
from cuv_hil.log.recorder import Recorder
from cuv_hil.mavlink import hil
from cuv_hil.system import build_navigator, build_reference, load_demo_config, load_run_config

_STEP_NS = 4_000_000
_ORIGIN = GeoOrigin(-43.6, 172.7)


def _json_float(value):
    """What a float becomes in the log: NaN and None are JSON null."""
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _expected_estimate(est, ekf, with_p: bool) -> dict:
    message = {name: _json_float(getattr(est, name)) for name in est.__slots__}
    if ekf is not None:
        x, p = ekf.x.ravel().tolist(), ekf.P.ravel().tolist()  # filterpy's arrays: the reference view
        message["x"], message["P_diag"] = x, p[::7]
        if with_p:
            message["P"] = [p[r * 6:(r + 1) * 6] for r in range(6)]
    return message


def _expected_pose_fix(t_ns: int, est) -> tuple[dict, dict]:
    depth_m = est.depth_m if est.depth_m is not None else 0.0
    w, qx, qy, qz = hil.quaternion_from_euler(0.0, 0.0, est.heading_rad)
    stamp = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
    pose = {"timestamp": stamp, "frame_id": "ned",
            "pose": {"position": {"x": est.north_m, "y": est.east_m, "z": depth_m},
                     "orientation": {"x": qx, "y": qy, "z": qz, "w": w}}}
    lat, lon = ned_to_lat_lon(est.north_m, est.east_m, _ORIGIN)
    var = est.position_sigma_m ** 2 if math.isfinite(est.position_sigma_m) else 0.0
    fix = {"timestamp": stamp, "frame_id": "ned", "latitude": lat, "longitude": lon, "altitude": -depth_m,
           "position_covariance": [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 0.0], "position_covariance_type": 1}
    return pose, fix


def _fly(tmp_path, config, estimator: str, modes: list[tuple[int, Mode]], steps: int, depth_from: int | None):
    """Step a real navigator and the telemetry; returns the finished log and the expected messages."""
    a = config.autopilot
    navigator = build_navigator(a.navigation, estimator)
    if a.reference is not None:
        navigator.set_reference(build_reference(a.reference, a.navigation.guidance))
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock)
    telemetry = AutopilotTelemetry(rec, _ORIGIN, clock.now_ns)
    expected: dict[str, list] = {t: [] for t in ("output", "estimate", "pose", "fix", "navigation")}
    mode = Mode.DISARMED
    for i in range(steps):
        t_ns = (i + 1) * _STEP_NS
        clock.set(t_ns)
        if i > 0:  # the first step has no estimate yet: no estimate record
            navigator.update(new_imu(t_ns, (0.01 * i, 0.0, -9.81), (0.0, 0.0, 0.02)))
            navigator.update(new_heading(t_ns, 0.3 + 1e-3 * i))
            if i % 25 == 0:
                navigator.update(new_position_fix(t_ns, 0.05 * i, -0.02 * i, 0.5))
            if depth_from is not None and i >= depth_from and i % 5 == 0:
                navigator.update(new_depth(t_ns, 1.0 + 1e-3 * i))
        while modes and modes[0][0] <= i:
            mode = modes.pop(0)[1]
        served = mode not in (Mode.DISARMED, Mode.MANUAL)
        thrust = navigator.thrust_demand_n(mode, t_ns) if served else (0.5, -0.5, 0.0, 0.0, 0.25, -0.25)
        duty = tuple(10.0 * f for f in thrust)
        telemetry.step(t_ns, mode, thrust, duty, navigator)
        expected["output"].append((t_ns, {"mode": mode.name, "thrust_n": list(thrust), "duty_pct": list(duty)}))
        est = navigator.estimator.estimate()
        if est is not None:
            ekf = getattr(navigator.estimator, "filter", None)
            expected["estimate"].append((t_ns, _expected_estimate(est, ekf, i % 10 == 0)))
            if i % 10 == 0:
                pose, fix = _expected_pose_fix(t_ns, est)
                expected["pose"].append((t_ns, pose))
                expected["fix"].append((t_ns, fix))
        if served and navigator.last_snapshot:
            expected["navigation"].append((t_ns, dict(navigator.last_snapshot)))
    rec.close()
    return open_log(tmp_path / "f.mcap"), expected


def _logged(log, topic: str) -> list:
    return [(m.t_ns, m.data) for m in log.messages(f"/autopilot/{topic}")]


@pytest.mark.parametrize("estimator", ["ekf", "raw"])
def test_each_record_is_the_message_it_stands_for_across_modes(tmp_path, estimator):
    # GIVEN a demo-mission navigator stepped through DISARMED, MANUAL, AUTO and back to MANUAL,
    # with depth readings arriving only after a while (the estimate's depth is None first)
    config = load_demo_config()
    modes = [(0, Mode.DISARMED), (7, Mode.MANUAL), (40, Mode.AUTO), (130, Mode.MANUAL)]
    # WHEN the telemetry logs each step
    log, expected = _fly(tmp_path, config, estimator, modes, 160, depth_from=60)
    # THEN every topic holds exactly the messages built from the estimator and navigator
    for topic, messages in expected.items():
        assert _logged(log, topic) == messages, topic
    assert expected["navigation"], "the AUTO steps logged their snapshot"
    assert any(m["depth_m"] is None for _, m in expected["estimate"])
    assert any(m["depth_m"] is not None for _, m in expected["estimate"])
    if estimator == "ekf":
        assert all("x" in m for _, m in expected["estimate"])
        assert sum("P" in m for _, m in expected["estimate"]) == len(expected["pose"]) == 15  # steps 10, 20, ..., 150 (step 0: no estimate yet)
    else:
        assert not any("x" in m for _, m in expected["estimate"])


def test_the_default_flight_mode_logs_no_snapshot(tmp_path):
    # GIVEN the shipped config's MANUAL flight
    log, expected = _fly(tmp_path, load_run_config(), "ekf", [(0, Mode.MANUAL)], 30, depth_from=0)
    # THEN outputs and estimates are there and match; the navigation topic is empty
    assert _logged(log, "output") == expected["output"]
    assert _logged(log, "estimate") == expected["estimate"]
    assert expected["navigation"] == [] and _logged(log, "navigation") == []


def test_a_step_without_a_navigator_logs_its_outputs_only(tmp_path):
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock)
    telemetry = AutopilotTelemetry(rec, _ORIGIN, clock.now_ns)
    for i, mode in enumerate((Mode.DISARMED, Mode.MANUAL, Mode.MANUAL)):
        clock.set((i + 1) * _STEP_NS)
        telemetry.step((i + 1) * _STEP_NS, mode, (0.0,) * 6, (1.0,) * 6, None)
    rec.close()
    log = open_log(tmp_path / "f.mcap")
    assert [m["mode"] for _, m in _logged(log, "output")] == ["DISARMED", "MANUAL", "MANUAL"]
    assert _logged(log, "estimate") == [] and _logged(log, "pose") == []


def test_a_datagrams_time_is_that_of_its_last_hil_sensor():
    def sensor(usec):
        return hil.hil_sensor(usec, gyro_rads=(0.0, 0.0, 0.1))

    def speed(usec):
        return hil.vision_speed_estimate(usec, (0.5, 0.0, 0.0), 0.01)

    # a tick's measurements come first, its HIL_SENSOR last; a read may hold two ticks
    assert hil_sensor_time_ns([speed(5), sensor(7)]) == 7_000
    assert hil_sensor_time_ns([sensor(3), speed(5), sensor(9), speed(11)]) == 9_000
    assert hil_sensor_time_ns([speed(5)]) is None
    assert hil_sensor_time_ns([]) is None
