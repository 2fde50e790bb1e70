"""DroneCAN (UAVCAN v0) transport on classic CAN: identifiers, tail bytes, transfer CRC,
multi-frame transmission and reassembly.

Frames are ``(can_id, data)`` with ``can_id`` in the SocketCAN convention: the 29-bit
identifier plus ``CAN_EFF_FLAG`` (bit 31) for an extended frame; ``CAN_RTR_FLAG`` and
``CAN_ERR_FLAG`` mark remote and error frames. The C firmware sees the same integers.

The reassembly rules (what is dropped, and which counter it lands in) are written down in
``tests/vectors/README.md`` and checked by the shared vectors in both languages.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Iterable, Mapping, NamedTuple, Sequence

CAN_EFF_FLAG = 0x8000_0000
CAN_RTR_FLAG = 0x4000_0000
CAN_ERR_FLAG = 0x2000_0000
CAN_EFF_MASK = 0x1FFF_FFFF

FRAME_PAYLOAD_BYTES = 7  # 8 data bytes minus the tail byte
TRANSFER_TIMEOUT_US = 2_000_000  # as libcanard's CANARD_RECOVERY / transfer timeout
DEFAULT_PRIORITY = 16  # mid priority; libcanard's CANARD_TRANSFER_PRIORITY_MEDIUM

TAIL_START = 0x80
TAIL_END = 0x40
TAIL_TOGGLE = 0x20
TAIL_TID_MASK = 0x1F

COUNTER_NAMES = (
    "transfers",  # transfers delivered (not an error)
    "not_extended",  # standard 11-bit, remote or error frame
    "empty_frame",  # DLC 0: no tail byte
    "service",  # service frame: counted and ignored (not an error)
    "anonymous",  # anonymous message frame (source 0): counted and ignored
    "own_node",  # frame from our own node ID (e.g. udp_multicast echo)
    "unknown_type",  # message data type ID this codec does not know
    "not_subscribed",  # known data type this receiver does not listen to (not an error)
    "missing_start",  # a non-start frame with no transfer in progress for it
    "unexpected_start",  # a start frame while a transfer was in progress (the old one is dropped)
    "bad_toggle",  # toggle bit not as expected (missing, repeated or out-of-order frame)
    "bad_length",  # frame over 8 bytes, non-last frame under 8, or a payload length the type cannot have
    "oversize",  # payload longer than the type's maximum
    "bad_crc",  # transfer CRC mismatch
    "timeout",  # transfer not completed within TRANSFER_TIMEOUT_US of its start frame
)
ERROR_COUNTERS = frozenset(COUNTER_NAMES) - {"transfers", "service", "anonymous", "not_subscribed"}


# --------------------------------------------------------------------------- CRC


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16-CCITT (poly 0x1021, no reflection, no final xor); check '123456789' → 0x29B1.

    ``binascii.crc_hqx`` is exactly this CRC (the XMODEM/CCITT one) with a given start value.
    """
    return binascii.crc_hqx(data, crc)


def signature_crc(data_type_signature: int) -> int:
    """The transfer CRC's seed: CRC-16 from 0xFFFF over the 64-bit signature, little-endian."""
    return crc16_ccitt(data_type_signature.to_bytes(8, "little"))


# --------------------------------------------------------------------------- data types


@dataclass(frozen=True)
class DataType:
    """What the transport needs to know of a message type."""

    data_type_id: int
    full_name: str
    signature: int
    max_payload_bytes: int
    length_ok: Callable[[int], bool]  # is a payload of this many bytes decodable?

    @cached_property
    def crc_seed(self) -> int:
        return signature_crc(self.signature)

    @cached_property
    def payload_lengths(self) -> frozenset[int]:
        """Every payload length up to the maximum that ``length_ok`` accepts (a set lookup per transfer)."""
        return frozenset(n for n in range(self.max_payload_bytes + 1) if self.length_ok(n))


# --------------------------------------------------------------------------- identifiers


def message_can_id(priority: int, data_type_id: int, source_node_id: int) -> int:
    """Extended CAN ID (with CAN_EFF_FLAG) of a message frame from a node with an ID."""
    if not (0 <= priority <= 31 and 0 <= data_type_id <= 0xFFFF and 1 <= source_node_id <= 127):
        raise ValueError(f"bad message frame fields: priority {priority}, type {data_type_id}, node {source_node_id}")
    return CAN_EFF_FLAG | (priority << 24) | (data_type_id << 8) | source_node_id


# --------------------------------------------------------------------------- transmission


def transfer_frames(payload: bytes, crc_seed: int, transfer_id: int) -> list[bytes]:
    """The data fields of the frames of one transfer (classic CAN, as libcanard sends them).

    A payload of up to 7 bytes goes in one frame; longer ones get the transfer CRC
    (little-endian) in front and are cut into 7-byte pieces, each with a tail byte.
    """
    return [data for _, data in message_frames(0, payload, crc_seed, transfer_id)]


def message_frames(can_id: int, payload: bytes, crc_seed: int, transfer_id: int) -> list[tuple[int, bytes]]:
    """The frames ``(can_id, data)`` of one transfer: :func:`transfer_frames` with the identifier."""
    tid = transfer_id & TAIL_TID_MASK
    if len(payload) <= FRAME_PAYLOAD_BYTES:
        return [(can_id, bytes(payload) + _SINGLE_TAILS[tid])]
    stream = _CRC_LE.pack(binascii.crc_hqx(payload, crc_seed)) + payload
    n_frames = (len(stream) + FRAME_PAYLOAD_BYTES - 1) // FRAME_PAYLOAD_BYTES
    tails = _MULTI_FRAME_TAILS[n_frames][tid] if n_frames < _TABLE_FRAMES else _multi_frame_tails(n_frames, tid)
    # written out for the two sizes of every control step (RawCommand of 6, esc.Status): it halves the cost
    if n_frames == 2:
        return [(can_id, stream[:7] + tails[0]), (can_id, stream[7:] + tails[1])]
    if n_frames == 3:
        return [(can_id, stream[:7] + tails[0]), (can_id, stream[7:14] + tails[1]), (can_id, stream[14:] + tails[2])]
    size = FRAME_PAYLOAD_BYTES
    return [(can_id, stream[size * i : size * i + size] + tail) for i, tail in enumerate(tails)]


_CRC_LE = struct.Struct("<H")
_SINGLE_TAILS = tuple(bytes((TAIL_START | TAIL_END | tid,)) for tid in range(TAIL_TID_MASK + 1))


def _multi_frame_tails(n_frames: int, tid: int) -> tuple[bytes, ...]:
    """The tail bytes of a transfer of ``n_frames`` (>= 2) frames: start, toggles from 0, end."""
    tails = [tid | (TAIL_TOGGLE if i % 2 else 0) for i in range(n_frames)]
    tails[0] |= TAIL_START
    tails[-1] |= TAIL_END
    return tuple(bytes((tail,)) for tail in tails)


# Every multi-frame transfer up to 68 payload bytes (more than any type here), so the common case is two lookups.
_TABLE_FRAMES = 11
_MULTI_FRAME_TAILS = [[_multi_frame_tails(n, tid) for tid in range(TAIL_TID_MASK + 1)] if n >= 2 else []
                      for n in range(_TABLE_FRAMES)]


class Publisher:
    """The frames of one data type from one node, with its transfer-ID counter (modulo 32, from 0)."""

    __slots__ = ("can_id", "crc_seed", "next_transfer_id")

    def __init__(self, can_id: int, crc_seed: int) -> None:
        self.can_id = can_id  # fixed for the (priority, type, node): computed once
        self.crc_seed = crc_seed
        self.next_transfer_id = 0

    def frames(self, payload: bytes) -> list[tuple[int, bytes]]:
        tid = self.next_transfer_id
        self.next_transfer_id = (tid + 1) & TAIL_TID_MASK
        n_bytes = len(payload)
        if 7 < n_bytes <= 19 and type(payload) is bytes:  # message_frames' 2- and 3-frame cases, without the call
            can_id = self.can_id
            stream = _CRC_LE.pack(binascii.crc_hqx(payload, self.crc_seed)) + payload
            if n_bytes <= 12:
                first, last = _MULTI_FRAME_TAILS[2][tid]
                return [(can_id, stream[:7] + first), (can_id, stream[7:] + last)]
            first, middle, last = _MULTI_FRAME_TAILS[3][tid]
            return [(can_id, stream[:7] + first), (can_id, stream[7:14] + middle), (can_id, stream[14:] + last)]
        return message_frames(self.can_id, payload, self.crc_seed, tid)


class Transmitter:
    """Message frames from one node; transfer IDs count per data type, modulo 32, from 0."""

    def __init__(self, node_id: int, priority: int = DEFAULT_PRIORITY) -> None:
        message_can_id(priority, 0, node_id)  # validates the node ID and priority
        self.node_id = node_id
        self.priority = priority
        self._publishers: dict[int, Publisher] = {}

    def publisher(self, data_type: DataType) -> Publisher:
        """The node's publisher of ``data_type`` (one per type: ``frames`` goes through the same one)."""
        publisher = self._publishers.get(data_type.data_type_id)
        if publisher is None:
            can_id = message_can_id(self.priority, data_type.data_type_id, self.node_id)
            publisher = self._publishers[data_type.data_type_id] = Publisher(can_id, data_type.crc_seed)
        return publisher

    def frames(self, data_type: DataType, payload: bytes) -> list[tuple[int, bytes]]:
        return self.publisher(data_type).frames(payload)


# --------------------------------------------------------------------------- reception


class Transfer(NamedTuple):
    """One reassembled message transfer."""

    t_us: int  # time of its first frame
    priority: int
    source_node_id: int
    data_type_id: int
    transfer_id: int
    payload: bytes


# A transfer in progress: (transfer_id, toggle the next frame must carry, start_us, crc, payload so far).
# A plain tuple: never changed once made (a frame makes a new one), so receivers may share it, and
# cheaper to build than an object for the frame or two each transfer lives.
_RxState = tuple[int, int, int, int, bytes]
_START_US = 2  # index of start_us


class _Route(NamedTuple):
    refused_by_id: str | None  # counter of a frame refused before its data is looked at
    refused_by_type: str | None  # counter of a well-formed frame refused for its identifier
    data_type: DataType | None  # the subscribed type, when neither refuses it
    priority: int
    source_node_id: int
    key: tuple[int, int]  # (source node, data type): one transfer in progress per key


_ROUTES_MAX = 4096

# What one frame does to a receiver: (counters to increment, the state of its key afterwards, the
# transfer it completes). The state afterwards is _KEEP (untouched), None (no transfer in progress)
# or an _RxState. It is a pure function of (route, state before, t_us, data): receivers in the same
# state compute it once (accept_each).
_KEEP = (-1, 0, 0, 0, b"")  # a sentinel, never stored
_Effect = tuple[tuple[str, ...], "_RxState | None", "Transfer | None"]
_REFUSED = {name: ((name,), _KEEP, None) for name in COUNTER_NAMES}


def _frame_effect(route: _Route, state: _RxState | None, t_us: int, data: bytes) -> _Effect:
    """The reassembly rules of ``tests/vectors/README.md``, in their order."""
    refused_by_id, refused_by_type, data_type, priority, source, _ = route
    if refused_by_id is not None:
        return _REFUSED[refused_by_id]
    if not data:
        return _REFUSED["empty_frame"]
    n_bytes = len(data)
    if n_bytes > 8:  # CAN FD: this transport is classic CAN only
        return _REFUSED["bad_length"]
    if refused_by_type is not None:
        return _REFUSED[refused_by_type]

    tail = data[-1]
    tid = tail & TAIL_TID_MASK
    bumps: tuple[str, ...] = ()
    if state is not None and t_us - state[_START_US] > TRANSFER_TIMEOUT_US:
        bumps = ("timeout",)
        state = None

    if tail & TAIL_START:
        if state is not None:
            bumps += ("unexpected_start",)
        if tail & TAIL_TOGGLE:
            return bumps + ("bad_toggle",), None, None
        if not tail & TAIL_END:
            if n_bytes != 8:
                return bumps + ("bad_length",), None, None
            return bumps, (tid, TAIL_TOGGLE, t_us, data[0] | (data[1] << 8), bytes(data[2:7])), None
        payload = bytes(data[:-1])  # a single-frame transfer
        start_us = t_us
    else:
        if state is None or state[0] != tid:
            return bumps + ("missing_start",), state, None  # the one in progress (if any) is kept
        _, toggle, start_us, crc, buffer = state
        if (tail & TAIL_TOGGLE) != toggle:
            return bumps + ("bad_toggle",), None, None
        end = tail & TAIL_END
        if not end and n_bytes != 8:
            return bumps + ("bad_length",), None, None
        payload = buffer + data[:-1]
        if len(payload) > data_type.max_payload_bytes:
            return bumps + ("oversize",), None, None
        if not end:
            return bumps, (tid, toggle ^ TAIL_TOGGLE, start_us, crc, payload), None
        if binascii.crc_hqx(payload, data_type.crc_seed) != crc:  # crc16_ccitt
            return bumps + ("bad_crc",), None, None
        payload = bytes(payload)

    # a completed payload
    if len(payload) > data_type.max_payload_bytes:
        return bumps + ("oversize",), None, None
    if len(payload) not in data_type.payload_lengths:
        return bumps + ("bad_length",), None, None
    # Transfer(...) without its Python-level __new__: one per transfer delivered
    return bumps + ("transfers",), None, _new_tuple(Transfer, (start_us, priority, source, data_type.data_type_id, tid, payload))


_new_tuple = tuple.__new__
_START_MASK = TAIL_START | TAIL_END | TAIL_TOGGLE  # a first frame of several: start, not end, toggle 0


def _whole_transfer(route: _Route, frames: Sequence[tuple[int, bytes]], i: int, t_us: int) -> tuple[Transfer, int] | None:
    """(the transfer, the index after its last frame) that ``frames[i:]`` carries when its frames come
    in a row, all of them well formed: the multi-frame start ``frames[i]`` (8 bytes, taken with no
    transfer in progress for its key), then frames of the same identifier, toggling, with its
    transfer ID, 8 bytes but the last, the CRC right and the payload of a length the type can have.
    None when anything else happens: then the frames go through ``accept`` one by one, which counts
    what is wrong where it is.

    For such a run the per-frame rules (``_frame_effect``) bump nothing but ``transfers`` at its
    end and leave no transfer in progress, which is what the caller does."""
    can_id, first = frames[i]
    tid = first[7] & TAIL_TID_MASK
    # the second and third frames written out (every transfer of a control step has 2 or 3)
    try:
        next_id, data = frames[i + 1]
    except IndexError:
        return None
    if next_id != can_id or not data:
        return None
    tail = data[-1]
    if tail == TAIL_END | TAIL_TOGGLE | tid:
        if len(data) > 8:
            return None
        payload = first[2:7] + data[:-1]
        end = i + 2
    elif tail != TAIL_TOGGLE | tid or len(data) != 8:
        return None
    elif i + 2 < len(frames) and frames[i + 2][0] == can_id and 0 < len(frames[i + 2][1]) <= 8 \
            and frames[i + 2][1][-1] == TAIL_END | tid:  # a third frame that ends it (esc.Status)
        payload = first[2:7] + data[:7] + frames[i + 2][1][:-1]
        end = i + 3
    else:
        pieces = [first[2:7], data[:7]]
        want = tid  # the next frame's tail, END aside: toggle 0 again
        end = i + 2
        while True:
            try:
                next_id, data = frames[end]
            except IndexError:
                return None
            if next_id != can_id or not 0 < len(data) <= 8:
                return None
            tail = data[-1]
            end += 1
            if tail == TAIL_END | want:
                pieces.append(data[:-1])
                break
            if tail != want or len(data) != 8:  # a start, a wrong toggle or transfer ID, or short
                return None
            pieces.append(data[:7])
            want ^= TAIL_TOGGLE
            if 5 + 7 * (len(pieces) - 1) > route.data_type.max_payload_bytes:  # what the frames so far hold
                return None
        payload = b"".join(pieces)
    data_type = route.data_type
    if len(payload) > data_type.max_payload_bytes or len(payload) not in data_type.payload_lengths \
            or binascii.crc_hqx(payload, data_type.crc_seed) != first[0] | (first[1] << 8):
        return None
    return _new_tuple(Transfer, (t_us, route.priority, route.source_node_id, data_type.data_type_id, tid, payload)), end


class Receiver:
    """Reassembles message transfers of the subscribed types; counts and drops the rest.

    One transfer in progress per (source node, data type). Never raises on wire input.
    """

    def __init__(
        self,
        subscribed: Iterable[DataType],
        *,
        own_node_id: int | None = None,
        known_type_ids: Iterable[int] = (),
    ) -> None:
        self._types: Mapping[int, DataType] = {t.data_type_id: t for t in subscribed}
        self._known = frozenset(known_type_ids) | frozenset(self._types)
        self._own = own_node_id
        self._rx: dict[tuple[int, int], _RxState] = {}
        self._routes: dict[int, _Route] = {}  # can_id -> what the identifier decides (a pure function of it)
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)

    def accept(self, t_us: int, can_id: int, data: bytes) -> Transfer | None:
        """Take one frame; return the transfer it completes, if any."""
        route = self._routes.get(can_id)
        if route is None:
            route = self._route(can_id)
        key = route.key
        rx = self._rx
        state = rx.get(key)
        bumps, after, transfer = _frame_effect(route, state, t_us, data)
        counters = self.counters  # _apply, inlined: this runs for every frame
        for name in bumps:
            counters[name] += 1
        if after is not state and after is not _KEEP:
            if after is None:
                del rx[key]
            else:
                rx[key] = after
        return transfer

    def accept_frames(self, t_us: int, frames: Sequence[tuple[int, bytes]]) -> list[Transfer]:
        """The transfers ``frames`` (all taken at ``t_us``) complete, in order: exactly what ``accept`` of
        each frame would give and count, with a multi-frame transfer whose frames come in a row
        taken whole (:func:`_whole_transfer`)."""
        out = []
        routes = self._routes
        rx = self._rx
        accept = self.accept
        i = 0
        n = len(frames)
        while i < n:
            can_id, data = frames[i]
            route = routes.get(can_id)
            if route is None:
                route = self._route(can_id)
            if len(data) == 8 and data[7] & _START_MASK == TAIL_START and route.data_type is not None \
                    and route.key not in rx:
                whole = _whole_transfer(route, frames, i, t_us)
                if whole is not None:
                    self.counters["transfers"] += 1
                    out.append(whole[0])
                    i = whole[1]
                    continue
            transfer = accept(t_us, can_id, data)
            if transfer is not None:
                out.append(transfer)
            i += 1
        return out

    def _apply(self, key: tuple[int, int], state: _RxState | None, effect: _Effect) -> Transfer | None:
        bumps, after, transfer = effect
        counters = self.counters
        for name in bumps:
            counters[name] += 1
        if after is not state and after is not _KEEP:
            if after is None:
                del self._rx[key]
            else:
                self._rx[key] = after
        return transfer

    def _route(self, can_id: int) -> _Route:
        """What the identifier alone decides about a frame (the checks in the order ``accept`` counts them)."""
        ident = can_id & CAN_EFF_MASK
        source = ident & 0x7F
        dtid = (ident >> 8) & 0xFFFF
        data_type = None
        refused_by_id = refused_by_type = None
        if can_id & (CAN_RTR_FLAG | CAN_ERR_FLAG) or not can_id & CAN_EFF_FLAG:
            refused_by_id = "not_extended"
        elif ident & 0x80:
            refused_by_type = "service"
        elif source == 0:
            refused_by_type = "anonymous"
        elif source == self._own:
            refused_by_type = "own_node"
        else:
            data_type = self._types.get(dtid)
            if data_type is None:
                refused_by_type = "not_subscribed" if dtid in self._known else "unknown_type"
        route = _Route(refused_by_id, refused_by_type, data_type, (ident >> 24) & 0x1F, source, (source, dtid))
        if len(self._routes) >= _ROUTES_MAX:  # a peer sending random identifiers cannot grow it without bound
            self._routes.clear()
        self._routes[can_id] = route
        return route

    def expire(self, now_us: int) -> None:
        """Drop transfers whose start frame is older than the transfer timeout."""
        if not self._rx:
            return
        stale = [key for key, state in self._rx.items() if now_us - state[_START_US] > TRANSFER_TIMEOUT_US]
        for key in stale:
            del self._rx[key]
        self.counters["timeout"] += len(stale)


def accept_each(receivers: Sequence[Receiver], t_us: int, can_id: int, data: bytes) -> list[Transfer | None]:
    """``[r.accept(t_us, can_id, data) for r in receivers]``, with the reassembly done once for a run of
    receivers that decide the same about the identifier and hold the same transfer state for it.

    Receivers that have seen the same frames (the ESC nodes of one bank) share their transfer states,
    which are never changed in place, so the common case costs one reassembly and a few lookups per
    receiver; one that missed a frame (a dead ESC) or refuses it (its own node ID) simply differs.
    """
    out = []
    last_route = last_state = last_effect = None
    for receiver in receivers:
        route = receiver._routes.get(can_id)
        if route is None:
            route = receiver._route(can_id)
        key = route.key
        state = receiver._rx.get(key)
        if last_effect is None or state is not last_state or route != last_route:
            last_route, last_state, last_effect = route, state, _frame_effect(route, state, t_us, data)
        out.append(receiver._apply(key, state, last_effect))
    return out


def accept_frames_each(receivers: Sequence[Receiver], t_us: int, frames: Sequence[tuple[int, bytes]]) -> list[list[Transfer]]:
    """``[r.accept_frames(t_us, frames) for r in receivers]``, a transfer whose frames come in a row
    reassembled once for every receiver that routes it to the same type with nothing in progress for
    it (the others, and every other frame, go through :func:`accept_each`)."""
    out: list[list[Transfer]] = [[] for _ in receivers]
    first = receivers[0] if receivers else None
    i = 0
    n = len(frames)
    while i < n:
        can_id, data = frames[i]
        whole = None
        if first is not None and len(data) == 8 and data[7] & _START_MASK == TAIL_START:
            route = first._routes.get(can_id)
            if route is None:
                route = first._route(can_id)
            if route.data_type is not None:
                whole = _whole_transfer(route, frames, i, t_us)
        if whole is None:
            for got, transfer in zip(out, accept_each(receivers, t_us, can_id, data)):
                if transfer is not None:
                    got.append(transfer)
            i += 1
            continue
        transfer, end = whole
        data_type = route.data_type
        for receiver, got in zip(receivers, out):
            own = receiver._routes.get(can_id)
            if own is None:
                own = receiver._route(can_id)
            if own.data_type is data_type and own.key not in receiver._rx:
                receiver.counters["transfers"] += 1
                got.append(transfer)
            else:
                for can_id_k, data_k in frames[i:end]:
                    taken = receiver.accept(t_us, can_id_k, data_k)
                    if taken is not None:
                        got.append(taken)
        i = end
    return out
