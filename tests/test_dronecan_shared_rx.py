"""accept_each, accept_frames, accept_frames_each: receivers fed frames together (one at a time, or a poll's
batch at once) reassemble once while they agree, and end up exactly as if each had taken every frame on its
own (transfers, counters, states)."""

from __future__ import annotations

import numpy as np

from cuv_hil.esc import dronecan as can
from cuv_hil.esc import messages as msg

NODE_IDS = (21, 22, 23, 24, 25, 26)


def _receivers() -> list[can.Receiver]:
    return [can.Receiver([msg.RAW_COMMAND], own_node_id=n, known_type_ids=msg.DATA_TYPES) for n in NODE_IDS]


def _traffic(rng: np.random.Generator, n: int) -> list[tuple[int, int, bytes]]:
    """RawCommand transfers from the gateway, some from an ESC's own ID, cut, reordered, corrupted, late."""
    out = []
    t_us = 0
    tid = 0
    while len(out) < n:
        t_us += int(rng.choice([1000, 10_000, 2_500_000]))  # now and then past the transfer timeout
        source = int(rng.choice([10, 10, 10, *NODE_IDS, 99]))
        cmd = [int(v) for v in rng.integers(-8192, 8192, int(rng.integers(0, 21)))]
        frames = can.message_frames(can.message_can_id(16, 1030, source), msg.encode_raw_command(cmd),
                                    msg.RAW_COMMAND.crc_seed, tid)
        tid += 1
        roll = rng.random()
        if roll < 0.1 and len(frames) > 1:
            frames = frames[:-1]  # the end lost: a transfer left in progress
        elif roll < 0.2 and len(frames) > 2:
            frames[1], frames[2] = frames[2], frames[1]
        elif roll < 0.3:
            can_id, data = frames[-1]
            frames[-1] = (can_id, bytes([data[0] ^ 0x01]) + data[1:])
        elif roll < 0.35:
            frames.append((can.message_can_id(16, int(rng.choice([1034, 341, 999])), source), rng.bytes(8)))
        elif roll < 0.4:
            frames.append((int(rng.integers(0, 1 << 32)), rng.bytes(int(rng.integers(0, 10)))))
        out += [(t_us + k, can_id, data) for k, (can_id, data) in enumerate(frames)]
    return out[:n]


def test_accept_each_is_each_receiver_taking_every_frame_itself() -> None:
    # GIVEN six receivers fed together and six fed one by one, some of them missing frames now and then
    rng = np.random.default_rng(3)
    shared, alone = _receivers(), _receivers()
    traffic = _traffic(rng, 20_000)
    delivered = 0
    for k, (t_us, can_id, data) in enumerate(traffic):
        live = [i for i in range(len(NODE_IDS)) if rng.random() > 0.05]  # a "dead" ESC misses the frame
        # WHEN each frame goes through accept_each for the live ones, and accept for each of them
        got = can.accept_each([shared[i] for i in live], t_us, can_id, data)
        want = [alone[i].accept(t_us, can_id, data) for i in live]
        # THEN every receiver got the same transfer
        assert got == want, f"frame {k}"
        delivered += sum(t is not None for t in want)
        if k % 500 == 0:
            for rx in (*shared, *alone):
                rx.expire(t_us)
    # AND counted the same, and holds the same transfers in progress
    assert [rx.counters for rx in shared] == [rx.counters for rx in alone]
    assert [rx._rx for rx in shared] == [rx._rx for rx in alone]
    counters = alone[0].counters
    assert delivered > 10_000 and counters["own_node"] > 0 and counters["timeout"] > 0
    assert all(counters[name] > 0 for name in ("missing_start", "bad_toggle", "bad_crc", "unexpected_start"))


def test_receivers_in_step_share_their_transfer_state() -> None:
    # GIVEN three receivers WHEN the first frame of a two-frame transfer goes to all of them at once
    receivers = _receivers()[:3]
    frames = can.message_frames(can.message_can_id(16, 1030, 10), msg.encode_raw_command([1, 2, 3, 4, 5, 6]),
                                msg.RAW_COMMAND.crc_seed, 0)
    assert len(frames) == 2
    assert can.accept_each(receivers, 0, *frames[0]) == [None] * 3
    # THEN they hold one state object (it is never changed in place)
    states = [rx._rx[(10, 1030)] for rx in receivers]
    assert states[0] is states[1] is states[2]
    # AND one that misses the end keeps it while the others complete the transfer
    done = can.accept_each(receivers[:2], 10, *frames[1])
    assert done[0] is done[1] and done[0].payload == msg.encode_raw_command([1, 2, 3, 4, 5, 6])
    assert (10, 1030) not in receivers[0]._rx and receivers[2]._rx[(10, 1030)] is states[2]


def _resplit(rng: np.random.Generator, can_id: int, payload: bytes, tid: int) -> list[tuple[int, bytes]]:
    """A transfer cut into frames of random sizes (0-7 payload bytes each), tails as a sender would set them."""
    stream = (can.crc16_ccitt(payload, msg.RAW_COMMAND.crc_seed)).to_bytes(2, "little") + payload
    pieces = []
    while stream:
        size = int(rng.integers(0, 8))
        pieces.append(stream[:size])
        stream = stream[size:]
    pieces = pieces or [b""]
    if len(pieces) == 1:
        pieces.append(b"")
    out = []
    for k, piece in enumerate(pieces):
        tail = tid | (can.TAIL_TOGGLE if k % 2 else 0) | (can.TAIL_START if k == 0 else 0)
        tail |= can.TAIL_END if k == len(pieces) - 1 else 0
        out.append((can_id, piece + bytes([tail])))
    return out


def _batches(rng: np.random.Generator, n: int) -> list[tuple[int, list[tuple[int, bytes]]]]:
    """The traffic above, plus transfers cut at odd sizes, in batches taken at one time each (as a poll takes them)."""
    traffic = _traffic(rng, n)
    for _ in range(n // 20):  # well-formed and odd cuts: a last frame of the tail byte alone, short middle frames
        at = int(rng.integers(0, len(traffic)))
        cmd = [int(v) for v in rng.integers(-8192, 8192, int(rng.integers(0, 21)))]
        cut = _resplit(rng, can.message_can_id(16, 1030, 10), msg.encode_raw_command(cmd), int(rng.integers(0, 32)))
        traffic[at:at] = [(traffic[at][0], can_id, data) for can_id, data in cut]
    out = []
    k = 0
    while k < len(traffic):
        size = int(rng.integers(1, 30))
        out.append((traffic[k][0], [(can_id, data) for _, can_id, data in traffic[k : k + size]]))
        k += size
    return out


def test_accept_frames_is_accept_of_each_frame() -> None:
    # GIVEN two receivers WHEN one takes each batch whole and the other frame by frame
    rng = np.random.default_rng(7)
    batched, alone = _receivers()[0], _receivers()[0]
    delivered = 0
    for k, (t_us, frames) in enumerate(_batches(rng, 20_000)):
        got = batched.accept_frames(t_us, frames)
        want = [t for t in (alone.accept(t_us, can_id, data) for can_id, data in frames) if t is not None]
        # THEN the same transfers, counters and transfers in progress
        assert got == want, f"batch {k}"
        assert batched.counters == alone.counters and batched._rx == alone._rx, f"batch {k}"
        delivered += len(want)
    assert delivered > 3_000 and all(alone.counters[name] > 0 for name in ("bad_length", "bad_crc", "missing_start"))


def test_accept_frames_each_is_accept_frames_of_each_receiver() -> None:
    # GIVEN six receivers fed together and six fed one by one, some missing batches now and then
    rng = np.random.default_rng(11)
    shared, alone = _receivers(), _receivers()
    for k, (t_us, frames) in enumerate(_batches(rng, 20_000)):
        live = [i for i in range(len(NODE_IDS)) if rng.random() > 0.05]
        got = can.accept_frames_each([shared[i] for i in live], t_us, frames)
        want = [[t for t in (alone[i].accept(t_us, can_id, data) for can_id, data in frames) if t is not None]
                for i in live]
        assert got == want, f"batch {k}"
    assert [rx.counters for rx in shared] == [rx.counters for rx in alone]
    assert [rx._rx for rx in shared] == [rx._rx for rx in alone]
    assert alone[0].counters["own_node"] > 0 and alone[0].counters["transfers"] > 3_000
