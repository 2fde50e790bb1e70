"""The in-process python-can bus keeps the virtual bus's semantics (delivery, order, own frames, filters, blocking)."""

from __future__ import annotations

import threading
import time

import can
import pytest

from cuv_hil.esc.bus import open_bus
from cuv_hil.esc.inproc_bus import InProcBus
from cuv_hil.esc.params import BusParams


def _frame(arbitration_id: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=arbitration_id, is_extended_id=True, data=data)


@pytest.fixture
def buses(request: pytest.FixtureRequest):
    opened: list[can.BusABC] = []

    def bus(**kwargs) -> can.BusABC:
        opened.append(can.Bus(interface="inproc", channel=request.node.name, **kwargs))
        return opened[-1]

    yield bus
    for b in opened:
        b.shutdown()


def test_the_entry_point_opens_an_inproc_bus_from_config():
    # GIVEN the bus config naming the interface; WHEN opened THEN python-can found our class through its plugin entry point
    bus = open_bus(BusParams(interface="inproc", channel="test-entry-point"))
    try:
        assert isinstance(bus, InProcBus)
    finally:
        bus.shutdown()


def test_every_other_bus_on_the_channel_gets_each_frame_in_order_and_the_sender_none(buses):
    a, b, c = buses(), buses(), buses()
    for i in range(3):
        a.send(_frame(0x100 + i))
    for receiver in (b, c):
        got = [receiver.recv(timeout=0) for _ in range(3)]
        assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102]
        assert all(m.is_rx and m.channel == a.channel_id for m in got)
        assert receiver.recv(timeout=0) is None
    assert a.recv(timeout=0) is None


def test_another_channel_hears_nothing(buses):
    a = buses()
    other = can.Bus(interface="inproc", channel="some-other-channel")
    try:
        a.send(_frame(1))
        assert other.recv(timeout=0) is None
    finally:
        other.shutdown()


def test_own_frames_come_back_only_when_asked_and_marked_as_sent(buses):
    a, b = buses(receive_own_messages=True), buses()
    a.send(_frame(7))
    own = a.recv(timeout=0)
    assert own.arbitration_id == 7 and not own.is_rx
    assert b.recv(timeout=0).is_rx


def test_a_sender_reusing_its_message_does_not_change_what_was_received(buses):
    a, b = buses(), buses()
    frame = _frame(5, b"\xaa\xbb")
    a.send(frame)
    frame.data[0] = 0x00
    frame.arbitration_id = 6
    got = b.recv(timeout=0)
    assert got.arbitration_id == 5 and bytes(got.data) == b"\xaa\xbb"


def test_timestamps_are_the_send_time_unless_preserved(buses):
    a, b, keep = buses(), buses(), buses(preserve_timestamps=True)
    frame = can.Message(timestamp=12.5, arbitration_id=1, data=b"\x00")
    before = time.time()
    a.send(frame)
    assert b.recv(timeout=0).timestamp >= before
    keep.recv(timeout=0)  # a's frame
    keep.send(frame)
    assert b.recv(timeout=0).timestamp == 12.5


def test_filters_apply(buses):
    a, b = buses(), buses(can_filters=[{"can_id": 0x200, "can_mask": 0x7F0, "extended": True}])
    for arbitration_id in (0x100, 0x205, 0x300):
        a.send(_frame(arbitration_id))
    # BusABC.recv's rule: a frame the filters refuse is skipped while the timeout has time left
    assert b.recv(timeout=1.0).arbitration_id == 0x205
    assert b.recv(timeout=0.01) is None


def test_a_blocked_recv_wakes_on_a_frame_from_another_thread_and_times_out_without_one(buses):
    a, b = buses(), buses()
    t0 = time.monotonic()
    assert b.recv(timeout=0.05) is None
    assert time.monotonic() - t0 >= 0.04
    sender = threading.Timer(0.05, lambda: a.send(_frame(9)))
    sender.start()
    try:
        got = b.recv(timeout=5.0)
    finally:
        sender.join()
    assert got is not None and got.arbitration_id == 9


def test_a_closed_bus_refuses_and_leaves_the_channel(buses):
    a, b = buses(), buses()
    b.shutdown()
    a.send(_frame(1))  # nobody left to receive: not an error, as on a real bus
    with pytest.raises(can.CanOperationError):
        b.send(_frame(1))
    with pytest.raises(can.CanOperationError):
        b.recv(timeout=0)
