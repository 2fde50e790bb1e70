"""A peer's garbage is counted and dropped, duplicates are harmless, status changes are
announced: the link never stops serving."""

from __future__ import annotations

import math

from gcs_support import SimpleStore, SimpleVehicle, default_defs, vehicle_and_client

from cuv_hil.autopilot.modes import Mode
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.params import ParameterService
from cuv_hil.mavlink.gcs.status import StatusMonitor, statustext


def _alive(client) -> bool:
    client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    return client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None


def test_garbage_truncated_and_corrupted_frames_are_counted_and_dropped():
    with vehicle_and_client() as (vehicle, _s, client, server):
        good = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, *[math.nan] * 6)
        frame = bytearray(good.pack(client.conn.mav))
        corrupted = bytearray(frame)
        corrupted[12] ^= 0xFF  # a payload byte: the CRC no longer matches
        for junk in (b"\x00\x01hello world\xff" * 5, bytes(frame[:9]), bytes(corrupted), b"\xfd" + bytes(300)):
            client.conn.write(junk)
        assert _alive(client)
        assert server.link.counters.bad >= 4 and vehicle.mode is Mode.DISARMED  # nothing acted on
        # a good frame right after garbage in the same datagram still gets through
        client.conn.write(b"\x13\x37garbage" + bytes(frame))
        assert client.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM).result == mavlink.MAV_RESULT_ACCEPTED


def test_duplicate_requests_are_answered_again_without_confusion():
    with vehicle_and_client() as (_v, _s, client, server):
        client.conn.mav.param_request_list_send(1, 1)
        client.conn.mav.param_request_list_send(1, 1)
        got = [m.param_index for m in client.drain(0.5) if m.get_type() == "PARAM_VALUE"]
        # every parameter, none more than twice (a value still pending is not queued twice)
        assert set(got) == set(range(12)) and max(got.count(i) for i in range(12)) <= 2
        for _ in range(2):
            client.conn.mav.mission_request_list_send(1, 1, 0)
            assert client.recv("MISSION_COUNT").count == 0
        for _ in range(2):
            client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, confirmation=_)
            assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_ACCEPTED
            assert client.recv("AUTOPILOT_VERSION") is not None  # information is simply sent again
        assert server.counters.handler_errors == 0


def test_a_list_request_while_sending_does_not_send_pending_values_twice():
    service = ParameterService(SimpleStore(SimpleVehicle(), default_defs(50)), None, send_rate_hz=1000.0, burst=10)
    req = mavlink.MAVLink_param_request_list_message(1, 1)
    service.handle(req, 0)
    first = service.poll(0)  # 10 sent, 40 pending
    service.handle(req, 0)  # the GCS asks again: the 10 sent go again, the 40 pending once
    rest = [m for t in range(1, 200) for m in service.poll(t * 1_000_000)]
    indices = [m.param_index for m in first + rest]
    assert len(indices) == 60 and sorted(set(indices)) == list(range(50))


def test_mode_arming_and_failsafe_changes_are_announced_once():
    vehicle = SimpleVehicle()
    monitor = StatusMonitor(vehicle)
    assert monitor.poll(0) == []  # the first look only records
    vehicle.mode = Mode.DEPTH_HOLD
    texts = [m.text for m in monitor.poll(1)]
    assert texts == ["Mode DEPTH_HOLD", "Armed"]
    vehicle.failsafe = "battery low"
    out = monitor.poll(2)
    assert [(m.severity, m.text) for m in out] == [(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: battery low")]
    assert monitor.poll(3) == []
    vehicle.failsafe = None
    assert [m.text for m in monitor.poll(4)] == ["Failsafe cleared"]


def test_long_status_texts_are_chunked():
    msgs = statustext(mavlink.MAV_SEVERITY_WARNING, "x" * 120)
    assert [len(m.text) for m in msgs] == [50, 50, 20]
    assert len({m.id for m in msgs}) == 1 and msgs[0].id != 0 and [m.chunk_seq for m in msgs] == [0, 1, 2]
    assert len(statustext(mavlink.MAV_SEVERITY_INFO, "short")) == 1
