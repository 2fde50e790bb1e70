"""Ports: the batch paths for the in-process buses deliver what the bus's own send/recv would, and step
aside (to the plain path) wherever those could behave differently."""

from __future__ import annotations

import logging
import time

import can
import pytest

from cuv_hil.esc.bus import message_of
from cuv_hil.esc.dronecan import CAN_EFF_FLAG
from cuv_hil.esc.port import BusPort, InProcBusPort, VirtualBusPort, port_of

FRAMES = [(CAN_EFF_FLAG | 0x1004060A, bytes(range(8))), (CAN_EFF_FLAG | 0x1004060A, b"\x07\x08\x60"),
          (CAN_EFF_FLAG | 0x10015515, b"\x01\x02\x03\x04\x05\x06\x07\xc1"), (CAN_EFF_FLAG | 0x1004060B, b"")]
FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel", "dlc", "data", "is_fd",
          "is_rx", "bitrate_switch", "error_state_indicator")


def _fields(message: can.Message) -> tuple:
    return tuple(bytes(message.data) if name == "data" else getattr(message, name) for name in FIELDS)


@pytest.fixture
def buses(request: pytest.FixtureRequest):
    opened: list[can.BusABC] = []

    def bus(interface: str, tag: str = "", **kwargs) -> can.BusABC:
        opened.append(can.Bus(interface=interface, channel=f"{request.node.name}{tag}", **kwargs))
        return opened[-1]

    yield bus
    for b in opened:
        b.shutdown()


def _drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (message := bus.recv(timeout=0)) is not None:
        out.append(message)
    return out


def test_each_bus_gets_its_port():
    virtual = can.Bus(interface="virtual", channel="test-port-kinds")
    inproc = can.Bus(interface="inproc", channel="test-port-kinds")

    class OtherVirtual(type(virtual)):  # a subclass may change anything: the plain path
        pass

    other = OtherVirtual(channel="test-port-kinds")
    try:
        assert type(port_of(virtual)) is VirtualBusPort and type(port_of(inproc)) is InProcBusPort
        assert type(port_of(other)) is BusPort
    finally:
        for bus in (virtual, inproc, other):
            bus.shutdown()


@pytest.mark.parametrize("interface", ["virtual", "inproc"])
@pytest.mark.parametrize("own, preserve", [(False, False), (True, False), (False, True)])
def test_a_port_sends_what_the_bus_would_send(buses, interface, own, preserve):
    # GIVEN a sender (with or without its own frames back, timestamps kept or not) and two receivers,
    # and the same on a second channel
    results = []
    for tag in ("-port", "-plain"):
        sender = buses(interface, tag, receive_own_messages=own, preserve_timestamps=preserve)
        receivers = [buses(interface, tag), buses(interface, tag)]
        # WHEN the frames go out through the port on one channel and through bus.send on the other
        t0 = time.time()
        if tag == "-port":
            assert port_of(sender).send(FRAMES, {"send_errors": 0}) == FRAMES
        else:
            for can_id, data in FRAMES:
                sender.send(message_of(can_id, data))
        t1 = time.time()
        got = [_drain(bus) for bus in (sender, *receivers)]
        for messages in got:
            for m in messages:
                assert (m.timestamp == 0.0) if preserve else (t0 <= m.timestamp <= t1)
        results.append([[_fields(m)[:4] + _fields(m)[5:] for m in messages] for messages in got])
        if tag == "-port" and interface == "virtual":  # each receiver its own message
            assert all(a is not b for a, b in zip(got[1], got[2]))
        channels = {m.channel for messages in got for m in messages}
        assert channels == {sender.channel_id}
    # THEN every bus received the same messages (fields, order; the sender only with receive_own_messages)
    assert results[0] == results[1]
    assert len(results[0][0]) == (len(FRAMES) if own else 0) and len(results[0][1]) == len(FRAMES)


@pytest.mark.parametrize("interface", ["virtual", "inproc"])
def test_a_port_receives_what_recv_would_give(buses, interface):
    # GIVEN frames of every kind sent by a plain bus, twice over WHEN one receiver drains through its port
    # and the other through recv THEN the same codec frames (standard, remote and error frames keep their flags)
    sender, through_port, through_recv = buses(interface), buses(interface), buses(interface)
    messages = [message_of(can_id, data) for can_id, data in FRAMES] + [
        can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01"),
        can.Message(arbitration_id=0x5, is_extended_id=True, is_remote_frame=True, dlc=2),
        can.Message(arbitration_id=0x7, is_extended_id=True, data=bytearray(b"\x09"))]
    port = port_of(through_port)
    assert port.receive({"bus_errors": 0}) == []
    for message in messages:
        sender.send(message)
    got = port.receive({"bus_errors": 0})
    assert got == BusPort(through_recv).receive({"bus_errors": 0}) and len(got) == len(messages)
    assert all(type(data) is bytes for _, data in got)
    assert port.receive({"bus_errors": 0}) == []


@pytest.mark.parametrize("interface", ["virtual", "inproc"])
def test_filters_on_the_receiver_apply_as_recv_applies_them(buses, interface):
    # GIVEN two receivers with one filter WHEN one polls through its port and the other through recv
    # THEN they get the same, poll by poll (recv(timeout=0) gives up at the first frame filtered out)
    sender, through_port, through_recv = buses(interface), buses(interface), buses(interface)
    for bus in (through_port, through_recv):
        bus.set_filters([{"can_id": 0x10015515, "can_mask": 0x1FFFFFFF, "extended": True}])
    port_of(sender).send(FRAMES, {"send_errors": 0})
    port = port_of(through_port)
    polls = [(port.receive({"bus_errors": 0}), BusPort(through_recv).receive({"bus_errors": 0})) for _ in FRAMES]
    assert all(a == b for a, b in polls) and [frame for a, _ in polls for frame in a] == [FRAMES[2]]


def test_a_bounded_virtual_queue_takes_the_plain_path(buses):
    # GIVEN a receiver whose queue holds 8 frames WHEN 4 go out twice THEN all 8 arrive; a ninth would block
    # in VirtualBus.send, which the port leaves to it
    sender, receiver = buses("virtual"), buses("virtual", rx_queue_size=8)
    port = port_of(sender)
    assert port.send(FRAMES, {"send_errors": 0}) == FRAMES and port.send(FRAMES, {"send_errors": 0}) == FRAMES
    assert receiver.queue.full() and port_of(receiver).receive({"bus_errors": 0}) == FRAMES * 2


def test_receive_logging_goes_through_recv(buses, caplog):
    # GIVEN python-can's receive log enabled WHEN a port receives THEN each frame was logged, as recv does
    sender, receiver = buses("virtual"), buses("virtual")
    port_of(sender).send(FRAMES[:2], {"send_errors": 0})
    with caplog.at_level(9, logger="can.bus"):
        assert port_of(receiver).receive({"bus_errors": 0}) == FRAMES[:2]
    assert sum("Received" in r.getMessage() for r in caplog.records if r.name == "can.bus") == 2
    assert logging.getLogger("can.bus").isEnabledFor(9) is False


@pytest.mark.parametrize("interface", ["virtual", "inproc"])
def test_a_closed_bus_counts_every_frame_refused(buses, interface):
    bus = buses(interface)
    port = port_of(bus)
    bus.shutdown()
    counters = {"send_errors": 0, "bus_errors": 0}
    assert list(port.send(FRAMES, counters)) == [] and counters["send_errors"] == len(FRAMES)
    assert port.receive(counters) == [] and counters["bus_errors"] == 1


def test_the_plain_port_reports_which_frames_went_out():
    class Refusing(can.BusABC):
        """A bus that refuses frames with an odd first byte (a full transmit queue, say)."""

        def __init__(self) -> None:
            super().__init__(channel="refusing")
            self.sent: list[can.Message] = []

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            if msg.data and msg.data[0] % 2:
                raise can.CanOperationError("transmit buffer full")
            self.sent.append(msg)

        def _recv_internal(self, timeout):
            return None, False

    bus = Refusing()
    frames = [(CAN_EFF_FLAG | 5, bytes([k])) for k in range(5)]
    counters = {"send_errors": 0}
    assert BusPort(bus).send(frames, counters) == [frames[0], frames[2], frames[4]] and counters["send_errors"] == 2
    assert [m.data for m in bus.sent] == [b"\x00", b"\x02", b"\x04"]
    bus.shutdown()
