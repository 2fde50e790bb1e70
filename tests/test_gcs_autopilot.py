"""The autopilot process behind the GCS link: arming and its pre-arm checks, modes and their
refusal reasons, battery from the ESC statuses, a dead ESC, the GCS-loss failsafe. The whole
loop runs in the test's process, stepped in simulated time (tests/gcs_loop.py)."""

from __future__ import annotations

import math
import re

import pytest

from gcs_loop import Loop, loop_config, station, statustext
from gcs_support import Client

from cuv_hil.autopilot.esc_monitor import EscMonitor
from cuv_hil.autopilot.modes import Mode
from cuv_hil.config import with_overrides
from cuv_hil.errors import ConfigError
from cuv_hil.esc.emulator import EscFault
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.system import load_run_config

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def test_arming_is_refused_while_the_plant_is_silent_and_says_why():
    client = Client()
    loop = Loop(loop_config(client.port, **{"autopilot.gcs_time": "wall"}))  # no plant: simulated time stands still
    try:
        # GIVEN an autopilot that has never heard the plant (its loop served, the plant not stepped)
        client.heartbeat()
        for _ in range(20):
            loop.process.serve_once(0.005)
        client.drain(0.05)
        # WHEN the ground station asks it to arm
        client.command_long(ARM, 1)
        msgs = []
        for _ in range(20):
            loop.process.serve_once(0.005)
            msgs += client.drain(0.005)
        # THEN it is refused with the reason, and stays disarmed
        (ack,) = [m for m in _of(msgs, "COMMAND_ACK") if m.command == ARM]
        assert ack.result == mavlink.MAV_RESULT_FAILED
        assert "HIL link not alive" in statustext(msgs)
        assert loop.process.mode is Mode.DISARMED
    finally:
        loop.close()
        client.close()


def test_modes_by_number_with_the_mode_machines_refusal_reasons():
    with station() as s:
        s.run(3.0)  # the estimator settles
        # a mode before arming is refused: arming is its own step
        ack, texts = s.command(SET_MODE, CUSTOM, int(Mode.AUTO))
        assert ack.result == mavlink.MAV_RESULT_FAILED and "arm first" in texts
        # arming holds the position (POSITION_HOLD) and the heartbeat shows it armed
        s.arm_when_ready()
        msgs = s.run(1.5)
        hb = [m for m in _of(msgs, "HEARTBEAT") if m.get_srcComponent() == 1][-1]
        assert hb.custom_mode == int(Mode.POSITION_HOLD) and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        # AUTO without a mission: the mode machine's reason reaches the operator
        ack, texts = s.command(SET_MODE, CUSTOM, int(Mode.AUTO))
        assert ack.result == mavlink.MAV_RESULT_FAILED and "no mission loaded" in texts
        # MANUAL without sticks is refused, with sticks (MANUAL_CONTROL) accepted
        ack, texts = s.command(SET_MODE, CUSTOM, int(Mode.MANUAL))
        assert ack.result == mavlink.MAV_RESULT_FAILED and "no manual input" in texts
        s.conn.mav.manual_control_send(1, 300, 0, 500, 0, 0)
        ack, _ = s.command(SET_MODE, CUSTOM, int(Mode.MANUAL))
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and s.loop.process.mode is Mode.MANUAL
        # the sticks drive the horizontal thrusters: 30 % surge on both
        s.conn.mav.manual_control_send(1, 300, 0, 500, 0, 0)
        s.run(0.1)
        hl, hr = s.loop.process.thrust_n[:2]
        assert math.isclose(hl, 0.3 * s.loop.config.autopilot.manual.max_thrust_n, rel_tol=1e-6) and hl == hr
        # an unknown mode number, and disarming
        ack, texts = s.command(SET_MODE, CUSTOM, 42)
        assert ack.result != mavlink.MAV_RESULT_ACCEPTED
        ack, _ = s.command(ARM, 0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and s.loop.process.mode is Mode.DISARMED


def test_battery_from_the_esc_statuses_and_a_dead_esc_is_a_failsafe():
    with station(**{"autopilot.gcs.rates.battery_status_hz": 5.0}) as s:
        s.run(3.0)
        s.arm_when_ready()  # holding position and depth: the thrusters draw current
        msgs = s.run(2.0)
        # GIVEN six live ESCs: BATTERY_STATUS carries their mean voltage and summed current
        bank = s.loop.bridge.escs
        statuses = [r.status for r in s.loop.bridge.gateway.statuses]
        battery = _of(msgs, "BATTERY_STATUS")[-1]
        mean_v = sum(st.voltage for st in statuses) / 6
        assert math.isclose(battery.voltages[0] / 1000, mean_v, abs_tol=0.01)
        total_a = sum(st.current for st in statuses)
        assert total_a > 0.5 and math.isclose(battery.current_battery / 100, total_a, rel_tol=0.1, abs_tol=0.05)
        assert s.loop.adapter.snapshot(0).failsafe is None
        # WHEN ESC 2 (VFL) dies: no frames in or out
        bank.inject_fault(2, EscFault(dead=True))
        msgs = s.run(1.5)
        # THEN the autopilot notices within its timeout and tells the operator
        texts = statustext(msgs)
        assert "Failsafe: ESC dead (no status): VFL" in texts, texts
        assert s.loop.process.escs.dead(s.loop.process.t_ns) == (2,)
        hb = [m for m in _of(s.run(1.1), "HEARTBEAT") if m.get_srcComponent() == 1][-1]  # the next 1 Hz heartbeat
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL


def test_gcs_loss_surfaces_and_is_reported_when_the_link_returns():
    with station(**{"autopilot.gcs.gcs_timeout_s": 2.0}) as s:
        s.run(3.0)
        s.arm_when_ready()
        # WHEN the ground station goes silent for longer than the timeout
        s.beating = False
        msgs = s.run(3.0)
        # THEN the vehicle surfaces (the configured action)
        assert s.loop.process.mode is Mode.SURFACE
        # AND when the link returns, the operator reads what happened
        s.beating = True
        texts = statustext(s.run(1.5))
        assert re.search(r"Failsafe: GCS link was lost \d+\.\d s: surfaced", texts), texts
        # AND choosing a mode clears the failsafe
        ack, texts = s.command(SET_MODE, CUSTOM, int(Mode.POSITION_HOLD))
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert "Failsafe cleared" in texts + statustext(s.run(0.3))


def test_gcs_loss_with_continue_keeps_the_mode():
    with station(**{"autopilot.gcs.gcs_timeout_s": 2.0, "autopilot.gcs_loss_action": "continue"}) as s:
        s.run(3.0)
        s.arm_when_ready()
        s.beating = False
        s.run(3.0)
        assert s.loop.process.mode is Mode.POSITION_HOLD
        assert s.loop.adapter.snapshot(0).failsafe == "GCS lost: continuing POSITION_HOLD"


def _upload(s, items) -> int:
    s.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    for _ in range(20):
        msgs = s.run(0.1)
        for m in msgs:
            if m.get_type() == "MISSION_ACK":
                return m.type
            if m.get_type() == "MISSION_REQUEST_INT":
                s.send(items[m.seq])
    raise AssertionError("upload stalled")


def _item(seq: int, north_m: float, east_m: float, depth_m: float, origin, hold_s: float = 0.0, radius_m: float = 1.0):
    lat, lon = ned_to_lat_lon(north_m, east_m, origin)
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
        hold_s, radius_m, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), -depth_m, mavlink.MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


def _fly(s, seconds: float, samples: list, step_s: float = 0.1) -> list:
    """Advance ``seconds``; per step: t_s, north_m, east_m, horizontal speed m/s (truth), messages, estimated north, east."""
    msgs = []
    for _ in range(round(seconds / step_s)):
        got = s.run(step_s, step_s)
        truth = s.loop.bridge.vehicle.truth()
        est = s.loop.process.navigator.estimator.estimate()
        samples.append((truth.t_ns * 1e-9, truth.eta[0], truth.eta[1], math.hypot(truth.nu[0], truth.nu[1]), got,
                        est.north_m, est.east_m))
        msgs += got
    return msgs


def _start_leg(s, origin, north_m: float):
    """Armed, a one-waypoint mission ``north_m`` ahead of the launch point at 0.5 m depth, AUTO."""
    s.run(3.0)
    s.arm_when_ready()
    launch = s.loop.adapter.launch_ned
    assert _upload(s, [_item(0, launch[0] + north_m, launch[1], 0.5, origin)]) == mavlink.MAV_MISSION_ACCEPTED
    ack, _ = s.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and s.loop.process.mode is Mode.AUTO
    return launch


SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
SPEED_TOLERANCE_MPS = 0.05  # the limit acts on the EKF's surge estimate; the truth may differ by its error


def test_do_change_speed_caps_the_speed_over_ground_and_minus_2_lifts_it():
    with station() as s:
        origin = GeoOrigin(s.loop.config.autopilot.gcs.origin.lat_deg, s.loop.config.autopilot.gcs.origin.lon_deg)
        _start_leg(s, origin, 30.0)  # far enough that the surge PI asks for full thrust all along
        # WHEN the operator limits the speed over ground to 0.25 m/s
        ack, texts = s.command(SPEED, mavlink.SPEED_TYPE_GROUNDSPEED, 0.25, -1)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and "Speed limit 0.25 m/s" in texts
        samples: list = []
        _fly(s, 25.0, samples)
        # THEN the vehicle cruises up to it and never beyond (full thrust alone gives ~0.55 m/s)
        speeds = [v for _, _, _, v, *_ in samples]
        assert max(speeds) <= 0.25 + SPEED_TOLERANCE_MPS, max(speeds)
        assert min(speeds[-50:]) >= 0.25 - 0.06, speeds[-50:]  # and it is not just crawling
        # AND -2 returns to the default (no limit): the vehicle speeds up past the old limit
        ack, texts = s.command(SPEED, mavlink.SPEED_TYPE_GROUNDSPEED, -2, -1)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and "default" in texts
        after: list = []
        _fly(s, 8.0, after)
        assert max(v for _, _, _, v, *_ in after) > 0.4
        # -1 changes nothing; 0, a negative speed and a climb speed are refused, with the reason
        assert s.command(SPEED, 1, -1, -1)[0].result == mavlink.MAV_RESULT_ACCEPTED
        for kind, speed, why in ((1, 0.0, "must be > 0"), (1, -3.0, "must be > 0"), (2, 0.2, "speed type 2")):
            ack, texts = s.command(SPEED, kind, speed, -1)
            assert ack.result == mavlink.MAV_RESULT_DENIED and why in texts, texts
        assert s.loop.process.navigator.speed_limit_mps(Mode.AUTO) is None


def test_a_commanded_speed_lasts_until_the_mode_changes_and_reposition_carries_one():
    with station() as s:
        origin = GeoOrigin(s.loop.config.autopilot.gcs.origin.lat_deg, s.loop.config.autopilot.gcs.origin.lon_deg)
        s.run(3.0)
        ack, texts = s.command(SPEED, 1, 0.2, -1)  # disarmed: nothing to limit
        assert ack.result == mavlink.MAV_RESULT_FAILED and "no speed to limit" in texts
        launch = _start_leg(s, origin, 30.0)
        assert s.command(SPEED, 0, 0.3, -1)[0].result == mavlink.MAV_RESULT_ACCEPTED
        nav = s.loop.process.navigator
        assert nav.speed_limit_mps(Mode.AUTO) == pytest.approx(0.3)  # REAL32 on the wire
        # a mode change ends it (MAVLink: "persists until it is overridden or there is a mode change")
        ack, _ = s.command(SET_MODE, CUSTOM, int(Mode.POSITION_HOLD))
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        s.run(0.2)
        assert nav.speed_limit_mps(Mode.POSITION_HOLD) is None and nav.speed_limit_mps(Mode.AUTO) is None
        # DO_REPOSITION's param1 (ground speed) limits the go-to: the vehicle goes there at <= 0.2 m/s
        lat, lon = ned_to_lat_lon(launch[0] + 25.0, launch[1], origin)
        s.exchange(lambda: s.conn.mav.command_int_send(
            1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0,
            0.2, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7), -0.5), 0.3)  # fmt: skip
        assert nav.speed_limit_mps(Mode.POSITION_HOLD) == pytest.approx(0.2)
        samples: list = []
        _fly(s, 20.0, samples)
        speeds = [v for _, _, _, v, *_ in samples[30:]]  # after the braking from the earlier leg's speed
        assert max(speeds) <= 0.2 + SPEED_TOLERANCE_MPS and min(speeds[-30:]) >= 0.2 - 0.06, speeds


def _reached(samples) -> dict[int, int]:
    """Mission seq -> index of the sample whose step brought its MISSION_ITEM_REACHED."""
    out = {}
    for k, (_, _, _, _, msgs, *_) in enumerate(samples):
        for m in msgs:
            if m.get_type() == "MISSION_ITEM_REACHED":
                out.setdefault(m.seq, k)
    return out


def test_mission_items_are_reached_inside_their_own_radius_and_held_for_their_hold_time():
    with station() as s:
        origin = GeoOrigin(s.loop.config.autopilot.gcs.origin.lat_deg, s.loop.config.autopilot.gcs.origin.lon_deg)
        s.run(3.0)
        s.arm_when_ready()
        ln, le = s.loop.adapter.launch_ned
        # GIVEN wp 0 with a tight 0.3 m radius and a 6 s hold, wp 1 with a wide 2.5 m radius, wp 2 the default (1 m)
        wps = ((ln + 4.0, le, 6.0, 0.3), (ln + 10.0, le, 0.0, 2.5), (ln + 10.0, le + 5.0, 0.0, 0.0))
        items = [_item(i, n, e, 0.5, origin, hold, radius) for i, (n, e, hold, radius) in enumerate(wps)]
        assert _upload(s, items) == mavlink.MAV_MISSION_ACCEPTED
        assert s.command(mavlink.MAV_CMD_MISSION_START, 0, 2)[0].result == mavlink.MAV_RESULT_ACCEPTED
        samples: list = []
        for _ in range(14):
            _fly(s, 5.0, samples)
            if 2 in _reached(samples):
                break
        reached = _reached(samples)
        assert sorted(reached) == [0, 1, 2]

        def est_dist(k: int, i: int) -> float:  # what the autopilot judges by
            return math.hypot(samples[k][5] - wps[i][0], samples[k][6] - wps[i][1])

        def moved(k: int, j: int) -> float:  # the truth's displacement between two samples
            return math.hypot(samples[j][1] - samples[k][1], samples[j][2] - samples[k][2])

        step = 0.06  # m the vehicle covers in one 0.1 s sample step
        # THEN wp 0 is reached inside its 0.3 m, well after the vehicle came within the default 1 m
        k0 = reached[0]
        assert est_dist(k0, 0) <= 0.3
        assert all(est_dist(k, 0) > 0.3 - step for k in range(k0 - 1))
        first_within_1m = next(k for k in range(len(samples)) if est_dist(k, 0) <= 1.0)
        assert samples[k0][0] - samples[first_within_1m][0] >= 0.5
        # AND the vehicle holds there for the 6 s hold: the truth stays within 1 m of where it arrived (it
        # follows its estimate's drift, the DVL's 1 m/s sigma; going on, it would be 2-3 m off in 6 s)
        hold_end = next(k for k in range(k0, len(samples)) if samples[k][0] - samples[k0][0] >= 6.0 - 0.1)
        assert max(moved(k0, k) for k in range(k0, hold_end + 1)) <= 1.0
        assert moved(k0, hold_end + 50) >= 1.5  # and 5 s after the hold it is on its way
        # AND then goes on (it leaves the 1 m circle within a few seconds of the hold's end)
        leaves = next(k for k in range(k0, len(samples)) if est_dist(k, 0) > 1.0)
        assert 6.0 - 0.1 <= samples[leaves][0] - samples[k0][0] <= 6.0 + 5.0
        # AND wp 1 counts as reached on entering its 2.5 m circle, not later and not before
        k1 = reached[1]
        assert 2.5 - 2 * step <= est_dist(k1, 1) <= 2.5
        assert all(est_dist(k, 1) > 2.5 - step for k in range(k1 - 1))
        # AND wp 2 inside the configured 1 m
        assert est_dist(reached[2], 2) <= 1.0


def test_a_yaml_missions_speed_hold_and_radius_reach_the_navigator_and_its_speed_caps_auto(tmp_path):
    from cuv_hil.mission.ground_station import item_int
    from cuv_hil.mission.items import to_items
    from cuv_hil.mission.mission_file import load_mission

    with station() as s:
        origin = GeoOrigin(s.loop.config.autopilot.gcs.origin.lat_deg, s.loop.config.autopilot.gcs.origin.lon_deg)
        s.run(3.0)
        s.arm_when_ready()
        ln, le = s.loop.adapter.launch_ned
        # GIVEN a YAML mission: a speed on its second waypoint, a hold and a radius on its first
        path = tmp_path / "m.yaml"
        path.write_text(f"""name: m
duration_s: 60.0
waypoints:
  - {{north_m: {ln + 3.0!r}, east_m: {le!r}, depth_m: 0.5, hold_s: 4.0, accept_radius_m: 0.5}}
  - {{north_m: {ln + 20.0!r}, east_m: {le!r}, depth_m: 0.5, speed_mps: 0.2}}
""")
        mission = load_mission(path)
        items = [item_int(it, seq, (1, 1)) for seq, it in enumerate(to_items(mission, origin))]
        assert [m.command for m in items] == [mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_DO_CHANGE_SPEED,
                                              mavlink.MAV_CMD_NAV_WAYPOINT]
        assert _upload(s, items) == mavlink.MAV_MISSION_ACCEPTED
        # THEN the Navigator's waypoints carry them
        first, second = s.loop.process.navigator.mission.waypoints
        assert (first.hold_s, first.accept_radius_m, first.speed_mps) == (4.0, 0.5, None)
        assert (second.hold_s, second.accept_radius_m) == (0.0, None) and second.speed_mps == pytest.approx(0.2)
        # AND in AUTO no limit applies until the mission reaches the second leg, then 0.2 m/s does
        assert s.command(mavlink.MAV_CMD_MISSION_START, 0, 2)[0].result == mavlink.MAV_RESULT_ACCEPTED
        nav = s.loop.process.navigator
        samples: list = []
        _fly(s, 1.0, samples)
        assert nav.speed_limit_mps(Mode.AUTO) is None
        while 0 not in _reached(samples) and len(samples) < 400:
            _fly(s, 1.0, samples)
        assert 0 in _reached(samples)
        _fly(s, 4.5, samples)  # the hold, then on to the second waypoint
        assert nav.speed_limit_mps(Mode.AUTO) == pytest.approx(0.2)
        start = len(samples)
        _fly(s, 15.0, samples)
        assert max(v for _, _, _, v, *_ in samples[start + 50:]) <= 0.2 + SPEED_TOLERANCE_MPS


def test_esc_monitor_battery_dead_escs_and_garbage():
    def status(first, volts, amps):
        return hil.esc_status(0, first, [hil.EscTelemetry(first + i, 1000, v, a) for i, (v, a) in enumerate(zip(volts, amps))])

    mon = EscMonitor(timeout_ns=500_000_000)
    assert mon.battery(0) is None and mon.dead(0) == ()  # nothing heard: no battery, no verdict
    mon.on_status(status(0, [16.0, 16.2, 15.8, 16.0], [1.0, 2.0, 0.5, 0.5]), 0)
    mon.on_status(status(4, [16.0, 16.0], [0.25, 0.25]), 0)
    b = mon.battery(100_000_000)
    assert math.isclose(b.voltage_v, 16.0) and math.isclose(b.current_a, 4.5)
    # ESC 1 goes silent (the plant sends NaN): dead after the timeout, left out of the battery
    for t in range(1, 8):
        mon.on_status(status(0, [16.0, math.nan, 16.0, 16.0], [1.0, math.nan, 0.5, 0.5]), t * 100_000_000)
        mon.on_status(status(4, [16.0, 16.0], [0.25, 0.25]), t * 100_000_000)
    assert mon.dead(700_000_000) == (1,)
    assert math.isclose(mon.battery(700_000_000).current_a, 2.5)
    # a peer's garbage: an index that starts no group of our ESCs is counted and dropped
    before = mon.messages
    mon.on_status(status(2, [99.0] * 4, [99.0] * 4), 800_000_000)
    mon.on_status(status(200, [99.0] * 4, [99.0] * 4), 800_000_000)
    assert mon.bad == 2 and mon.messages == before and mon.battery(800_000_000).voltage_v < 17


def test_a_gcs_origin_other_than_the_estimates_is_a_one_line_config_error():
    with pytest.raises(ConfigError) as err:
        with_overrides(load_run_config(), {"autopilot.gcs.origin.lat_deg": -43.5225})
    assert "must equal the decoder's origin" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "args, message",
    [
        (("run", "--gcs", "udpout:10.0.0.1:14550"), "is not a loopback address"),
        (("run", "--set", "autopilot.gcs_loss_action=panic"), "gcs_loss_action"),
        (("run", "--gcs", "udpout:127.0.0.1:14550", "--no-gcs"), "not allowed with"),
    ],
)
def test_a_bad_gcs_option_is_one_line_and_exit_2(args, message, capsys):
    from cuv_hil.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_no_gcs_runs_without_a_ground_station_link():
    from cuv_hil.launch import run_single_process

    config = with_overrides(load_run_config(), {"autopilot.gcs": None, "duration_s": 0.2})
    result = run_single_process(config, should_stop=lambda: False)
    assert result["ok"] and "gcs" not in result["autopilot"]


def test_servo_output_raw_follows_the_output_channel_map():
    channels = (3, 4, 5, 6, 7, 8)  # thruster i on output channel channels[i]
    with station(**{"autopilot.output.channels": channels}) as s:
        s.run(3.0)
        s.arm_when_ready()
        s.conn.mav.manual_control_send(1, 500, 0, 500, 0, 0)
        s.command(SET_MODE, CUSTOM, int(Mode.MANUAL))
        s.conn.mav.manual_control_send(1, 500, 0, 500, 0, 0)
        s.run(0.2)
        pwm = s.loop.adapter.snapshot(0).servo_pwm_us
        # channels 1-2 carry nothing; HL and HR (50 % surge) are on 3 and 4, above neutral
        assert len(pwm) == 8 and pwm[:2] == (0, 0) and pwm[2] > 1500 and pwm[3] > 1500
