"""The MAVLink link: real UDP/TCP sockets on 127.0.0.1, MAVLink 2 framing, counters for what a peer gets wrong."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.errors import UserError
from cuv_hil.launch import free_udp_port
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.connection import Link

PLANT = (1, 51)
AUTOPILOT = (1, 1)


@pytest.fixture()
def pair():
    port = free_udp_port()
    server = Link(f"udpin:127.0.0.1:{port}", name="ap", source_system=1, source_component=1, peer=PLANT)
    client = Link(f"udpout:127.0.0.1:{port}", name="plant", source_system=1, source_component=51, peer=AUTOPILOT)
    yield server, client
    client.close()
    server.close()


def drain(link: Link, want: int, timeout_s: float = 2.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < deadline:
        link.wait(0.05)
        got += link.receive()
    time.sleep(0.02)  # anything extra would have arrived by now
    return got + link.receive()


def raw_frame(msg, system: int, component: int) -> bytes:
    return bytes(msg.pack(mavlink2.MAVLink(None, system, component)))


def test_messages_cross_both_ways_as_mavlink2_frames(pair):
    server, client = pair
    # GIVEN a tick's messages sent in one write
    client.send_many([hil.vision_speed_estimate(4000, (0.5, 0.0, 0.0), 0.01), hil.hil_sensor(4000, accel_mps2=(0.0, 0.0, -9.81))])
    got = drain(server, 2)
    # THEN both arrive in order
    assert [m.get_type() for m in got] == ["VISION_SPEED_ESTIMATE", "HIL_SENSOR"]
    assert got[1].get_header().mlen > 0 and got[1].get_srcComponent() == 51
    # AND the wire format is MAVLink 2 (magic 0xFD)
    assert got[1].get_msgbuf()[0] == 0xFD
    # WHEN the listening side answers, the answer reaches the sender
    server.send(hil.servo_output_raw(4000, [1500] * 6))
    back = drain(client, 1)
    assert back[0].get_type() == "SERVO_OUTPUT_RAW" and back[0].servo6_raw == 1500
    assert client.counters.sent == 2 and server.counters.received == 2
    assert server.counters.sent == 1 and client.counters.received == 1


def test_receive_never_blocks(pair):
    server, _ = pair
    t0 = time.monotonic()
    assert server.receive() == []
    assert not server.wait(0.0)
    assert time.monotonic() - t0 < 1.0


def test_garbage_and_truncated_datagrams_are_counted_and_dropped(pair):
    server, client = pair
    good = hil.hil_sensor(8000, gyro_rads=(0.1, 0.0, 0.0))
    frame = raw_frame(good, *PLANT)
    # GIVEN garbage, a frame cut in half, a frame with a broken CRC, then a good frame
    client.write_bytes(b"\x00\x01garbage bytes\xff" * 3)
    client.write_bytes(frame[: len(frame) // 2])
    broken = bytearray(frame)
    broken[-1] ^= 0xFF
    client.write_bytes(bytes(broken))
    client.write_bytes(frame)
    got = drain(server, 1)
    # THEN only the good frame comes through, and every bad datagram is counted
    assert [m.time_usec for m in got] == [8000]
    assert server.counters.bad >= 3
    assert server.counters.received == 1


def test_messages_from_an_unexpected_source_are_counted_and_dropped(pair):
    server, client = pair
    client.write_bytes(raw_frame(hil.hil_sensor(12000), 7, 7))
    client.write_bytes(raw_frame(hil.hil_sensor(16000), *PLANT))
    got = drain(server, 1)
    assert [m.time_usec for m in got] == [16000]
    assert server.counters.unexpected_source == 1


def test_a_burst_of_10k_messages_is_received_or_counted(pair):
    server, client = pair
    # GIVEN 10,000 messages, 50 per datagram (fits the default UDP receive buffer)
    for k in range(200):
        client.send_many([hil.hil_sensor(1000 * (50 * k + i)) for i in range(50)])
        if k % 20 == 19:
            server.receive()  # a reader that keeps up now and then, as the loops do
    time.sleep(0.05)
    server.receive()
    # THEN everything that arrived parsed, nothing was miscounted, the link still works
    c = server.counters
    assert c.bad == 0 and c.unexpected_source == 0
    assert 0 < c.received <= 10_000
    client.send(hil.hil_sensor(99))
    assert [m.time_usec for m in drain(server, 1)] == [99]


def test_a_datagram_the_socket_refuses_is_a_send_error_on_both_ends(pair):
    server, client = pair
    # GIVEN a server that has heard from its client (a udpin: link answers who spoke)
    client.send(hil.hil_sensor(4000))
    assert len(drain(server, 1)) == 1
    # WHEN each writes a datagram longer than UDP allows (pymavlink's write would swallow the EMSGSIZE)
    too_long = b"\xfd" * 70_000
    assert client.write_bytes(too_long) is False
    assert server.write_bytes(too_long) is False
    # THEN each counts it, sends nothing for it, and the link still works
    assert client.counters.send_errors == 1 and server.counters.send_errors == 1
    assert client.counters.sent == 1 and server.counters.sent == 0
    server.send(hil.servo_output_raw(4000, [1600] * 6))
    assert drain(client, 1)[0].servo1_raw == 1600 and server.counters.sent == 1


def test_tcp_links_work_too():
    port = free_udp_port()
    listener = Link(f"tcpin:127.0.0.1:{port}", name="ap", source_system=1, source_component=1, peer=PLANT)
    client = Link(f"tcp:127.0.0.1:{port}", name="plant", source_system=1, source_component=51, peer=AUTOPILOT)
    try:
        client.send(hil.hil_sensor(4000))
        got = drain(listener, 1)
        assert [m.time_usec for m in got] == [4000]
        listener.send(hil.servo_output_raw(4000, [1600] * 6))
        assert drain(client, 1)[0].servo1_raw == 1600
    finally:
        client.close()
        listener.close()


def test_a_connection_string_that_cannot_open_is_a_user_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        with pytest.raises(UserError, match="link x: cannot open"):
            Link(f"tcp:127.0.0.1:{port}", name="x", source_system=1, source_component=1)
    with pytest.raises(UserError):
        Link("udpin:not-a-port", name="x", source_system=1, source_component=1)


def test_wait_with_spin_sees_data_and_times_out_without(pair):
    server, client = pair
    assert not server.wait(0.05, spin_s=0.01)
    client.send(hil.hil_sensor(4000))
    assert server.wait(1.0, spin_s=0.5)
    assert [m.time_usec for m in server.receive()] == [4000]


def test_spins_that_keep_running_out_pause_spinning_longer(pair):
    server, client = pair
    # GIVEN a peer slower than the spin: 20 waits spin only at waits 1, 3, 6, 11 and 20
    # (pauses of 1, 2, 4, 8 waits), each of those spins running out
    for _ in range(20):
        assert not server.wait(0.0, spin_s=0.002)
    assert server.spin_misses == 5
    # WHEN the peer speaks while spinning is paused, the wait sees it, and bytes that came
    # within the spin's time end the pause (the peer is quick again)
    client.send(hil.hil_sensor(4000))
    assert server.wait(1.0, spin_s=0.5)
    assert [m.time_usec for m in server.receive()] == [4000]
    # THEN the next wait spins again: one that runs out is counted and pauses for one wait
    assert not server.wait(0.0, spin_s=0.002) and server.spin_misses == 6
    assert not server.wait(0.0, spin_s=0.002) and server.spin_misses == 6


def test_a_closed_link_neither_blocks_nor_raises(pair):
    server, client = pair
    server.close()
    assert server.receive() == []
    assert not server.wait(0.01)
    assert not server.wait(0.01, spin_s=0.005)


def test_a_spin_on_a_contended_core_backs_off(pair):
    server, _ = pair
    port = server.local_port
    # GIVEN a busy process on this test's only core, sending a datagram 0.2 s into its loop
    busy_loop = (
        "import socket, time\n"
        f"s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); frame = {raw_frame(hil.hil_sensor(4000), *PLANT)!r}\n"
        "start = time.monotonic(); sent = False\n"
        "while time.monotonic() - start < 3.0:\n"
        f"    if not sent and time.monotonic() - start > 0.2: s.sendto(frame, ('127.0.0.1', {port})); sent = True\n"
    )
    affinity = os.sched_getaffinity(0)
    for _attempt in range(3):  # on a very busy host the datagram may be there before the spin starts
        misses = server.spin_misses
        os.sched_setaffinity(0, {min(affinity)})
        busy = subprocess.Popen([sys.executable, "-c", busy_loop])
        try:
            pending_before = bool(server._poller(()).poll(0))
            # WHEN the link spins for it: the datagram is seen, but the core was mostly the busy loop's
            assert server.wait(10.0, spin_s=2.0)
        finally:
            os.sched_setaffinity(0, affinity)
            busy.kill()
            busy.wait()
        assert [m.time_usec for m in server.receive()] == [4000]
        if not pending_before:
            break
    # THEN the spin counts as one that did not pay (the next wait sleeps at once)
    assert server.spin_misses == misses + 1
