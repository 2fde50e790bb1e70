"""MAVLink 2 signing on the GCS link, the case tests/test_gcs_signing.py leaves out: a captured
signed command re-stamped (its timestamp made newer, so it would pass the replay check) without
the key to sign it again. Unsigned, replayed and wrong-key packets are covered there."""

from __future__ import annotations

import math

from test_gcs_signing import ARM, signed  # noqa: F401  (the fixture: a signing server and a keyed client)

from cuv_hil.mavlink.gcs.dialect import mavlink

_TIMESTAMP = slice(-12, -6)  # signed frame tail: link id (1), timestamp (6, LE, 10 µs), signature (6)


def test_a_re_stamped_signed_packet_is_rejected(signed):  # noqa: F811
    vehicle, client, server = signed
    # GIVEN a signed ARM frame captured off the link (never delivered)
    frame = bytearray(mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, *[math.nan] * 6).pack(client.conn.mav))
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED
    # WHEN an attacker moves its timestamp a minute on and sends it
    stamp = int.from_bytes(frame[_TIMESTAMP], "little") + 6_000_000
    frame[_TIMESTAMP] = stamp.to_bytes(6, "little")
    client.conn.write(bytes(frame))
    client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    assert client.ack(mavlink.MAV_CMD_REQUEST_MESSAGE) is not None  # processed after the forged one
    # THEN the signature no longer matches: refused and counted, the vehicle stays disarmed,
    # and the forged timestamp did not move the stream on (the real GCS still gets through)
    assert server.signing.counters.bad_signature == 1 and server.signing.counters.replayed == 0
    assert vehicle.mode.name == "DISARMED"
    client.command_long(ARM, 1)
    assert client.ack(ARM).result == mavlink.MAV_RESULT_ACCEPTED and vehicle.mode.name == "MANUAL"
