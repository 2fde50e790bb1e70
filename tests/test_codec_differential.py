"""The fast MAVLink codec (``cuv_hil/mavlink/codec.py``) against pymavlink, differentially.

A seeded random property test over every message the codec's generator takes: the HIL link's hot
messages and the GCS telemetry the log expansion parses with it most often, and every other
message of the v2 ``common`` dialect (ESC_STATUS included) without a ``char`` field. Pymavlink is
the reference on every input: the same frame bytes (or the same exception) when packing; the same
message objects (class, header, fields bit for bit, ``_msgbuf``, ``_payload``, ``_crc``) when
parsing; and for anything the codec does not take, ``None``, so that the caller hands the whole
datagram to pymavlink. Inputs: edge values of every wire type (NaN with and without payload bits,
±inf, -0.0, float32's extremes and denormals, values that round, each integer type's ends),
numpy scalars, MAVLink 2 payloads trimmed by pymavlink and framed by other peers (not trimmed, cut
short, extensions left out, empty), compat flags, signed frames, random sequence numbers and
system/component ids, datagrams of several frames, and corrupted, cut and garbage datagrams,
which must never raise and, on a link, are counted exactly as pymavlink alone counts them.
"""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink import codec
from cuv_hil.mavlink.connection import Link, pack_frames

# the ids the log expansion hands the codec besides the hot ones (cuv_hil/log/expand.py, _fast_ids)
TELEMETRY = ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD",
             "BATTERY_STATUS", "EXTENDED_SYS_STATE", "MISSION_CURRENT", "HOME_POSITION")


def _split_dialect() -> tuple[list, list]:
    handled, refused = [], []
    for msg_id, cls in sorted(mavlink2.mavlink_map.items()):
        try:
            codec.spec_for(msg_id)
        except ValueError:
            refused.append(cls)
        else:
            handled.append(cls)
    return handled, refused


HANDLED, REFUSED = _split_dialect()
HOT = [mavlink2.mavlink_map[i] for i in codec.HOT_MESSAGE_IDS]
BUSY = HOT + [mavlink2.mavlink_map[getattr(mavlink2, f"MAVLINK_MSG_ID_{n}")] for n in TELEMETRY]
HANDLED_IDS = [cls.id for cls in HANDLED]

_INT_RANGE = {
    "uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF), "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF), "int32_t": (-0x80000000, 0x7FFFFFFF),
    "uint64_t": (0, (1 << 64) - 1), "int64_t": (-(1 << 63), (1 << 63) - 1),
}
_NUMPY_INT = {"uint8_t": np.uint8, "int8_t": np.int8, "uint16_t": np.uint16, "int16_t": np.int16,
              "uint32_t": np.uint32, "int32_t": np.int32, "uint64_t": np.uint64, "int64_t": np.int64}


def _f32(bits: int) -> float:
    return struct.unpack("<f", struct.pack("<I", bits))[0]


F32_EDGES = (
    math.nan, _f32(0x7FC00001), _f32(0xFFC12345),  # quiet NaNs, one with payload bits, one negative
    math.inf, -math.inf, 0.0, -0.0,
    _f32(0x7F7FFFFF), -_f32(0x7F7FFFFF),  # float32's largest
    _f32(0x00800000), _f32(0x00000001), -_f32(0x00000001),  # smallest normal, smallest denormals
    0.1, 1e-46, -1e-46, 3.4028235e38, 16777217.0,  # values a float32 rounds (to nearest, to 0, to its max)
)
F64_EDGES = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.7976931348623157e308, 5e-324, 2.2250738585072014e-308)


def _value(rng: random.Random, ftype: str, mode: str):
    """One value of a wire type: ``zero``, an ``edge`` of the type, or ``random`` (sometimes numpy)."""
    base = ftype.replace("_mavlink_version", "")
    is_float = base in ("float", "double")
    if mode == "zero":
        return 0.0 if is_float else 0
    if is_float:
        if mode == "edge":
            return rng.choice(F32_EDGES if base == "float" else F64_EDGES)
        x = rng.uniform(-1e6, 1e6) * 10.0 ** rng.randint(-30, 30 if base == "float" else 200) / 1e6
        return rng.choice((x, np.float64(x), np.float32(x) if base == "float" else x))
    lo, hi = _INT_RANGE[base]
    x = rng.choice((lo, hi, lo + 1, hi - 1, 1, 0)) if mode == "edge" else rng.randint(lo, hi)
    if lo <= x <= hi and rng.random() < 0.15:
        return _NUMPY_INT[base](x)
    return x


def random_message(cls, rng: random.Random):
    """A message of ``cls`` with values of every kind; often a zero tail (trimming, extensions unset)."""
    wire = list(cls.ordered_fieldnames)
    zero_from = rng.randrange(len(wire) + 1) if rng.random() < 0.4 else len(wire)
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        pos = wire.index(name)
        count = cls.array_lengths[pos]
        r = rng.random()
        mode = "zero" if pos >= zero_from or r < 0.25 else ("edge" if r < 0.5 else "random")
        if count:
            values.append([_value(rng, ftype, mode if rng.random() < 0.7 else "random") for _ in range(count)])
        else:
            values.append(_value(rng, ftype, mode))
    return cls(*values)


def same(a, b) -> bool:
    """Equal values and types, floats bit for bit (NaN payloads, -0.0), headers by their fields."""
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, mavlink2.MAVLink_header):
        return type(b) is mavlink2.MAVLink_header and vars(a) == vars(b)
    return type(a) is type(b) and a == b


def same_message(a, b) -> bool:
    va, vb = vars(a), vars(b)
    return type(a) is type(b) and va.keys() == vb.keys() and all(same(va[k], vb[k]) for k in va)


def decoded(msg):
    """``msg`` once pymavlink's ``get_type()`` was read (a link's lazily set message then has all it has)."""
    msg.get_type()
    return msg


def _outcome(call):
    try:
        return ("frame", bytes(call()))
    except Exception as exc:  # noqa: BLE001 (the exception is the outcome compared)
        return ("raises", type(exc), str(exc))


def _mav(system: int, component: int, seq: int) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, system, component)
    mav.seq = seq
    return mav


def _identity(rng: random.Random) -> tuple[int, int, int]:
    pick = lambda: rng.choice((0, 1, 255, rng.randint(0, 255)))  # noqa: E731
    return pick(), pick(), pick()


def pymavlink_parse(data: bytes) -> tuple[list, int]:
    """pymavlink's messages of a datagram (robust parsing, as the links use it) and the bytes left over."""
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 (pymavlink raises on some headers even when robust)
        return [None], 0
    return msgs, parser.buf_len()


def reframe(msg_id: int, crc_extra: int, payload: bytes, seq: int, system: int, component: int,
            compat: int = 0, incompat: int = 0) -> bytes:
    """A MAVLink 2 frame as any peer may build it (pymavlink's CRC, not the codec's)."""
    body = bytes((len(payload), incompat, compat, seq, system, component)) + msg_id.to_bytes(3, "little") + payload
    crc = mavlink2.x25crc(body)
    crc.accumulate(bytes((crc_extra,)))
    return b"\xfd" + body + struct.pack("<H", crc.crc)


def _trials(cls) -> int:
    return 100 if cls in BUSY else 10


# ------------------------------------------------------------------------------------ coverage


def test_the_generator_takes_the_hot_and_telemetry_messages_and_refuses_only_char_fields():
    assert set(BUSY) <= set(HANDLED)
    assert len(HANDLED) > 150 and mavlink2.mavlink_map[codec.esc_status.MAVLINK_MSG_ID_ESC_STATUS] in HANDLED
    assert REFUSED and all("char" in cls.fieldtypes for cls in REFUSED)
    assert not any("char" in cls.fieldtypes for cls in HANDLED)
    with pytest.raises(ValueError, match="char field"):
        codec.FrameCodec(mavlink2.MAVLink(None), [mavlink2.MAVLINK_MSG_ID_STATUSTEXT])


# ------------------------------------------------------------------------------------ packing


@pytest.mark.parametrize("cls", HANDLED, ids=[c.msgname for c in HANDLED])
def test_pack_gives_pymavlinks_frame_or_its_exception(cls):
    rng = random.Random(f"pack {cls.id}")
    for _ in range(_trials(cls)):
        msg = random_message(cls, rng)
        system, component, seq = _identity(rng)
        fast_mav, ref_mav = _mav(system, component, seq), _mav(system, component, seq)
        got = _outcome(lambda: codec.FrameCodec(fast_mav, [cls.id]).pack(msg))
        expected = _outcome(lambda: msg.pack(ref_mav))
        assert got == expected, (cls.msgname, vars(msg))


def _break_one_field(cls, rng: random.Random):
    """A message with one field pymavlink cannot pack: out of its range, too large a float, a wrong type, a short array."""
    msg = random_message(cls, rng)
    name = rng.choice(cls.fieldnames)
    ftype = cls.fieldtypes[cls.fieldnames.index(name)].replace("_mavlink_version", "")
    count = cls.array_lengths[cls.ordered_fieldnames.index(name)]
    if count and rng.random() < 0.4:
        setattr(msg, name, getattr(msg, name)[: rng.randrange(count)])  # short: IndexError in both
        return msg
    if ftype in ("float", "double"):
        bad = rng.choice((1e39 if ftype == "float" else "x", "1.5", None))
    else:
        lo, hi = _INT_RANGE[ftype]
        bad = rng.choice((lo - 1, hi + 1, 1.5, "7", None, 1 << 70))
    if count:
        value = list(getattr(msg, name))
        value[rng.randrange(count)] = bad
        setattr(msg, name, value)
    else:
        setattr(msg, name, bad)
    return msg


@pytest.mark.parametrize("cls", BUSY, ids=[c.msgname for c in BUSY])
def test_a_message_pymavlink_cannot_pack_raises_pymavlinks_error(cls):
    rng = random.Random(f"bad pack {cls.id}")
    for _ in range(60):
        msg = _break_one_field(cls, rng)
        got = _outcome(lambda: codec.FrameCodec(_mav(1, 1, 0), [cls.id]).pack(msg))
        expected = _outcome(lambda: msg.pack(_mav(1, 1, 0)))
        assert got == expected, (cls.msgname, vars(msg))
    # AND an identity out of a byte's range too (a system id of 256): pymavlink's struct.error
    msg = random_message(cls, rng)
    assert _outcome(lambda: codec.FrameCodec(_mav(256, 1, 0)).pack(msg)) == _outcome(lambda: msg.pack(_mav(256, 1, 0)))


def test_signed_packing_is_pymavlinks_with_the_same_signing_state_after():
    rng = random.Random(5)
    for cls in BUSY:
        msg = random_message(cls, rng)
        mavs = []
        for _ in range(2):
            mav = _mav(1, 51, rng.randint(0, 255) if not mavs else mavs[0].seq)
            mav.signing.secret_key = bytes(range(32))
            mav.signing.sign_outgoing = True
            mav.signing.link_id = 3
            mav.signing.timestamp = 123456789
            mavs.append(mav)
        fast = codec.FrameCodec(mavs[0]).pack(msg)
        assert fast == bytes(msg.pack(mavs[1])) and fast[2] & mavlink2.MAVLINK_IFLAG_SIGNED
        assert mavs[0].signing.timestamp == mavs[1].signing.timestamp == 123456790


def test_sequence_numbers_wrap_as_pymavlinks_send():
    # GIVEN 600 hot messages sent from sequence 250 on, by pymavlink's send and by the link's packer
    rng = random.Random(6)
    msgs = [random_message(rng.choice(HOT), rng) for _ in range(600)]
    written: list[bytes] = []

    class File:
        def write(self, data):
            written.append(bytes(data))

    sender = mavlink2.MAVLink(File(), 7, 51)
    sender.seq = 250
    for msg in msgs:
        sender.send(msg)
    mav = _mav(7, 51, 250)
    # THEN the bytes are the same, and the sequence numbers run 250 ... 255, 0, 1, ...
    assert pack_frames(codec.FrameCodec(mav), mav, msgs) == b"".join(written)
    assert [f[4] for f in written[:8]] == [250, 251, 252, 253, 254, 255, 0, 1] and mav.seq == sender.seq


# ------------------------------------------------------------------------------------ parsing


@pytest.mark.parametrize("lazy", [False, True], ids=["eager", "lazy"])
@pytest.mark.parametrize("cls", HANDLED, ids=[c.msgname for c in HANDLED])
def test_parse_makes_pymavlinks_message_from_any_peers_framing(cls, lazy):
    rng = random.Random(f"parse {cls.id}")
    fast = codec.FrameCodec(mavlink2.MAVLink(None), HANDLED_IDS, lazy_ids=HANDLED_IDS if lazy else (), lazy_rest=lazy)
    size = cls.unpacker.size
    for _ in range(_trials(cls)):
        msg = random_message(cls, rng)
        system, component, seq = _identity(rng)
        try:
            frame = bytes(msg.pack(_mav(system, component, seq)))
        except Exception:  # noqa: BLE001 (a value the wire cannot carry: packing is tested above)
            continue
        full = frame[10:-2] + bytes(size - frame[1])
        # pymavlink's trimmed frame; untrimmed (a C peer that does not trim); cut anywhere (extensions
        # left out by an older peer, or zero bytes dropped), down to an empty payload; compat flags set
        variants = [frame, reframe(cls.id, cls.crc_extra, full, seq, system, component)]
        variants += [reframe(cls.id, cls.crc_extra, full[:n], seq, system, component) for n in (0, rng.randint(0, size))]
        variants.append(reframe(cls.id, cls.crc_extra, full, seq, system, component, compat=rng.randint(1, 255)))
        for data in variants:
            expected, left = pymavlink_parse(data)
            got = fast.parse(data)
            assert got is not None and left == 0 and len(got) == len(expected) == 1, (cls.msgname, data)
            if lazy:  # THEN the header and bytes as pymavlink's (and the fields, if they cannot wait), the first read sets the rest
                state, reference = dict(vars(got[0])), vars(expected[0])
                now = {"_header", "_msgbuf"} | (set() if codec.spec_for(cls.id).lazy_ok else set(cls.fieldnames))
                assert state.pop("_cuv_undecoded") is True and state.keys() == now
                assert all(same(state[k], reference[k]) for k in state), (cls.msgname, state, reference)
                later = ["_payload", "_crc", "_type", "_fieldnames", "_instance_field"]
                name = rng.choice(later + (cls.fieldnames if codec.spec_for(cls.id).lazy_ok else []))
                assert same(getattr(got[0], name), getattr(expected[0], name))
            assert same_message(got[0], expected[0]), (cls.msgname, vars(got[0]), vars(expected[0]))
            assert got[0].get_srcSystem() == system and got[0].get_srcComponent() == component
            assert got[0].get_seq() == seq and got[0].to_dict().keys() == expected[0].to_dict().keys()
            assert str(got[0]) == str(expected[0])


def test_a_datagram_of_several_frames_from_several_senders_parses_as_pymavlink_does():
    rng = random.Random(8)
    fast = codec.FrameCodec(mavlink2.MAVLink(None), HANDLED_IDS)
    for _ in range(300):
        frames = []
        while len(frames) < rng.randint(1, 6):
            try:
                frames.append(bytes(random_message(rng.choice(BUSY if rng.random() < 0.7 else HANDLED), rng)
                                    .pack(_mav(*_identity(rng)))))
            except Exception:  # noqa: BLE001
                continue
        data = b"".join(frames)
        expected, left = pymavlink_parse(data)
        got = fast.parse(data)
        assert got is not None and left == 0 and len(got) == len(expected) == len(frames)
        assert all(same_message(a, b) for a, b in zip(got, expected))


def test_what_the_codec_does_not_take_is_none_for_pymavlink():
    rng = random.Random(9)
    hot = codec.FrameCodec(mavlink2.MAVLink(None))  # hot messages only, as a link has it
    cls = mavlink2.MAVLink_hil_sensor_message  # (its field "id" hides the class's message id on an instance)
    msg = random_message(cls, rng)
    frame = bytes(msg.pack(_mav(1, 51, 3)))
    payload = frame[10:-2] + bytes(msg.unpacker.size - frame[1])
    heartbeat = bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_mav(1, 1, 0)))
    signed_mav = _mav(1, 51, 0)
    signed_mav.signing.secret_key = bytes(32)
    signed_mav.signing.sign_outgoing = True
    cases = {
        "a payload longer than the message (a newer dialect's extensions)":
            reframe(cls.id, cls.crc_extra, payload + b"\x01\x02", 3, 1, 51),
        "an unknown incompat flag": reframe(cls.id, cls.crc_extra, payload, 3, 1, 51, incompat=0x02),
        "a message of the dialect the link does not handle fast": heartbeat,
        "a frame, then a non-hot one": frame + heartbeat,
        "signed, no key installed": bytes(msg.pack(signed_mav)),
        "MAVLink 1": bytes(msg.pack(_mav(1, 51, 0), force_mavlink1=True)),
    }
    for name, data in cases.items():
        assert hot.parse(data) is None, name
        expected, _ = pymavlink_parse(data)
        # pymavlink parses each, but for the unknown flag, which it counts as bad data
        assert expected and expected[0] is not None, name
        assert isinstance(expected[0], mavlink2.MAVLink_bad_data) == ("incompat" in name), name
    # a key installed: pymavlink checks every frame's signature, so the codec takes none
    keyed = mavlink2.MAVLink(None)
    keyed.signing.secret_key = bytes(32)
    assert codec.FrameCodec(keyed).parse(frame) is None
    # pymavlink told to skip CRC checks: the codec (which checks) stands aside
    ignoring = codec.FrameCodec.__new__(codec.FrameCodec)
    old = mavlink2.MAVLINK_IGNORE_CRC
    try:
        mavlink2.MAVLINK_IGNORE_CRC = 1
        ignoring.__init__(mavlink2.MAVLink(None))
    finally:
        mavlink2.MAVLINK_IGNORE_CRC = old
    assert ignoring.parse(frame) is None


def _mutate(rng: random.Random, data: bytes) -> bytes:
    out = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        kind = rng.randrange(7)
        if kind == 0 and out:
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        elif kind == 1 and out:
            out[rng.randrange(len(out))] = rng.randrange(256)
        elif kind == 2:
            out = out[: rng.randrange(len(out) + 1)]
        elif kind == 3:
            out.insert(rng.randrange(len(out) + 1), rng.choice((0xFD, 0xFE, rng.randrange(256))))
        elif kind == 4:
            out += bytes(rng.randrange(256) for _ in range(rng.randint(1, 12)))
        elif kind == 5:
            out = bytearray(bytes(rng.randrange(256) for _ in range(rng.randint(1, 12)))) + out
        elif out:
            i = rng.randrange(len(out))
            out[i:i] = out[: rng.randrange(1, 12)]  # a header repeated inside: a frame within a frame
    return bytes(out)


def _good_datagram(rng: random.Random, peer: tuple[int, int] | None = None) -> bytes:
    frames = []
    while len(frames) < rng.randint(1, 3):
        identity = (*peer, rng.randint(0, 255)) if peer else _identity(rng)
        try:
            frames.append(bytes(random_message(rng.choice(BUSY), rng).pack(_mav(*identity))))
        except Exception:  # noqa: BLE001
            continue
    return b"".join(frames)


def test_corrupted_cut_and_garbage_datagrams_never_raise_and_agree_with_pymavlink():
    rng = random.Random(10)
    fast = codec.FrameCodec(mavlink2.MAVLink(None), HANDLED_IDS)
    taken = 0
    for trial in range(3000):
        good = _good_datagram(rng)
        data = good[: trial % (len(good) + 1)] if trial % 10 == 0 else _mutate(rng, good)  # every cut, or a mutation
        got = fast.parse(data)  # must not raise
        expected, left = pymavlink_parse(data)
        clean = (left == 0 and all(
            m is not None and type(m) in HANDLED and m._header.incompat_flags == 0 and m._header.mlen <= m.unpacker.size
            for m in expected))
        if got is None:
            # THEN pymavlink gets the datagram; whole good frames of handled messages the codec must have taken
            assert not clean, data
            continue
        taken += 1
        assert clean and len(got) == len(expected) and all(same_message(a, b) for a, b in zip(got, expected)), data
    assert taken >= 20  # some datagrams came through whole (a cut at the end, a mutation that left a good frame)


class _PymavlinkOnly:
    def pack(self, msg):
        raise AssertionError("not used")

    def parse(self, data):
        return None


def test_a_link_counts_and_accepts_exactly_what_it_did_with_pymavlink_alone():
    # GIVEN good, foreign, cut, corrupted and garbage datagrams of the hot and telemetry messages
    rng = random.Random(11)
    datagrams = []
    for _ in range(1500):
        good = _good_datagram(rng, peer=(1, 51) if rng.random() < 0.7 else None)
        datagrams.append(good if rng.random() < 0.4 else _mutate(rng, good))
    # WHEN a link with the fast codec and one with pymavlink alone parse them
    links = [Link("udpout:127.0.0.1:9", name=n, source_system=1, source_component=1, peer=(1, 51)) for n in ("fast", "ref")]
    outs: list[list] = [[], []]
    try:
        links[1]._codec = _PymavlinkOnly()
        for data in datagrams:
            for link, out in zip(links, outs):
                link._parse(data, out)  # must not raise
    finally:
        for link in links:
            link.close()
    # THEN the counters and the accepted messages are the same, message for message
    fast, ref = (link.counters.as_dict() for link in links)
    assert fast == ref and fast["received"] > 500 and fast["bad"] > 100 and fast["unexpected_source"] > 50
    # (a link sets what its messages' readers do not read first lazily: a read of it decodes it)
    assert len(outs[0]) == len(outs[1]) and all(same_message(decoded(a), b) for a, b in zip(*outs))


@pytest.mark.parametrize("cls", HANDLED, ids=[c.msgname for c in HANDLED])
def test_a_tuple_parsed_message_carries_its_wire_tuple_and_becomes_pymavlinks_at_a_read(cls):
    # GIVEN a codec that hands every message on with its unpacked payload (as the HIL link does HIL_SENSOR)
    rng = random.Random(f"tuple {cls.id}")
    fast = codec.FrameCodec(mavlink2.MAVLink(None), HANDLED_IDS, tuple_ids=HANDLED_IDS)
    for _ in range(_trials(cls)):
        msg = random_message(cls, rng)
        system, component, seq = _identity(rng)
        try:
            frame = bytes(msg.pack(_mav(system, component, seq)))
        except Exception:  # noqa: BLE001 (a value the wire cannot carry)
            continue
        expected, _ = pymavlink_parse(frame)
        got = fast.parse(frame)[0]
        # THEN the wire tuple is the payload's, the header, bytes, time and shadowed fields are set at once
        state = dict(vars(got))
        assert state.pop("_cuv_undecoded") is True
        wire = state.pop("_cuv_fields")
        unpacked = cls.unpacker.unpack(frame[10:-2] + bytes(cls.unpacker.size - frame[1]))
        assert len(wire) == len(unpacked) and all(same(a, b) for a, b in zip(wire, unpacked))
        eager = {n for n in cls.fieldnames if hasattr(cls, n) or n == "time_usec"}
        assert state.keys() == {"_header", "_msgbuf"} | eager
        assert all(same(state[k], vars(expected[0])[k]) for k in state), cls.msgname
        # AND a read makes it pymavlink's message (no tuple left)
        assert same_message(decoded(got), expected[0]) and str(got) == str(expected[0])
