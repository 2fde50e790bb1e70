"""HEARTBEAT: ours (fields, rate) and the ground station's (loss detection)."""

from __future__ import annotations

from gcs_support import SimpleVehicle, vehicle_and_client

from cuv_hil.autopilot.modes import Mode
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.heartbeat import HeartbeatService

S = 1_000_000_000


def _gcs_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    msg.pack(mavlink.MAVLink(None, 255, 190))  # gives it a source system/component
    return msg


def test_heartbeat_fields_over_udp_follow_arming_and_mode():
    # GIVEN a disarmed vehicle behind the server
    with vehicle_and_client() as (vehicle, _store, client, _server):
        hb = client.recv("HEARTBEAT")
        # THEN it is a generic-autopilot submarine, custom mode DISARMED, standby
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == Mode.DISARMED and hb.system_status == mavlink.MAV_STATE_STANDBY
        # WHEN the vehicle arms into MANUAL
        vehicle.mode = Mode.MANUAL
        hb = client.recv("HEARTBEAT", cond=lambda m: m.custom_mode == Mode.MANUAL)
        # THEN the armed bit is set and the state is active
        assert hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE


def test_heartbeat_rate_is_the_configured_one_without_backlog():
    # GIVEN a 1 Hz heartbeat polled every 10 ms of simulated time for 10 s
    service = HeartbeatService(SimpleVehicle(), period_ns=S, gcs_timeout_ns=5 * S)
    sent = sum(len(service.poll(t)) for t in range(0, 10 * S, 10_000_000))
    assert sent == 10
    # WHEN the host stalls for 7 s THEN one heartbeat follows, not the 7 missed ones
    assert len(service.poll(17 * S)) == 1
    assert service.poll(17 * S + 1) == []


def test_gcs_loss_is_detected_after_the_timeout_and_reported():
    # GIVEN an armed vehicle that has heard a GCS heartbeat at t = 0
    vehicle = SimpleVehicle(mode=Mode.AUTO)
    service = HeartbeatService(vehicle, period_ns=S, gcs_timeout_ns=5 * S)
    out = service.handle(_gcs_heartbeat(), 0)
    assert vehicle.gcs_alive and [m.text for m in out] == ["GCS connected"]
    # WHEN nothing is heard for just under the timeout THEN it is still alive
    service.poll(5 * S)
    assert service.gcs_alive
    # WHEN the timeout passes THEN the vehicle is told (its failsafe surfaces) and a warning goes out
    out = service.poll(5 * S + 1)
    assert not vehicle.gcs_alive and vehicle.mode is Mode.SURFACE
    assert any(m.get_type() == "STATUSTEXT" and "lost" in m.text for m in out)


def test_non_gcs_heartbeats_do_not_count_as_a_ground_station():
    service = HeartbeatService(SimpleVehicle(), period_ns=S, gcs_timeout_ns=5 * S)
    camera = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    camera.pack(mavlink.MAVLink(None, 1, 100))
    assert service.handle(camera, 0) == [] and not service.gcs_alive
