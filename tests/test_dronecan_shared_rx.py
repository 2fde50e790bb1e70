"""accept_each: several receivers fed the same frames reassemble once while they agree, and end up
exactly as if each had taken every frame on its own (transfers, counters, states)."""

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
