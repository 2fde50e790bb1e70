"""MAVLink 2 signing on the GCS link, and the loopback-only default."""

from __future__ import annotations

import math

import pytest
from gcs_support import Client, SimpleStore, SimpleVehicle, default_defs, gcs_params, running

from cuv_hil.clock import wall_time_ns
from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.server import GcsServer, check_loopback
from cuv_hil.mavlink.gcs.signing import key_from_passphrase, load_key, timestamp_10us

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
PASSPHRASE = "correct horse battery staple"


@pytest.fixture
def signed(tmp_path):
    """A server with signing on, and a client holding the right key (signing too)."""
    key_file = tmp_path / "gcs.key"
    key_file.write_text(PASSPHRASE + "\n")
    vehicle = SimpleVehicle()
    client = Client()
    client.conn.setup_signing(key_from_passphrase(PASSPHRASE), sign_outgoing=True, link_id=3,
                              initial_timestamp=timestamp_10us(wall_time_ns()))  # fmt: skip
    server = GcsServer(
        gcs_params(client.port, **{"signing.passphrase_file": str(key_file)}), vehicle, SimpleStore(vehicle, default_defs())
    )
    try:
        with running(server):
            client.connect()
            yield vehicle, client, server
    finally:
        client.close()


def _raw(client: Client, msg) -> bytes:
    return msg.pack(client.conn.mav)


def test_signed_commands_are_accepted_and_our_messages_are_signed(signed):
    vehicle, client, server = signed
    client.command_long(ARM, 1)
    ack = client.ack(ARM)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and vehicle.mode.name == "MANUAL"
    assert ack.get_signed() and client.conn.mav.signing.goodsig_count > 0
    assert server.signing.counters.signed_accepted >= 2  # the GCS heartbeat and the command


def test_unsigned_commands_are_rejected_and_counted_but_heartbeats_pass(signed):
    vehicle, client, server = signed
    plain = Client()  # a second sender without the key
    try:
        cmd = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, *[math.nan] * 6)
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        before = server.heartbeat.gcs_heartbeats
        for msg in (cmd, hb):
            plain.conn.port.sendto(msg.pack(plain.conn.mav), ("127.0.0.1", server.local_port))
        # a signed request afterwards: once it is answered, both unsigned ones were processed
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None
        assert server.signing.counters.unsigned_rejected == 1 and vehicle.mode.name == "DISARMED"
        assert server.heartbeat.gcs_heartbeats > before and server.signing.counters.unsigned_accepted >= 1
    finally:
        plain.close()


def test_a_replayed_signed_packet_is_rejected(signed):
    vehicle, client, server = signed
    frame = _raw(client, mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, *[math.nan] * 6))
    client.conn.write(frame)
    assert client.ack(ARM).result == mavlink.MAV_RESULT_ACCEPTED
    client.command_long(ARM, 0)
    assert client.ack(ARM).result == mavlink.MAV_RESULT_ACCEPTED and vehicle.mode.name == "DISARMED"
    # WHEN an attacker replays the captured ARM frame
    client.conn.write(frame)
    client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None
    # THEN it is refused and counted, the vehicle stays disarmed
    assert server.signing.counters.replayed == 1 and vehicle.mode.name == "DISARMED"
    assert server.link.counters.bad == 1  # the refused frame, nothing else


def test_a_wrong_key_is_rejected_and_cannot_lock_out_the_real_gcs(signed):
    vehicle, client, server = signed
    intruder = Client(system=255, component=190)
    try:
        # same system/component and link id as the real GCS, timestamp far in the future
        intruder.conn.setup_signing(key_from_passphrase("guess"), sign_outgoing=True, link_id=3,
                                    initial_timestamp=timestamp_10us(wall_time_ns()) + 10**10)  # fmt: skip
        cmd = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, *[math.nan] * 6)
        intruder.conn.port.sendto(cmd.pack(intruder.conn.mav), ("127.0.0.1", server.local_port))
        client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
        assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None  # the real GCS still gets through
        assert server.signing.counters.bad_signature == 1 and vehicle.mode.name == "DISARMED"
    finally:
        intruder.close()


def test_key_files_must_hold_a_passphrase(tmp_path):
    empty = tmp_path / "empty.key"
    empty.write_text("\n")
    with pytest.raises(ConfigError, match="empty"):
        load_key(empty)
    with pytest.raises(ConfigError, match="cannot read"):
        load_key(tmp_path / "missing.key")
    ok = tmp_path / "ok.key"
    ok.write_text(PASSPHRASE + "\n")
    assert load_key(ok) == key_from_passphrase(PASSPHRASE)


@pytest.mark.parametrize(
    "url", ["udpin:0.0.0.0:14550", "udpout:192.0.2.7:14550", "tcpin:10.0.0.1:5760", "udpin:[::]:14550", "udp::14550",
            "tcp:gcs.example:5760"],
)  # fmt: skip
def test_network_addresses_are_refused_unless_allowed(url):
    with pytest.raises(ConfigError, match="allow_non_loopback"):
        check_loopback(url, False)
    check_loopback(url, True)  # allowed explicitly: no error (nothing is opened here)


@pytest.mark.parametrize(
    "url", ["udpout:127.0.0.1:14550", "udpin:127.0.0.5:14550", "tcp:localhost:5760", "udpin:[::1]:14550", "/dev/ttyACM0"]
)
def test_loopback_and_serial_are_fine(url):
    check_loopback(url, False)


def test_the_server_refuses_to_open_a_network_address():
    vehicle = SimpleVehicle()
    params = gcs_params(14550, connection="udpin:0.0.0.0:14550")
    with pytest.raises(ConfigError, match="not a loopback address"):
        GcsServer(params, vehicle, SimpleStore(vehicle, default_defs()))
