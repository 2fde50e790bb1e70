"""The fast codec of the HIL link's hot messages against pymavlink, its reference.

Packing must give pymavlink's bytes, parsing pymavlink's message objects (same class, same
attributes), over randomized field values; every input the fast path does not take must
come back as ``None`` (pymavlink then parses it), and a link must count exactly what it
counted with pymavlink alone.
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink import codec, hil
from cuv_hil.mavlink.connection import Link

HOT = [mavlink2.mavlink_map[i] for i in codec.HOT_MESSAGE_IDS]
_RANGES = {
    "uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF), "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF), "int32_t": (-0x80000000, 0x7FFFFFFF),
    "uint64_t": (0, 0xFFFFFFFFFFFFFFFF), "int64_t": (-(1 << 63), (1 << 63) - 1),
}


def _scalar(rng: random.Random, ftype: str):
    if rng.random() < 0.3:  # zeros, so that trailing-zero truncation is exercised
        return 0.0 if ftype in ("float", "double") else 0
    if ftype == "float":
        special = rng.random()
        if special < 0.05:
            return math.nan
        if special < 0.1:
            return rng.choice((math.inf, -math.inf, -0.0))
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    if ftype == "double":
        return rng.uniform(-1e9, 1e9)
    lo, hi = _RANGES[ftype]
    return rng.randint(lo, hi)


def random_message(cls, rng: random.Random, zero: bool = False):
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        count = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if zero:
            values.append([0.0 if ftype == "float" else 0] * count if count else (0.0 if ftype == "float" else 0))
        elif count:
            values.append([_scalar(rng, ftype) for _ in range(count)])
        else:
            values.append(_scalar(rng, ftype))
    return cls(*values)


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN and -0.0 told from 0.0 (bit patterns of floats)."""
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, (list, tuple)) and type(a) is type(b):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, mavlink2.MAVLink_header):
        return type(b) is mavlink2.MAVLink_header and vars(a) == vars(b)
    return type(a) is type(b) and a == b


def same_message(a, b) -> bool:
    va, vb = vars(a), vars(b)
    return type(a) is type(b) and va.keys() == vb.keys() and all(same(va[k], vb[k]) for k in va)


def pymavlink_parse(data: bytes) -> list:
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_buffer(data) or []


@pytest.mark.parametrize("cls", HOT, ids=[c.msgname for c in HOT])
def test_pack_is_byte_identical_to_pymavlink(cls):
    rng = random.Random(cls.id)
    for trial in range(300):
        msg = random_message(cls, rng, zero=trial == 0)  # all zeros: one payload byte kept
        seq, system, component = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        mav = mavlink2.MAVLink(None, system, component)
        mav.seq = seq
        assert codec.FrameCodec(mav).pack(msg) == bytes(msg.pack(mav))


@pytest.mark.parametrize("cls", HOT, ids=[c.msgname for c in HOT])
def test_parse_makes_the_message_pymavlink_makes(cls):
    rng = random.Random(1000 + cls.id)
    fast = codec.FrameCodec(mavlink2.MAVLink(None))
    for trial in range(300):
        msg = random_message(cls, rng, zero=trial == 0)
        mav = mavlink2.MAVLink(None, rng.randint(1, 255), rng.randint(0, 255))
        mav.seq = rng.randint(0, 255)
        frame = bytes(msg.pack(mav))
        (expected,) = pymavlink_parse(frame)
        (got,) = fast.parse(frame)
        assert same_message(got, expected), (vars(got), vars(expected))
        assert got.get_seq() == mav.seq and got.get_srcSystem() == mav.srcSystem and got.get_msgId() == cls.id
        assert got == expected or any(isinstance(v, float) and math.isnan(v) for v in _flat(got))
        assert got.to_dict().keys() == expected.to_dict().keys()


def _flat(msg):
    for name in msg.fieldnames:
        value = getattr(msg, name)
        yield from (value if isinstance(value, list) else (value,))


def test_a_tick_of_several_frames_parses_in_order():
    mav = mavlink2.MAVLink(None, 1, 51)
    fast = codec.FrameCodec(mav)
    tick = [
        hil.esc_status(4000, 0, [hil.EscTelemetry(0, 1200, 16.1, 2.5), None]),
        hil.vision_speed_estimate(4000, (0.5, 0.0, 0.01), 0.01),
        hil.hil_sensor(4000, accel_mps2=(0.1, 0.0, -9.8), gyro_rads=(0.0, 0.0, 0.1)),
    ]
    frames = []
    for msg in tick:
        frames.append(fast.pack(msg))
        mav.seq += 1
    data = b"".join(frames)
    got = fast.parse(data)
    assert [m.get_type() for m in got] == ["ESC_STATUS", "VISION_SPEED_ESTIMATE", "HIL_SENSOR"]
    assert [m.get_seq() for m in got] == [0, 1, 2]
    assert all(same_message(a, b) for a, b in zip(got, pymavlink_parse(data)))


def _hot_frame(seq: int = 7) -> bytes:
    mav = mavlink2.MAVLink(None, 1, 51)
    mav.seq = seq
    return bytes(hil.hil_sensor(8000, gyro_rads=(0.1, 0.0, 0.0)).pack(mav))


def _bad_inputs() -> dict[str, bytes]:
    good = _hot_frame()
    crc_bad = bytearray(good)
    crc_bad[-1] ^= 0xFF
    signed_mav = mavlink2.MAVLink(None, 1, 51)
    signed_mav.signing.secret_key = bytes(32)
    signed_mav.signing.sign_outgoing = True
    signed = bytes(hil.hil_sensor(8000).pack(signed_mav))
    flags = bytearray(good)
    flags[2] = 0x02  # an incompat flag we do not know
    long_payload = bytearray(good)
    long_payload[1] = 200  # longer than HIL_SENSOR's payload (and than the datagram)
    heartbeat = bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink2.MAVLink(None, 1, 1)))
    unknown = bytearray(good)
    unknown[7:10] = (0xEE, 0xEE, 0x0E)
    v1 = bytes(mavlink2.MAVLink_servo_output_raw_message(1, 0, *[1500] * 16).pack(mavlink2.MAVLink(None, 1, 1), force_mavlink1=True))
    return {
        "empty": b"",
        "garbage": b"\x00\x01garbage bytes\xff" * 3,
        "garbage before a good frame": b"xx" + good,
        "a good frame, then garbage": good + b"\x00garbage",
        "cut in half": good[: len(good) // 2],
        "cut header": good[:5],
        "CRC broken": bytes(crc_bad),
        "a good frame, then a CRC-broken one": good + bytes(crc_bad),
        "signed": signed,
        "unknown incompat flag": bytes(flags),
        "length past the datagram": bytes(long_payload),
        "not hot (HEARTBEAT)": heartbeat,
        "unknown id": bytes(unknown),
        "MAVLink 1": v1,
    }


@pytest.mark.parametrize("name", list(_bad_inputs()))
def test_anything_but_whole_good_hot_frames_is_left_to_pymavlink(name):
    data = _bad_inputs()[name]
    got = codec.FrameCodec(mavlink2.MAVLink(None)).parse(data)
    assert got == [] if name == "empty" else got is None


def test_a_payload_longer_than_the_message_is_left_to_pymavlink():
    # A newer dialect's extension fields: pymavlink accepts and ignores the tail; so must the link.
    mav = mavlink2.MAVLink(None, 1, 1)
    msg = hil.servo_output_raw(5, [1500] * 16)
    payload = msg.unpacker.pack(5, *[1500] * 8, 0, *[1500] * 8) + b"\x01\x02"
    frame = bytes(msg._pack(mav, msg.crc_extra, payload))
    assert codec.FrameCodec(mavlink2.MAVLink(None)).parse(frame) is None
    assert pymavlink_parse(frame)[0].get_type() == "SERVO_OUTPUT_RAW"


def test_signing_falls_back_to_pymavlink_both_ways():
    mav = mavlink2.MAVLink(None, 1, 51)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = 1000
    msg = hil.hil_sensor(8000)
    reference = mavlink2.MAVLink(None, 1, 51)
    reference.signing.secret_key = bytes(range(32))
    reference.signing.sign_outgoing = True
    reference.signing.timestamp = 1000
    frame = codec.FrameCodec(mav).pack(msg)
    assert frame == bytes(msg.pack(reference)) and frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    receiver = mavlink2.MAVLink(None)
    receiver.signing.secret_key = bytes(range(32))
    assert codec.FrameCodec(receiver).parse(_hot_frame()) is None  # a key installed: pymavlink checks


class _PymavlinkOnly:
    def pack(self, msg):
        raise AssertionError("not used")

    def parse(self, data):
        return None


def _counts(link: Link, datagrams: list[bytes]) -> tuple[dict, list]:
    out: list = []
    for data in datagrams:
        link._parse(data, out)
    return link.counters.as_dict(), [(m.get_type(), m.get_seq(), m.get_srcComponent()) for m in out]


def test_a_link_counts_exactly_what_it_counted_with_pymavlink_alone():
    # GIVEN good, foreign, bad and mutated datagrams
    rng = random.Random(4)
    foreign_mav = mavlink2.MAVLink(None, 9, 9)
    foreign = bytes(hil.hil_sensor(4000).pack(foreign_mav))
    seeds = [_hot_frame(s) for s in range(5)] + [foreign, _hot_frame() + foreign]
    datagrams = list(_bad_inputs().values()) + seeds
    for _ in range(400):
        data = bytearray(rng.choice(seeds) * rng.randint(1, 3))
        for _ in range(rng.randint(0, 3)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if rng.random() < 0.3:
            data = data[: rng.randrange(len(data) + 1)]
        datagrams.append(bytes(data))
    # WHEN a link with the fast codec and one with pymavlink alone parse them
    links = [Link("udpout:127.0.0.1:9", name=n, source_system=1, source_component=1, peer=(1, 51)) for n in ("fast", "ref")]
    try:
        links[1]._codec = _PymavlinkOnly()
        fast, reference = (_counts(link, datagrams) for link in links)
    finally:
        for link in links:
            link.close()
    # THEN the counters and the accepted messages are the same
    assert fast == reference
    assert fast[0]["received"] > 0 and fast[0]["bad"] > 0 and fast[0]["unexpected_source"] > 0


# --------------------------------------------------------------------------- lazily decoded messages


def _truth_frame() -> tuple[bytes, object]:
    mav = mavlink2.MAVLink(None, 1, 51)
    mav.seq = 9
    msg = random_message(mavlink2.MAVLink_hil_state_quaternion_message, random.Random(5))
    return bytes(msg.pack(mav)), msg


def test_a_lazy_message_decodes_at_its_first_read_and_keeps_what_was_set_before():
    # GIVEN a link's codec, which parses HIL_STATE_QUATERNION lazily
    frame, sent = _truth_frame()
    fast = codec.FrameCodec(mavlink2.MAVLink(None), lazy_ids=codec.LAZY_MESSAGE_IDS)
    (expected,) = pymavlink_parse(frame)
    (got,) = fast.parse(frame)
    # THEN before any read: no fields, but the header and bytes the tap and the counters use
    assert vars(got).keys() == {"_header", "_msgbuf", "_cuv_undecoded"} and got._msgbuf == expected._msgbuf
    assert got.get_msgId() == expected.get_msgId() and got.get_seq() == 9 and got.get_srcComponent() == 51
    assert "lat" not in vars(got)
    # WHEN a field is set and then another read THEN the set one stays, the others are the frame's
    got.lat = 12345
    assert got.lon == expected.lon and got.lat == 12345 and "_cuv_undecoded" not in vars(got)
    got.lat = expected.lat
    assert same_message(got, expected) and got == expected and str(got) == str(expected)
    # AND pymavlink's accessors read what they read of its own message
    (other,) = fast.parse(frame)
    assert other.get_type() == "HIL_STATE_QUATERNION" and other.get_crc() == expected.get_crc()
    assert other.get_payload() == expected.get_payload() and same_message(other, expected)
    # AND a name no message has is the AttributeError it always was
    (other,) = fast.parse(frame)
    with pytest.raises(AttributeError, match="'MAVLink_hil_state_quaternion_message' object has no attribute 'nope'"):
        other.nope
    assert same_message(other, expected)


def test_a_lazy_message_copies_pickles_and_packs_as_pymavlinks():
    import copy
    import pickle

    frame, _ = _truth_frame()
    fast = codec.FrameCodec(mavlink2.MAVLink(None), lazy_ids=codec.LAZY_MESSAGE_IDS)
    (expected,) = pymavlink_parse(frame)
    for make in (lambda m: m, copy.copy, copy.deepcopy, lambda m: pickle.loads(pickle.dumps(m))):
        (got,) = fast.parse(frame)
        other = make(got)
        assert other.to_dict() == expected.to_dict() and same_message(other, expected)
        mav = mavlink2.MAVLink(None, 1, 51)
        mav.seq = 9
        (again,) = fast.parse(frame)
        assert bytes(again.pack(mav)) == frame  # pymavlink's own pack reads the fields: they decode


def test_a_message_with_a_field_named_as_a_class_attribute_is_never_lazy():
    # RAW_IMU's field ``id`` would read the class's message id until decoded: it is decoded at once
    cls = mavlink2.MAVLink_raw_imu_message
    msg = random_message(cls, random.Random(2))
    msg.id = 3
    frame = bytes(msg.pack(mavlink2.MAVLink(None)))
    (got,) = codec.FrameCodec(mavlink2.MAVLink(None), (cls.id,), lazy_ids=(cls.id,)).parse(frame)
    assert vars(got)["id"] == 3 and "_cuv_undecoded" not in vars(got)
    (got,) = codec.FrameCodec(mavlink2.MAVLink(None), (cls.id,), lazy_ids=(cls.id,), lazy_rest=True).parse(frame)
    assert vars(got)["id"] == 3 and got.id == 3 and "_type" not in vars(got) and got.get_type() == "RAW_IMU"


def test_a_links_messages_carry_their_fields_and_get_the_rest_at_the_first_read():
    # GIVEN a link's codec (lazy_rest): a HIL_SENSOR has its header, bytes and fields at once
    mav = mavlink2.MAVLink(None, 1, 51)
    frame = bytes(hil.hil_sensor(4000, accel_mps2=(0.1, 0.0, -9.8), gyro_rads=(0.0, 0.0, 0.1)).pack(mav))
    fast = codec.FrameCodec(mavlink2.MAVLink(None), lazy_ids=codec.LAZY_MESSAGE_IDS, lazy_rest=True)
    (expected,) = pymavlink_parse(frame)
    (got,) = fast.parse(frame)
    assert vars(got).keys() == {"_header", "_msgbuf", "_cuv_undecoded"} | set(expected.fieldnames)
    assert got.xacc == expected.xacc and got.time_usec == 4000 and "_type" not in vars(got)
    # WHEN pymavlink's accessors read the rest THEN it is pymavlink's message
    assert got.get_type() == "HIL_SENSOR" and got.get_crc() == expected.get_crc() and same_message(got, expected)
