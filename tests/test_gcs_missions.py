"""The mission protocol over UDP: upload, download, clear, set current, reached items,
and every failure path (lost items, out of order, bad items, duplicates) keeping the
old mission."""

from __future__ import annotations

import math

from gcs_support import vehicle_and_client

from cuv_hil.autopilot.modes import Mode
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.vehicle import MissionItem

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WP = mavlink.MAV_CMD_NAV_WAYPOINT
FAST = {"mission.item_timeout_s": 0.1, "mission.retries": 2}  # short, yet far above a loopback round trip


def _item(seq: int, depth_m: float = 2.0, *, command: int = WP, frame: int = REL, lat: float = -43.5225, lon: float = 172.5808,
          mission_type: int = MISSION) -> mavlink.MAVLink_mission_item_int_message:  # fmt: skip
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, 0, 1, 0.0, 1.0, 0.0, math.nan,
        int(round((lat + seq * 1e-4) * 1e7)), int(round(lon * 1e7)), -depth_m, mission_type,
    )  # fmt: skip


def _upload(client, items, mission_type=MISSION):
    """The GCS side of an upload; returns the final MISSION_ACK."""
    client.conn.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        msg = client.recv(["MISSION_REQUEST_INT", "MISSION_ACK"])
        assert msg is not None, "upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert msg.mission_type == mission_type and (msg.target_system, msg.target_component) == (255, 190)
        client.send(items[msg.seq])


def _download(client, mission_type=MISSION):
    client.conn.mav.mission_request_list_send(1, 1, mission_type)
    count = client.recv("MISSION_COUNT")
    assert count.mission_type == mission_type
    items = []
    for seq in range(count.count):
        client.conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        item = client.recv("MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
        assert item.mission_type == mission_type
        items.append(item)
    client.conn.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type)
    return items


def test_upload_then_download_round_trip_with_depths():
    with vehicle_and_client() as (vehicle, _s, client, server):
        items = [_item(i, depth_m=1.0 + i) for i in range(5)]
        ack = _upload(client, items)
        assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == MISSION
        assert [it.depth_m for it in vehicle.mission] == [1.0, 2.0, 3.0, 4.0, 5.0]
        assert math.isclose(vehicle.mission[2].lat_deg, -43.5225 + 2e-4, abs_tol=1e-7)
        down = _download(client)
        assert [(d.seq, d.x, d.y, d.z, d.command, d.frame) for d in down] == [
            (i.seq, i.x, i.y, i.z, i.command, i.frame) for i in items
        ]
        assert server.missions.counters.rerequests == 0


def test_legacy_mission_request_is_answered_with_mission_item_int():
    with vehicle_and_client() as (_v, _s, client, _srv):
        _upload(client, [_item(0), _item(1)])
        client.conn.mav.mission_request_send(1, 1, 1, MISSION)
        assert client.recv("MISSION_ITEM_INT").seq == 1


def test_legacy_mission_item_upload_is_converted_from_degrees():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        client.conn.mav.mission_count_send(1, 1, 1, MISSION)
        assert client.recv("MISSION_REQUEST_INT").seq == 0
        client.conn.mav.mission_item_send(
            1, 1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, WP, 0, 1, 0, 1, 0, math.nan, -43.52, 172.58, -4.0, MISSION
        )
        assert client.recv("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
        # float32 degrees carry ~0.5 m: the reason MISSION_ITEM_INT exists
        assert abs(vehicle.mission[0].x + 435200000) <= 50 and vehicle.mission[0].depth_m == 4.0


def test_clear_and_empty_upload():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        _upload(client, [_item(0)])
        client.conn.mav.mission_clear_all_send(1, 1, MISSION)
        assert client.recv("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED and vehicle.mission == ()
        _upload(client, [_item(0)])
        assert _upload(client, []).type == mavlink.MAV_MISSION_ACCEPTED and vehicle.mission == ()


def test_fence_and_rally_are_answered_cleanly_but_not_stored():
    with vehicle_and_client() as (_v, _s, client, _srv):
        for kind in (mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY):
            assert _download(client, kind) == []
            ack = _upload(client, [_item(0, mission_type=kind)], mission_type=kind)
            assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, kind)
            client.conn.mav.mission_clear_all_send(1, 1, kind)
            assert client.recv("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED


def test_a_lost_item_is_re_requested_then_the_upload_cancelled_and_the_old_mission_kept():
    with vehicle_and_client(**FAST) as (vehicle, _s, client, server):
        _upload(client, [_item(0), _item(1)])
        old = vehicle.mission
        # WHEN the GCS never answers the request for item 1 of a new 3-item mission
        client.conn.mav.mission_count_send(1, 1, 3, MISSION)
        assert client.recv("MISSION_REQUEST_INT").seq == 0
        client.send(_item(0, depth_m=9.0))
        requests = []
        while True:
            msg = client.recv(["MISSION_REQUEST_INT", "MISSION_ACK"])
            if msg.get_type() == "MISSION_ACK":
                break
            requests.append(msg.seq)
        # THEN item 1 was asked for 1 + retries times, then the upload was cancelled
        assert requests == [1, 1, 1] and msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        assert vehicle.mission == old and server.missions.items == old
        assert server.missions.counters.rerequests == 2


def test_a_slow_item_arrives_after_one_re_request_and_the_upload_completes():
    with vehicle_and_client(**FAST) as (vehicle, _s, client, _srv):
        items = [_item(0), _item(1)]
        client.conn.mav.mission_count_send(1, 1, 2, MISSION)
        assert client.recv("MISSION_REQUEST_INT").seq == 0
        assert client.recv("MISSION_REQUEST_INT").seq == 0  # re-requested after the timeout
        client.send(items[0])
        client.send(items[0])  # the GCS answers both requests: the duplicate is dropped
        ack = _upload_rest(client, items)
        assert ack.type == mavlink.MAV_MISSION_ACCEPTED and len(vehicle.mission) == 2


def _upload_rest(client, items):
    while True:
        msg = client.recv(["MISSION_REQUEST_INT", "MISSION_ACK"])
        if msg.get_type() == "MISSION_ACK":
            return msg
        client.send(items[msg.seq])


def test_out_of_order_items_are_dropped_and_the_expected_one_requested():
    with vehicle_and_client() as (vehicle, _s, client, server):
        items = [_item(i) for i in range(3)]
        client.conn.mav.mission_count_send(1, 1, 3, MISSION)
        assert client.recv("MISSION_REQUEST_INT").seq == 0
        client.send(items[2])  # out of order
        assert client.recv("MISSION_REQUEST_INT").seq == 0
        assert _upload_rest(client, items).type == mavlink.MAV_MISSION_ACCEPTED
        assert [i.seq for i in vehicle.mission] == [0, 1, 2] and server.missions.counters.out_of_order == 1


def test_bad_items_end_the_upload_with_the_matching_error_and_keep_the_old_mission():
    cases = [
        (_item(1, command=mavlink.MAV_CMD_NAV_TAKEOFF), mavlink.MAV_MISSION_UNSUPPORTED),
        (_item(1, frame=mavlink.MAV_FRAME_LOCAL_NED), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (_item(1, lat=95.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (_item(1, lon=-181.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (_item(1, depth_m=-3.0), mavlink.MAV_MISSION_INVALID_PARAM7),  # 3 m above the surface
        (_item(1, depth_m=150.0), mavlink.MAV_MISSION_INVALID_PARAM7),  # deeper than rated
    ]
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        _upload(client, [_item(0, depth_m=7.0)])
        old = vehicle.mission
        for bad, expected in cases:
            ack = _upload(client, [_item(0), bad, _item(2)])
            assert ack.type == expected, bad
            assert vehicle.mission == old
            assert client.recv("STATUSTEXT", cond=lambda m: "old mission kept" in m.text) is not None
        assert [d.z for d in _download(client)] == [-7.0]


def test_a_mission_refused_by_the_vehicle_is_an_error_ack():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        _upload(client, [_item(0)])
        vehicle.mode = Mode.AUTO  # the test vehicle refuses to swap a running mission
        assert _upload(client, [_item(0), _item(1)]).type == mavlink.MAV_MISSION_ERROR
        assert len(vehicle.mission) == 1
        assert "mission running" in client.recv("STATUSTEXT", cond=lambda m: "Mission refused" in m.text).text


def test_a_lost_final_ack_is_sent_again_when_the_gcs_repeats_the_last_item():
    with vehicle_and_client() as (_v, _s, client, _srv):
        items = [_item(0), _item(1)]
        _upload(client, items)
        client.send(items[1])  # the GCS did not see our ACK and resends the last item
        assert client.recv("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED


def test_a_second_gcs_cannot_interleave_an_upload():
    from gcs_support import Client

    with vehicle_and_client() as (vehicle, _s, client, server):
        other = Client(system=254, component=190)
        try:
            items = [_item(0), _item(1)]
            client.conn.mav.mission_count_send(1, 1, 2, MISSION)
            assert client.recv("MISSION_REQUEST_INT").seq == 0
            # WHEN another GCS starts an upload in the middle
            count = mavlink.MAVLink_mission_count_message(1, 1, 1, MISSION)
            other.conn.port.sendto(count.pack(other.conn.mav), ("127.0.0.1", server.local_port))
            # THEN it is denied (the answer is addressed to it) and the first upload completes
            denied = client.recv("MISSION_ACK", cond=lambda m: m.target_system == 254)
            assert denied.type == mavlink.MAV_MISSION_DENIED
            client.send(items[0])
            assert _upload_rest(client, items).type == mavlink.MAV_MISSION_ACCEPTED and len(vehicle.mission) == 2
        finally:
            other.close()


def test_set_current_and_reached_items_are_broadcast():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        _upload(client, [_item(i) for i in range(3)])
        client.conn.mav.mission_set_current_send(1, 1, 2)
        current = client.recv("MISSION_CURRENT", cond=lambda m: m.seq == 2)
        assert current is not None and current.total == 3 and vehicle.mission_seq == 2
        client.conn.mav.mission_set_current_send(1, 1, 7)
        assert "No mission item 7" in client.recv("STATUSTEXT", cond=lambda m: "item 7" in m.text).text
        vehicle.mission_seq = 0
        vehicle.reach(0)
        assert client.recv("MISSION_ITEM_REACHED").seq == 0
        assert client.recv("MISSION_CURRENT", cond=lambda m: m.seq == 1) is not None


def test_mission_start_command_runs_the_uploaded_mission():
    with vehicle_and_client() as (vehicle, _s, client, _srv):
        _upload(client, [_item(0), _item(1)])
        vehicle.mode = Mode.MANUAL
        client.command_long(mavlink.MAV_CMD_MISSION_START, 0, 1)
        assert client.ack(mavlink.MAV_CMD_MISSION_START).result == mavlink.MAV_RESULT_ACCEPTED
        assert vehicle.mode is Mode.AUTO
        hb = client.recv("HEARTBEAT", cond=lambda m: m.custom_mode == Mode.AUTO)
        assert hb is not None


def test_mission_item_model_depth_convention():
    item = MissionItem(0, REL, WP, 0, 1, 0, 0, 0, 0, -435225000, 1725808000, -12.5)
    assert item.depth_m == 12.5 and math.isclose(item.lat_deg, -43.5225)
