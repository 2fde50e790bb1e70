"""The C firmware of ``firmware_proto/`` as an ESC node backend (firmware in the loop).

:class:`FirmwareEscNode` has the Python node's interface (``cuv_hil.esc.node.EscNodeBackend``)
and runs the compiled ``esc_node.c`` through ctypes: frames go into ``esc_node_on_frame``,
``esc_node_poll`` returns what the node sends, and the motor model answers the firmware's
``read_telemetry`` callback. ``docs/esc_node.md`` is the behaviour both keep bit for bit.

The shared library is ``firmware_proto/build/libescfw.so``. It is not built from here:
``make -C firmware_proto`` builds it (the top-level ``make test``/``make demo`` do so
first); a missing or stale library (ABI version mismatch) is a :class:`UserError` saying so.

:class:`FirmwareCodec` exposes the C codec itself (RawCommand → frames, frames →
transfers) for the shared-vector tests and the codec benchmark.
"""

from __future__ import annotations

import ctypes
import functools
import math
import struct
from pathlib import Path

from cuv_hil.errors import UserError
from cuv_hil.esc.dronecan import Transfer
from cuv_hil.esc.node import Frame, ReadTelemetry
from cuv_hil.esc.params import EscNodeParams

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware_proto"
LIBRARY_PATH = FIRMWARE_DIR / "build" / "libescfw.so"
ABI_VERSION = 6  # escfw_api.h ESCFW_ABI_VERSION: the structs mirrored below
MAX_FRAMES_PER_POLL = 4  # ESC_NODE_MAX_FRAMES_PER_POLL
FRAME_DATA_MAX = 8
RX_PAYLOAD_MAX = 35
FLOAT32_MAX = 3.4028234663852886e38
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1
UINT64_MAX = (1 << 64) - 1


class CFrame(ctypes.Structure):  # dc_frame
    _fields_ = [("id", ctypes.c_uint32), ("len", ctypes.c_uint8), ("data", ctypes.c_uint8 * FRAME_DATA_MAX)]


class CConfig(ctypes.Structure):  # esc_node_config
    _fields_ = [
        ("node_id", ctypes.c_uint8),
        ("esc_index", ctypes.c_uint8),
        ("command_sources", ctypes.c_uint8 * 16),
        ("command_timeout_us", ctypes.c_uint64),
        ("ramp_rate_raw_per_s", ctypes.c_uint64),
        ("status_period_us", ctypes.c_uint64),
        ("node_status_period_us", ctypes.c_uint64),
    ]


class CTelemetry(ctypes.Structure):  # esc_telemetry
    _fields_ = [
        ("voltage_v", ctypes.c_float),
        ("current_a", ctypes.c_float),
        ("temperature_k", ctypes.c_float),
        ("rpm", ctypes.c_int32),
    ]


READ_TELEMETRY = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int32, ctypes.POINTER(CTelemetry))
SET_DUTY = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int32)


class CHardware(ctypes.Structure):  # esc_hardware
    _fields_ = [("read_telemetry", READ_TELEMETRY), ("set_duty", SET_DUTY)]


class CTransfer(ctypes.Structure):  # escfw_transfer
    _fields_ = [
        ("start_us", ctypes.c_uint64),
        ("data_type_id", ctypes.c_uint16),
        ("source_node_id", ctypes.c_uint8),
        ("transfer_id", ctypes.c_uint8),
        ("priority", ctypes.c_uint8),
        ("len", ctypes.c_uint8),
        ("payload", ctypes.c_uint8 * RX_PAYLOAD_MAX),
    ]


def _declare(lib: ctypes.CDLL) -> None:
    p = ctypes.c_void_p
    size = ctypes.c_size_t
    u64 = ctypes.c_uint64
    signatures = {
        "escfw_abi_version": (ctypes.c_uint32, []),
        "escfw_layout": (None, [ctypes.POINTER(ctypes.c_size_t)]),
        "escfw_sizeof_node": (size, []),
        "escfw_sizeof_receiver": (size, []),
        "escfw_counter_count": (size, []),
        "escfw_rx_counter_count": (size, []),
        "escfw_counter_name": (ctypes.c_char_p, [size]),
        "escfw_node_counters": (None, [p, ctypes.POINTER(ctypes.c_uint32)]),
        "escfw_rx_counters": (None, [p, ctypes.POINTER(ctypes.c_uint32)]),
        "escfw_node_duty_raw": (ctypes.c_int32, [p]),
        "escfw_node_armed": (ctypes.c_int, [p]),
        "escfw_rx_init": (ctypes.c_int, [p, ctypes.c_uint8, ctypes.POINTER(ctypes.c_uint16), size]),
        "escfw_rx_accept": (ctypes.c_int, [p, u64, ctypes.c_uint32, ctypes.c_char_p, size, ctypes.POINTER(CTransfer)]),
        "escfw_node_on_frame": (ctypes.c_int, [p, u64, ctypes.c_uint32, ctypes.c_char_p, size]),
        "escfw_rx_expire": (None, [p, u64]),
        "escfw_raw_command_to_frames": (
            ctypes.c_int,
            [ctypes.POINTER(ctypes.c_int16), size, ctypes.c_uint8, ctypes.c_uint8, ctypes.c_uint8,
             ctypes.POINTER(CFrame), size],
        ),
        "escfw_bench_encode": (ctypes.c_uint32, [size, size]),
        "escfw_bench_decode": (ctypes.c_uint32, [size, size]),
        "esc_node_init": (ctypes.c_int, [p, ctypes.POINTER(CConfig), ctypes.POINTER(CHardware), p, u64]),
        "esc_node_poll": (ctypes.c_int, [p, u64, ctypes.POINTER(CFrame), size]),
        "escfw_ignore_duty": (None, [p, ctypes.c_int32]),
        "escfw_nodes_on_frames": (ctypes.c_int, [ctypes.POINTER(p), size, u64, ctypes.c_char_p, size]),
        "escfw_nodes_poll": (ctypes.c_int, [ctypes.POINTER(p), size, u64, ctypes.POINTER(CFrame), size,
                                            ctypes.POINTER(ctypes.c_uint8), ctypes.POINTER(ctypes.c_int32)]),
        "f16_from_f32": (ctypes.c_uint16, [ctypes.c_float]),
    }
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes


@functools.cache
def library(path: Path = LIBRARY_PATH) -> ctypes.CDLL:
    """The firmware library, loaded once per process and checked against this binding."""
    if not path.is_file():
        raise UserError(f"ESC firmware library {path} not found; build it with `make -C {FIRMWARE_DIR}`")
    try:
        lib = ctypes.CDLL(str(path))
        _declare(lib)
    except (OSError, AttributeError) as exc:
        raise UserError(f"ESC firmware library {path} unusable ({exc}); rebuild it with `make -C {FIRMWARE_DIR}`") from None
    if lib.escfw_abi_version() != ABI_VERSION:
        raise UserError(
            f"ESC firmware library {path} has ABI {lib.escfw_abi_version()}, this binding needs {ABI_VERSION}; "
            f"rebuild it with `make -C {FIRMWARE_DIR}`"
        )
    sizes = (ctypes.c_size_t * 5)()
    lib.escfw_layout(sizes)
    mirrors = (CFrame, CConfig, CTelemetry, CTransfer, CHardware)
    if list(sizes) != [ctypes.sizeof(m) for m in mirrors]:  # a layout change without an ABI bump
        raise UserError(f"ESC firmware library {path}: struct sizes {list(sizes)} differ from the binding's; "
                        f"rebuild it with `make -C {FIRMWARE_DIR}` and check cuv_hil/esc/firmware.py")
    return lib


def counter_names(lib: ctypes.CDLL) -> tuple[str, ...]:
    return tuple(lib.escfw_counter_name(i).decode() for i in range(lib.escfw_counter_count()))


def _aligned_buffer(size: int) -> ctypes.Array:
    """Zeroed storage for a C struct holding uint64 fields (8-byte aligned)."""
    return (ctypes.c_uint64 * ((size + 7) // 8))()


# dc_frame as bytes: id (native uint32), len, data[8], padding to its size
_CFRAME_SIZE = ctypes.sizeof(CFrame)
_CFRAME = struct.Struct(f"=IB{FRAME_DATA_MAX}s{_CFRAME_SIZE - 5 - FRAME_DATA_MAX}x")
_TELEMETRY = struct.Struct("=fffi")  # esc_telemetry
_TELEMETRY_ZERO = bytes(_TELEMETRY.size)


def _frame_tuple(frame: CFrame) -> Frame:
    return frame.id, ctypes.string_at(ctypes.addressof(frame.data), frame.len)


def _as_float32(value: float) -> float:
    """What an IEEE double → float conversion gives, without C's undefined overflow."""
    if math.isfinite(value) and abs(value) > FLOAT32_MAX:
        return math.copysign(math.inf, value)
    return value


TIME_LIMIT_US = 1 << 62  # far beyond any flight; keeps start + k * period inside the firmware's uint64


def _check_config_time(name: str, value: int) -> int:
    if not 0 <= value < TIME_LIMIT_US:
        raise ValueError(f"{name} {value} outside the firmware's range 0…2^62 us")
    return value


def _check_time(now_us: int) -> int:
    if not 0 <= now_us <= UINT64_MAX:
        raise ValueError(f"now_us {now_us} outside the firmware's uint64 clock")
    return now_us


class FirmwareEscNode:
    """One ESC node run by the C firmware; the interface of ``cuv_hil.esc.node.EscNode``."""

    def __init__(
        self, config: EscNodeParams, esc_index: int, node_id: int, read_telemetry: ReadTelemetry, start_us: int
    ) -> None:
        lib = library()
        self._lib = lib
        self._read_telemetry = read_telemetry
        self._callback_error: BaseException | None = None
        self._node = _aligned_buffer(lib.escfw_sizeof_node())
        self._frames_out = (CFrame * MAX_FRAMES_PER_POLL)()
        self._counter_values = (ctypes.c_uint32 * lib.escfw_counter_count())()
        self._counter_names = counter_names(lib)
        # The callbacks must live as long as the node: ctypes frees the thunk with the object.
        # set_duty: the host reads the duty back (duty_raw), so a C no-op avoids a Python call per change.
        self._hardware = CHardware(READ_TELEMETRY(self._on_read_telemetry), ctypes.cast(lib.escfw_ignore_duty, SET_DUTY))
        cfg = CConfig(
            node_id=node_id,
            esc_index=esc_index,
            command_timeout_us=_check_config_time("command_timeout_us", config.command_timeout_us),
            ramp_rate_raw_per_s=config.ramp_rate_raw_per_s,  # <= 2^32 (EscNodeParams)
            status_period_us=_check_config_time("status_period_us", config.status_period_us),
            node_status_period_us=_check_config_time("node_status_period_us", config.node_status_period_us),
        )
        for source in config.command_source_node_ids:
            cfg.command_sources[source // 8] |= 1 << (source % 8)
        start_us = _check_config_time("start_us", start_us)
        if lib.esc_node_init(self._node, ctypes.byref(cfg), ctypes.byref(self._hardware), None, start_us):
            raise ValueError(f"firmware refused the node configuration: node_id {node_id}, esc_index {esc_index}, {config}")
        self._on_frame = lib.escfw_node_on_frame  # called for every frame and poll: looked up once
        self._poll = lib.esc_node_poll
        self._node_address = ctypes.addressof(self._node)  # an int converts faster than the array (self._node keeps it)

    def _on_read_telemetry(self, _user: int | None, duty_raw: int, out: ctypes.POINTER(CTelemetry)) -> None:
        # An exception cannot cross into C: keep it and raise it once esc_node_poll returns.
        try:
            voltage_v, current_a, temperature_k, rpm = self._read_telemetry(duty_raw)
            rpm = int(rpm)
            # the struct written in one copy (a field at a time costs a ctypes attribute each); packing
            # "f" rounds to float32 exactly as assigning a c_float does
            packed = _TELEMETRY.pack(_as_float32(voltage_v), _as_float32(current_a), _as_float32(temperature_k),
                                     INT32_MIN if rpm < INT32_MIN else INT32_MAX if rpm > INT32_MAX else rpm)
            ctypes.memmove(out, packed, _TELEMETRY.size)  # int18 saturation is the firmware's
        except BaseException as exc:  # noqa: BLE001 - re-raised after the C call
            self._callback_error = exc
            ctypes.memmove(out, _TELEMETRY_ZERO, _TELEMETRY.size)

    @property
    def duty_raw(self) -> int:
        return self._lib.escfw_node_duty_raw(self._node)

    @property
    def armed(self) -> bool:
        return bool(self._lib.escfw_node_armed(self._node))

    @property
    def counters(self) -> dict[str, int]:
        self._lib.escfw_node_counters(self._node, self._counter_values)
        return dict(zip(self._counter_names, self._counter_values))

    def on_frame(self, now_us: int, can_id: int, data: bytes) -> None:
        # The bytes go to C as they are; a CAN FD frame (> 8 bytes) is counted bad_length there.
        if not 0 <= now_us <= UINT64_MAX:
            _check_time(now_us)
        self._on_frame(self._node_address, now_us, can_id & 0xFFFF_FFFF, bytes(data), len(data))

    def poll(self, now_us: int) -> list[Frame]:
        if not 0 <= now_us <= UINT64_MAX:
            _check_time(now_us)
        n = self._poll(self._node_address, now_us, self._frames_out, MAX_FRAMES_PER_POLL)
        if self._callback_error is not None:
            error, self._callback_error = self._callback_error, None
            raise error
        if not n:
            return []
        # the frames read from one copy of the output array (struct, not a ctypes object per field)
        raw = bytes(self._frames_out)
        out = []
        for i in range(n):
            can_id, length, data = _CFRAME.unpack_from(raw, i * _CFRAME_SIZE)
            out.append((can_id, data[:length]))
        return out


BATCH_MAX_NODES = 32  # ESCFW_BATCH_MAX_NODES


class FirmwareNodes:
    """Several :class:`FirmwareEscNode` driven through the library's batch calls: one ctypes call
    for a poll's frames into every live node, one for every node's poll (escfw_api.h), where the
    nodes one by one take a call per frame per node and one per poll. Exactly what those single
    calls do, in the same order (the C tests hold the batch calls to the single ones)."""

    def __init__(self, nodes: list[FirmwareEscNode]) -> None:
        if not 0 < len(nodes) <= BATCH_MAX_NODES:
            raise ValueError(f"{len(nodes)} nodes: a batch holds 1…{BATCH_MAX_NODES}")
        lib = library()
        self._nodes = tuple(nodes)
        self._on_frames = lib.escfw_nodes_on_frames
        self._poll = lib.escfw_nodes_poll
        self._all = self._pointers(range(len(nodes)))
        self._live: dict[tuple[int, ...], ctypes.Array] = {}  # which nodes take frames -> their pointer array
        self._capacity = len(nodes) * MAX_FRAMES_PER_POLL
        self._out = (CFrame * self._capacity)()
        self._counts = (ctypes.c_uint8 * len(nodes))()
        self._duties = (ctypes.c_int32 * len(nodes))()

    def _pointers(self, indices) -> ctypes.Array:
        addresses = [self._nodes[i]._node_address for i in indices]
        return (ctypes.c_void_p * max(1, len(addresses)))(*addresses)

    def on_frames(self, now_us: int, frames: list[Frame], live: tuple[int, ...]) -> None:
        """Each frame in turn to the nodes ``live`` (indices), as their ``on_frame`` would take it."""
        if not 0 <= now_us <= UINT64_MAX:
            _check_time(now_us)
        pointers = self._live.get(live)
        if pointers is None:
            pointers = self._live[live] = self._pointers(live)
        # dc_frames as escfw_node_on_frame builds them: a frame over 8 bytes (CAN FD) keeps only its length
        packed = b"".join([_CFRAME.pack(can_id & 0xFFFF_FFFF, len(data) if len(data) <= 255 else 255,
                                        data if len(data) <= FRAME_DATA_MAX else b"") for can_id, data in frames])
        self._on_frames(pointers, len(live), now_us, packed, len(frames))

    def poll(self, now_us: int) -> tuple[list[list[Frame]], tuple[int, ...]]:
        """Every node's ``poll`` in turn: (each node's frames, each node's duty afterwards).

        An exception of a node's telemetry callback is raised once every node has been polled
        (the first one's, in node order)."""
        if not 0 <= now_us <= UINT64_MAX:
            _check_time(now_us)
        total = self._poll(self._all, len(self._nodes), now_us, self._out, self._capacity, self._counts, self._duties)
        error = None
        for node in self._nodes:
            if node._callback_error is not None:
                error = error or node._callback_error
                node._callback_error = None
        if error is not None:
            raise error
        duties = tuple(self._duties)
        if not total:
            return [[] for _ in self._nodes], duties
        raw = bytes(self._out)
        out = []
        offset = 0
        for count in self._counts:
            frames = []
            for _ in range(count):
                can_id, length, data = _CFRAME.unpack_from(raw, offset)
                frames.append((can_id, data[:length]))
                offset += _CFRAME_SIZE
            out.append(frames)
        return out, duties


def _batch(nodes: list[FirmwareEscNode]) -> FirmwareNodes:
    return FirmwareNodes(nodes)


FirmwareEscNode.batch = staticmethod(_batch)  # what the ESC bank drives a bank of these through


class FirmwareCodec:
    """The firmware's DroneCAN codec: RawCommand encoding, and a frame receiver with the
    Python ``Receiver``'s interface (``accept``, ``expire``, ``counters``)."""

    def __init__(self, subscribed: tuple[int, ...] = (1030, 1034, 341), own_node_id: int = 0) -> None:
        self._lib = library()
        self._rx = _aligned_buffer(self._lib.escfw_sizeof_receiver())
        ids = (ctypes.c_uint16 * max(1, len(subscribed)))(*subscribed)
        if self._lib.escfw_rx_init(self._rx, own_node_id, ids, len(subscribed)):
            raise ValueError(f"firmware receiver refused subscriptions {subscribed}")
        self._transfer = CTransfer()
        self._frames = (CFrame * 6)()
        self._counter_values = (ctypes.c_uint32 * self._lib.escfw_rx_counter_count())()
        self._names = counter_names(self._lib)[: self._lib.escfw_rx_counter_count()]

    def raw_command_frames(self, cmd: list[int] | tuple[int, ...], *, priority: int, source_node_id: int,
                           transfer_id: int) -> list[Frame]:
        values = (ctypes.c_int16 * 20)(*(min(max(v, -32768), 32767) for v in cmd[:20]))
        n = self._lib.escfw_raw_command_to_frames(values, len(cmd), priority, source_node_id, transfer_id, self._frames, 6)
        if n < 0:
            raise ValueError(f"firmware refused a RawCommand of {len(cmd)} commands")
        return [_frame_tuple(self._frames[i]) for i in range(n)]

    def accept(self, t_us: int, can_id: int, data: bytes) -> Transfer | None:
        if self._lib.escfw_rx_accept(self._rx, _check_time(t_us), can_id & 0xFFFF_FFFF, bytes(data), len(data),
                                     self._transfer) != 1:
            return None
        t = self._transfer
        return Transfer(t.start_us, t.priority, t.source_node_id, t.data_type_id, t.transfer_id,
                               bytes(t.payload[: t.len]))

    def expire(self, now_us: int) -> None:
        self._lib.escfw_rx_expire(self._rx, _check_time(now_us))

    @property
    def counters(self) -> dict[str, int]:
        self._lib.escfw_rx_counters(self._rx, self._counter_values)
        return dict(zip(self._names, self._counter_values))
