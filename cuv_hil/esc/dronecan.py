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
from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Iterable, Mapping, NamedTuple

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
    tid = transfer_id & TAIL_TID_MASK
    if len(payload) <= FRAME_PAYLOAD_BYTES:
        return [bytes(payload) + _SINGLE_TAILS[tid]]
    stream = crc16_ccitt(payload, crc_seed).to_bytes(2, "little") + payload
    n_frames = -(-len(stream) // FRAME_PAYLOAD_BYTES)
    tails = _MULTI_FRAME_TAILS.get((n_frames, tid)) or _multi_frame_tails(n_frames, tid)
    size = FRAME_PAYLOAD_BYTES
    return [stream[size * i : size * i + size] + tail for i, tail in enumerate(tails)]


_SINGLE_TAILS = tuple(bytes((TAIL_START | TAIL_END | tid,)) for tid in range(TAIL_TID_MASK + 1))


def _multi_frame_tails(n_frames: int, tid: int) -> tuple[bytes, ...]:
    """The tail bytes of a transfer of ``n_frames`` (>= 2) frames: start, toggles from 0, end."""
    tails = [tid | (TAIL_TOGGLE if i % 2 else 0) for i in range(n_frames)]
    tails[0] |= TAIL_START
    tails[-1] |= TAIL_END
    return tuple(bytes((tail,)) for tail in tails)


# Every multi-frame transfer up to 64 payload bytes (more than any type here), so the common case is one lookup.
_MULTI_FRAME_TAILS = {(n, tid): _multi_frame_tails(n, tid) for n in range(2, 11) for tid in range(TAIL_TID_MASK + 1)}


class Transmitter:
    """Message frames from one node; transfer IDs count per data type, modulo 32, from 0."""

    def __init__(self, node_id: int, priority: int = DEFAULT_PRIORITY) -> None:
        message_can_id(priority, 0, node_id)  # validates the node ID and priority
        self.node_id = node_id
        self.priority = priority
        self._next_tid: dict[int, int] = {}
        self._can_ids: dict[int, int] = {}

    def frames(self, data_type: DataType, payload: bytes) -> list[tuple[int, bytes]]:
        dtid = data_type.data_type_id
        tid = self._next_tid.get(dtid, 0)
        self._next_tid[dtid] = (tid + 1) & TAIL_TID_MASK
        can_id = self._can_ids.get(dtid)
        if can_id is None:
            can_id = self._can_ids[dtid] = message_can_id(self.priority, dtid, self.node_id)
        return [(can_id, data) for data in transfer_frames(payload, data_type.crc_seed, tid)]


# --------------------------------------------------------------------------- reception


class Transfer(NamedTuple):
    """One reassembled message transfer."""

    t_us: int  # time of its first frame
    priority: int
    source_node_id: int
    data_type_id: int
    transfer_id: int
    payload: bytes


class _RxState:
    __slots__ = ("transfer_id", "toggle", "start_us", "crc", "buffer")

    def __init__(self, transfer_id: int, start_us: int, crc: int, first: bytes) -> None:
        self.transfer_id = transfer_id
        self.toggle = TAIL_TOGGLE  # the toggle the next frame must carry
        self.start_us = start_us
        self.crc = crc
        self.buffer = bytearray(first)


class _Route(NamedTuple):
    refused_by_id: str | None  # counter of a frame refused before its data is looked at
    refused_by_type: str | None  # counter of a well-formed frame refused for its identifier
    data_type: DataType | None  # the subscribed type, when neither refuses it
    priority: int
    source_node_id: int
    key: tuple[int, int]  # (source node, data type): one transfer in progress per key


_ROUTES_MAX = 4096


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
        counters = self.counters
        route = self._routes.get(can_id)
        if route is None:
            route = self._route(can_id)
        refused_by_id, refused_by_type, data_type, priority, source, key = route
        if refused_by_id is not None:
            counters[refused_by_id] += 1
            return None
        if not data:
            counters["empty_frame"] += 1
            return None
        if len(data) > 8:  # CAN FD: this transport is classic CAN only
            counters["bad_length"] += 1
            return None
        if refused_by_type is not None:
            counters[refused_by_type] += 1
            return None

        tail = data[-1]
        tid = tail & TAIL_TID_MASK
        state = self._rx.get(key)
        if state is not None and t_us - state.start_us > TRANSFER_TIMEOUT_US:
            counters["timeout"] += 1
            del self._rx[key]
            state = None

        if tail & TAIL_START:
            if state is not None:
                counters["unexpected_start"] += 1
                del self._rx[key]
            if tail & TAIL_TOGGLE:
                counters["bad_toggle"] += 1
                return None
            if tail & TAIL_END:
                return self._deliver(data_type, t_us, priority, source, tid, bytes(data[:-1]))
            if len(data) != 8:
                counters["bad_length"] += 1
                return None
            self._rx[key] = _RxState(tid, t_us, data[0] | (data[1] << 8), data[2:7])
            return None

        if state is None or state.transfer_id != tid:
            counters["missing_start"] += 1
            return None
        if (tail & TAIL_TOGGLE) != state.toggle:
            counters["bad_toggle"] += 1
            del self._rx[key]
            return None
        if not tail & TAIL_END and len(data) != 8:
            counters["bad_length"] += 1
            del self._rx[key]
            return None
        state.buffer += data[:-1]
        if len(state.buffer) > data_type.max_payload_bytes:
            counters["oversize"] += 1
            del self._rx[key]
            return None
        if not tail & TAIL_END:
            state.toggle ^= TAIL_TOGGLE
            return None
        del self._rx[key]
        payload = bytes(state.buffer)
        if crc16_ccitt(payload, data_type.crc_seed) != state.crc:
            counters["bad_crc"] += 1
            return None
        return self._deliver(data_type, state.start_us, priority, source, tid, payload)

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
        stale = [key for key, state in self._rx.items() if now_us - state.start_us > TRANSFER_TIMEOUT_US]
        for key in stale:
            del self._rx[key]
        self.counters["timeout"] += len(stale)

    def _deliver(self, data_type: DataType, t_us: int, priority: int, source: int, tid: int, payload: bytes) -> Transfer | None:
        if len(payload) > data_type.max_payload_bytes:
            self.counters["oversize"] += 1
            return None
        if not data_type.length_ok(len(payload)):
            self.counters["bad_length"] += 1
            return None
        self.counters["transfers"] += 1
        return Transfer(t_us, priority, source, data_type.data_type_id, tid, payload)
