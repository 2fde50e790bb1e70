"""Compact link records: the loop appends bytes, the finished log holds raw and decoded messages."""

from __future__ import annotations

import base64
import shutil
import socket

import pytest

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.clock import SimClock
from cuv_hil.log import Recorder, merge, open_log, recover
from cuv_hil.log.link_tap import CanTap, MavlinkTap
from cuv_hil.mavlink.connection import Link
from log_fixtures import official_counts

pytestmark = pytest.mark.timeout(60)


def _frame(msg, system: int, component: int = 1) -> bytes:
    return msg.pack(mavlink2.MAVLink(None, srcSystem=system, srcComponent=component))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _receive_each(link: Link, port: int, clock: SimClock, datagrams: list[bytes]) -> list[list[str]]:
    """Send each datagram to ``link`` from a real socket, 4 ms of ``clock`` apart; the names of the
    messages each read handed on. The link is closed after."""
    handed = []
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            for i, datagram in enumerate(datagrams):
                clock.set(i * 4_000_000)
                peer.sendto(datagram, ("127.0.0.1", port))
                assert link.wait(5.0)
                handed.append([m.get_type() for m in link.receive()])
    finally:
        link.close()
    return handed


def test_a_read_with_garbage_and_a_stranger_logs_exactly_the_counted_messages(tmp_path):
    # GIVEN a real link that accepts only system 1, tapped by a recorder
    port = _free_port()
    link = Link(f"udpin:127.0.0.1:{port}", name="hil", source_system=2, source_component=1, peer=(1, 1))
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock)
    link.tap = MavlinkTap(rec, "/a/link/hil", "hil", clock.now_ns)
    ours = mavlink2.MAVLink_servo_output_raw_message(7, 0, *([1500] * 8))
    stranger = mavlink2.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)
    heartbeat = mavlink2.MAVLink_heartbeat_message(1, 2, 0, 0, 4, 3)
    datagrams = [
        _frame(ours, 1) + _frame(heartbeat, 1),  # healthy: the datagram is its counted messages
        _frame(ours, 1) + b"\x00garbage\x01" + _frame(stranger, 9) + _frame(heartbeat, 1),
    ]
    counted = [name for names in _receive_each(link, port, clock, datagrams) for name in names]
    assert counted == ["SERVO_OUTPUT_RAW", "HEARTBEAT"] * 2
    assert link.counters.received == 4 and link.counters.unexpected_source == 1 and link.counters.bad >= 1
    # WHEN the recorder closes (the compact records are expanded in place)
    stats = rec.close()
    # THEN the decoded topics hold exactly the counted messages, the raw topic every byte
    counts = official_counts(tmp_path / "f.mcap")
    assert counts == {"/a/link/hil": 2, "/a/link/hil/rx/SERVO_OUTPUT_RAW": 2, "/a/link/hil/rx/HEARTBEAT": 2}
    assert stats.written == counts
    log = open_log(tmp_path / "f.mcap")
    assert [base64.b64decode(m.data["data"]) for m in log.messages("/a/link/hil")] == datagrams
    beats = [m.data for m in log.messages("/a/link/hil/rx/HEARTBEAT")]
    assert [b["type"] for b in beats] == [1, 1] and all(b["autopilot"] == 2 for b in beats)
    assert {c.message_encoding for c in log.channels.values()} == {"json"} and not log.summary().foreign


def test_a_segment_left_compact_reads_as_link_bytes_and_merges_into_decoded_topics(tmp_path):
    # GIVEN a segment that was never expanded (its process was killed after the last flush)
    clock = SimClock()
    rec = Recorder(tmp_path / "seg.mcap", metadata={"segment": "plant"}, clock=clock, finalize=False)
    tap = MavlinkTap(rec, "/p/link/hil", "hil", clock.now_ns)
    can = CanTap(rec, "/p/can", "esc", clock.now_ns)
    sent = []
    for i in range(300):  # 1.2 s at 250 Hz: one flush on the way
        clock.set(i * 4_000_000)
        msg = mavlink2.MAVLink_servo_output_raw_message(i, 0, *([1500 + i] * 8))
        frame = _frame(msg, 1)
        tap.sent(frame, [msg])
        can.sent(0x80000000 | 0x1401, bytes([i % 256, 2, 3]))
        sent.append(frame)
        if i % 2:
            can.received(0x1401, bytes([i % 256]))
    shutil.copy(tmp_path / "seg.mcap", tmp_path / "killed.mcap")  # what a SIGKILL now leaves
    stats = rec.close()
    # THEN the counters count every record, both directions of a topic
    assert stats.written == {"/p/link/hil": 300, "/p/can": 450}
    # THEN our reader sees the compact records as cuv_hil.LinkBytes messages
    seg = open_log(tmp_path / "seg.mcap")
    assert not seg.summary().foreign
    raw = list(seg.messages("/p/link/hil"))
    assert [base64.b64decode(m.data["data"]) for m in raw] == sent and raw[0].schema_name == "cuv_hil.LinkBytes"
    frame0 = next(seg.messages("/p/can")).data
    assert frame0["ids"] == {"can_id": 0x1401, "extended": 1} and base64.b64decode(frame0["data"]) == bytes([0, 2, 3])
    # AND the merge expands it: raw, decoded and CAN topics, JSON only, read by the official reader
    report = merge([tmp_path / "seg.mcap"], tmp_path / "flight.mcap")
    assert report.per_topic == {"/p/link/hil": 300, "/p/link/hil/tx/SERVO_OUTPUT_RAW": 300, "/p/can": 450}
    assert report.undecoded == 0
    assert official_counts(tmp_path / "flight.mcap") == report.per_topic
    servo = [m.data["servo1_raw"] for m in open_log(tmp_path / "flight.mcap").messages("/p/link/hil/tx/SERVO_OUTPUT_RAW")]
    assert servo == [1500 + i for i in range(300)]
    # AND recover expands the killed copy up to its last flush (1.0 s: 251 ticks)
    fixed = recover(tmp_path / "killed.mcap", tmp_path / "fixed.mcap")
    assert fixed.damage and fixed.per_topic["/p/link/hil/tx/SERVO_OUTPUT_RAW"] == fixed.per_topic["/p/link/hil"] == 251
    assert official_counts(tmp_path / "fixed.mcap") == fixed.per_topic


def test_a_record_that_does_not_decode_to_its_count_is_reported(tmp_path):
    # GIVEN a tap told a write held one message, with bytes that are none
    with Recorder(tmp_path / "seg.mcap", metadata={}, clock=SimClock(), finalize=False) as rec:
        MavlinkTap(rec, "/x/link/gcs", "gcs", lambda: 5).sent(b"\xfd not a frame", [object()])
    report = merge([tmp_path / "seg.mcap"], tmp_path / "m.mcap")
    # THEN the raw bytes are kept and the merge says one record did not decode as counted
    assert report.per_topic == {"/x/link/gcs": 1} and report.undecoded == 1


def test_compact_and_json_channels_on_one_topic_are_refused(tmp_path):
    from cuv_hil.log.errors import LogSchemaError

    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.link_channel("/l", protocol="can", link="esc", direction="tx", payload="can")
        with pytest.raises(LogSchemaError):
            rec.write("/l", 0, {"x": 1})
        rec.write("/j", 0, {"x": 1})
        with pytest.raises(LogSchemaError):
            rec.link_channel("/j", protocol="can", link="esc", direction="tx", payload="can")
        with pytest.raises(LogSchemaError):
            rec.link_channel("/k", protocol="can", link="esc", direction="up", payload="can")


class _TapWithoutWhole:
    """A tap that knows only ``received``: it must be given every counted message."""

    def __init__(self) -> None:
        self.reads: list[tuple[bytes, list[str]]] = []

    def sent(self, data, msgs) -> None:
        pass

    def received(self, data, msgs) -> None:
        self.reads.append((data, [m.get_type() for m in msgs]))


def test_a_tapped_link_leaves_its_unread_messages_unmade_yet_logs_and_counts_them(tmp_path):
    # GIVEN a link that does not read the truth (set_unread), tapped by a recorder
    from cuv_hil.mavlink import hil

    port = _free_port()
    link = Link(f"udpin:127.0.0.1:{port}", name="hil", source_system=2, source_component=1, peer=(1, 1))
    link.set_unread([hil.ID_HIL_STATE_QUATERNION])
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock)
    link.tap = MavlinkTap(rec, "/a/link/hil", "hil", clock.now_ns)
    truth = hil.hil_state_quaternion(4000, euler_rad=(0.1, 0.2, 0.3), rates_rads=(0, 0, 0), lat_deg=-43.5,
                                     lon_deg=172.5, alt_m=-1.0, vel_ned_mps=(0, 0, 0), accel_body_mps2=(0, 0, 0))
    sensor = hil.hil_sensor(4000, accel_mps2=(0.0, 0.0, -9.8))
    datagrams = [
        _frame(truth, 1) + _frame(sensor, 1),  # healthy: taken whole, the truth not made
        _frame(truth, 9) + _frame(sensor, 1),  # a stranger's truth: parsed as before, one counted
        _frame(truth, 1) + _frame(sensor, 1)[:-3],  # cut short: pymavlink's, the truth handed on
    ]
    handed = _receive_each(link, port, clock, datagrams)
    # WHEN the recorder closes
    stats = rec.close()
    # THEN the healthy read handed on only the sensor, yet counted and logged both messages;
    # the others logged exactly what the link counted
    assert handed == [["HIL_SENSOR"], ["HIL_SENSOR"], ["HIL_STATE_QUATERNION"]]
    assert link.counters.received == 4 and link.counters.unexpected_source == 1 and link.counters.bad >= 1
    counts = official_counts(tmp_path / "f.mcap")
    assert counts == {"/a/link/hil": 3, "/a/link/hil/rx/HIL_STATE_QUATERNION": 2, "/a/link/hil/rx/HIL_SENSOR": 2}
    assert stats.written == counts
    log = open_log(tmp_path / "f.mcap")
    assert [base64.b64decode(m.data["data"]) for m in log.messages("/a/link/hil")] == datagrams
    assert [m.t_ns for m in log.messages("/a/link/hil")] == [0, 4_000_000, 8_000_000]


def test_a_tap_without_received_whole_gets_every_counted_message_made(tmp_path):
    # GIVEN a link with unread truth and a tap that reads each message's bytes
    from cuv_hil.mavlink import hil

    port = _free_port()
    link = Link(f"udpin:127.0.0.1:{port}", name="hil", source_system=2, source_component=1, peer=(1, 1))
    link.set_unread([hil.ID_HIL_STATE_QUATERNION])
    link.tap = tap = _TapWithoutWhole()
    truth = hil.hil_state_quaternion(4000, euler_rad=(0.0, 0.0, 0.0), rates_rads=(0, 0, 0), lat_deg=0.0,
                                     lon_deg=0.0, alt_m=0.0, vel_ned_mps=(0, 0, 0), accel_body_mps2=(0, 0, 0))
    datagram = _frame(truth, 1) + _frame(hil.hil_sensor(4000), 1)
    # WHEN a healthy datagram arrives
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            peer.sendto(datagram, ("127.0.0.1", port))
            assert link.wait(5.0)
            handed = [m.get_type() for m in link.receive()]
    finally:
        link.close()
    # THEN the tap had both messages (their bytes), and the reader them too, as before
    assert tap.reads == [(datagram, ["HIL_STATE_QUATERNION", "HIL_SENSOR"])]
    assert handed == ["HIL_STATE_QUATERNION", "HIL_SENSOR"] and link.counters.received == 2
