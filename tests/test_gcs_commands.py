"""The command protocol over UDP: every command acked to its sender, actions through
the vehicle interface, refusals explained, retries answered once."""

from __future__ import annotations

import math

from gcs_support import SimpleVehicle, vehicle_and_client

from cuv_hil.autopilot.modes import Mode
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.gcs_params import OriginParams, StreamRates
from cuv_hil.mavlink.gcs.telemetry import TelemetryService

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
S = 1_000_000_000


def test_autopilot_version_and_protocol_version_on_request():
    with vehicle_and_client() as (_v, _s, client, _srv):
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        ack = client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE)
        assert ack.result == ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
        caps = client.recv("AUTOPILOT_VERSION").capabilities
        for flag in ("MAVLINK2", "MISSION_INT", "COMMAND_INT", "PARAM_FLOAT"):
            assert caps & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{flag}"), flag
        for flag in ("MISSION_FENCE", "MISSION_RALLY", "FTP", "SET_ATTITUDE_TARGET", "PARAM_ENCODE_BYTEWISE"):
            assert not caps & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{flag}"), flag
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, 300)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE).result == ACCEPTED
        pv = client.recv("PROTOCOL_VERSION")
        assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)


def test_available_modes_lists_the_vehicle_modes():
    with vehicle_and_client() as (_v, _s, client, _srv):
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE).result == ACCEPTED
        modes = [client.recv("AVAILABLE_MODES") for _ in Mode]
        assert [(m.mode_index, m.custom_mode, m.mode_name) for m in modes] == [
            (i + 1, int(mode), mode.name) for i, mode in enumerate(Mode)
        ]


def test_unsupported_command_and_unknown_message_are_answered_at_once():
    with vehicle_and_client() as (_v, _s, client, server):
        client.command_long(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500)
        ack = client.ack(mavlink.MAV_CMD_DO_SET_SERVO)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED and ack.target_system == 255
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, 397)  # COMPONENT_METADATA
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_UNSUPPORTED
        # a command for another system is not ours: no ack, counted
        client.conn.mav.command_long_send(7, 1, ARM, 0, 1, *[math.nan] * 6)
        assert client.ack(ARM, timeout_s=0.3) is None
        assert server.counters.not_for_us == 1


def test_arming_refused_with_the_reason_then_accepted():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        # GIVEN an unhealthy estimator
        vehicle.estimator_healthy = False
        client.command_long(ARM, 1)
        assert client.ack(ARM).result == mavlink.MAV_RESULT_FAILED
        text = client.recv("STATUSTEXT", cond=lambda m: "Arming" in m.text)
        assert "estimator not healthy" in text.text and vehicle.mode is Mode.DISARMED
        # GIVEN a silent HIL link
        vehicle.estimator_healthy, vehicle.hil_seen_ns = True, None
        client.command_long(ARM, 1)
        assert client.ack(ARM).result == mavlink.MAV_RESULT_FAILED
        assert "HIL link silent" in client.recv("STATUSTEXT", cond=lambda m: "Arming" in m.text).text
        # WHEN forced (21196) THEN it arms and the heartbeat says so
        client.command_long(ARM, 1, 21196)
        assert client.ack(ARM).result == ACCEPTED
        hb = client.recv("HEARTBEAT", cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and hb.custom_mode == Mode.MANUAL
        client.command_long(ARM, 0)
        assert client.ack(ARM).result == ACCEPTED and vehicle.mode is Mode.DISARMED


def test_a_retried_command_gets_the_first_answer_without_running_again():
    with vehicle_and_client() as (vehicle, _s, client, server):
        vehicle.estimator_healthy = False
        client.command_long(ARM, 1)
        assert client.ack(ARM).result == mavlink.MAV_RESULT_FAILED
        vehicle.estimator_healthy = True
        # WHEN the GCS retries (confirmation 1: it lost our ack) THEN the same answer, nothing done
        client.command_long(ARM, 1, confirmation=1)
        assert client.ack(ARM).result == mavlink.MAV_RESULT_FAILED
        assert vehicle.mode is Mode.DISARMED and server.commands.retries_answered == 1
        # WHEN the operator sends it anew (confirmation 0) THEN it runs
        client.command_long(ARM, 1)
        assert client.ack(ARM).result == ACCEPTED and vehicle.mode is Mode.MANUAL


def test_set_mode_mission_start_rtl_reposition_and_speed():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        client.command_long(mavlink.MAV_CMD_DO_SET_MODE, custom, Mode.DEPTH_HOLD)
        assert client.ack(mavlink.MAV_CMD_DO_SET_MODE).result == mavlink.MAV_RESULT_FAILED  # disarmed
        vehicle.mode = Mode.MANUAL
        client.command_long(mavlink.MAV_CMD_DO_SET_MODE, custom, Mode.DEPTH_HOLD)
        assert client.ack(mavlink.MAV_CMD_DO_SET_MODE).result == ACCEPTED
        assert client.recv("STATUSTEXT", cond=lambda m: m.text == "Mode DEPTH_HOLD") is not None
        client.command_long(mavlink.MAV_CMD_DO_SET_MODE, custom, 42)
        assert client.ack(mavlink.MAV_CMD_DO_SET_MODE).result == mavlink.MAV_RESULT_DENIED
        client.command_long(mavlink.MAV_CMD_MISSION_START)
        assert client.ack(mavlink.MAV_CMD_MISSION_START).result == mavlink.MAV_RESULT_FAILED  # no mission
        client.command_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert client.ack(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED and vehicle.mode is Mode.SURFACE
        # QGroundControl's "go to location": COMMAND_INT, relative altitude -3 m = 3 m deep
        client.conn.mav.command_int_send(
            1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0,
            -1, 0, 0, math.nan, int(-43.5221 * 1e7), int(172.5812 * 1e7), -3.0,
        )  # fmt: skip
        assert client.ack(mavlink.MAV_CMD_DO_REPOSITION).result == ACCEPTED
        t = vehicle.target
        assert math.isclose(t.lat_deg, -43.5221, abs_tol=1e-7) and math.isclose(t.depth_m, 3.0)
        assert vehicle.mode is Mode.POSITION_HOLD
        client.conn.mav.command_int_send(
            1, 1, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, 1, 1, 1.0
        )
        assert client.ack(mavlink.MAV_CMD_DO_REPOSITION).result == 9  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME
        client.command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1.2, -1)
        assert client.ack(mavlink.MAV_CMD_DO_CHANGE_SPEED).result == ACCEPTED and math.isclose(vehicle.speed_mps, 1.2, rel_tol=1e-6)
        client.command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 3.0, -1)
        assert client.ack(mavlink.MAV_CMD_DO_CHANGE_SPEED).result == mavlink.MAV_RESULT_FAILED
        assert "faster than 2 m/s" in client.recv("STATUSTEXT", cond=lambda m: "Speed" in m.text).text
        # -2: back to the vehicle's default (None to the vehicle); an accepted change is echoed
        client.command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, -2, -1)
        assert client.ack(mavlink.MAV_CMD_DO_CHANGE_SPEED).result == ACCEPTED and vehicle.speed_mps is None
        assert "default" in client.recv("STATUSTEXT", cond=lambda m: "Speed limit" in m.text).text
        # a climb speed (type 2), 0 m/s and -3 m/s are denied with the reason; -1 changes nothing
        for kind, speed in ((2, 0.5), (1, 0.0), (0, -3.0)):
            client.command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, kind, speed, -1)
            assert client.ack(mavlink.MAV_CMD_DO_CHANGE_SPEED).result == mavlink.MAV_RESULT_DENIED
            assert "refused" in client.recv("STATUSTEXT", cond=lambda m: "Speed" in m.text).text
        client.command_long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, -1, -1)
        assert client.ack(mavlink.MAV_CMD_DO_CHANGE_SPEED).result == ACCEPTED and vehicle.speed_mps is None


def test_manual_control_reaches_the_vehicle_normalised():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        client.conn.mav.manual_control_send(1, 500, -1000, 750, 0, 3)
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None  # sent after, so processed after
        m = vehicle.manual[-1]
        assert (m.x, m.y, m.z, m.r, m.buttons) == (0.5, -1.0, 0.75, 0.0, 3)
        # sticks for another vehicle are not ours
        client.conn.mav.manual_control_send(9, 0, 0, 500, 0, 0)
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None
        assert len(vehicle.manual) == 1


def test_set_message_interval_over_udp_stops_and_restarts_a_stream():
    with vehicle_and_client() as (_v, _s, client, _srv):
        assert client.recv("ATTITUDE") is not None
        client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
        assert client.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == ACCEPTED
        client.drain(0.05)
        assert client.recv("ATTITUDE", timeout_s=0.3) is None
        client.command_long(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE)
        assert client.recv("MESSAGE_INTERVAL").interval_us == -1
        client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
        assert client.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == ACCEPTED
        assert client.recv("ATTITUDE") is not None
        client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 20_000)
        assert client.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == mavlink.MAV_RESULT_UNSUPPORTED
        client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -5)
        assert client.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == mavlink.MAV_RESULT_DENIED


def test_stream_rates_follow_the_interval_in_simulated_time():
    telemetry = TelemetryService(SimpleVehicle(), StreamRates(), OriginParams())
    count = lambda t0, t1: sum(  # noqa: E731
        1 for t in range(t0, t1, 1_000_000) for m in telemetry.poll(t) if m.get_type() == "ATTITUDE"
    )
    assert count(0, S) == 10  # default 10 Hz
    assert telemetry.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 40_000)
    assert count(S, 2 * S) == 25
    assert telemetry.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 0)  # back to the default
    assert count(2 * S, 3 * S) == 10


def test_telemetry_content_from_the_estimate_and_origin():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        gp = client.recv("GLOBAL_POSITION_INT")
        lp = client.recv("LOCAL_POSITION_NED")
        hud = client.recv("VFR_HUD")
        bat = client.recv("BATTERY_STATUS")
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        home = client.recv("HOME_POSITION")
        servo = client.recv("SERVO_OUTPUT_RAW")
        ext = client.recv("EXTENDED_SYS_STATE")
        sys_status = client.recv("SYS_STATUS")
        # 10 m north, 5 m west, 2 m deep of the origin (-43.5225, 172.5808)
        assert math.isclose(gp.lat * 1e-7, -43.5225 + 10 / 111_100, abs_tol=2e-6)
        assert gp.lon * 1e-7 < 172.5808 and gp.relative_alt == -2000 and gp.hdg == 9000
        assert (lp.x, lp.y, lp.z) == (10.0, -5.0, 2.0)
        assert math.isclose(hud.alt, -2.0) and hud.heading == 90 and math.isclose(hud.climb, -0.1, abs_tol=1e-6)
        assert bat.voltages[0] == 15800 and bat.current_battery == 320 and bat.battery_remaining == 87
        assert home.latitude == -435225000 and home.longitude == 1725808000
        assert servo.servo2_raw == 1520 and servo.servo7_raw == 0
        assert ext.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        assert sys_status.voltage_battery == 15800
        assert sys_status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_AHRS
