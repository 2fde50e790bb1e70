"""``inproc``: a python-can bus between objects of one process, for the lockstep loop.

python-can's ``virtual`` bus deep-copies every frame once per receiving bus and routes
each ``recv`` through locks and a filter pass: about 8 µs a frame on this machine, so the
20 frames of a control step alone spend most of its 200 µs budget. ``inproc`` keeps the
same semantics (every other bus on the channel receives every frame, in order; a bus never
receives its own frames unless ``receive_own_messages``; filters apply; timestamps are the
send time unless ``preserve_timestamps``) with one copy per sent frame, shared by all the
receivers. A received :class:`can.Message` is therefore shared: treat it as read-only.

Registered as the python-can interface ``inproc`` through the ``can.interface`` entry
point (``pyproject.toml``), so ``can.Bus(interface="inproc", channel=...)`` opens one.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Sequence

import can

from cuv_hil.esc.bus import messages_of

# channel id -> the buses on it; sending iterates a tuple swapped in whole, so it needs no lock
_channels: dict[Any, tuple[InProcBus, ...]] = {}
_channels_lock = threading.Lock()

_new_message = can.Message.__new__


def _copy(msg: can.Message, timestamp: float, channel: Any, is_rx: bool) -> can.Message:
    """A copy of ``msg`` without the constructor's argument handling (data is copied: the sender may reuse its buffer)."""
    out = _new_message(can.Message)
    out.timestamp = timestamp
    out.arbitration_id = msg.arbitration_id
    out.is_extended_id = msg.is_extended_id
    out.is_remote_frame = msg.is_remote_frame
    out.is_error_frame = msg.is_error_frame
    out.channel = channel
    out.dlc = msg.dlc
    out.data = bytearray(msg.data)
    out.is_fd = msg.is_fd
    out.is_rx = is_rx
    out.bitrate_switch = msg.bitrate_switch
    out.error_state_indicator = msg.error_state_indicator
    return out


class InProcBus(can.BusABC):
    """Every bus on one ``channel`` (any hashable) in this process sees the others' frames."""

    def __init__(
        self,
        channel: Any = "inproc-0",
        receive_own_messages: bool = False,
        preserve_timestamps: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = channel
        self.channel_info = f"in-process bus channel {channel}"
        self.receive_own_messages = receive_own_messages
        self.preserve_timestamps = preserve_timestamps
        self._queue: deque[can.Message] = deque()
        self._ready = threading.Condition(threading.Lock())
        self._waiting = 0  # how many recv calls are blocked on _ready
        self._open = True
        with _channels_lock:
            _channels[channel] = (*_channels.get(channel, ()), self)

    def _check_if_open(self) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        shared = _copy(msg, timestamp, self.channel_id, True)
        for bus in _channels.get(self.channel_id, ()):
            if bus is self:
                if self.receive_own_messages:
                    bus._put(_copy(msg, timestamp, self.channel_id, False))
                continue
            bus._put(shared)

    def send_frames(self, frames: Sequence[tuple[int, bytes]]) -> None:
        """Send codec frames ``(can_id, data)`` (extended data frames, ``data`` bytes) in order, as
        ``send(message_of(can_id, data))`` for each would, in one pass stamped with one send time:
        each receiver gets the same shared :class:`~cuv_hil.esc.bus.Frame` per frame (immutable data)."""
        self._check_if_open()
        channel = self.channel_id
        stamp = 0.0 if self.preserve_timestamps else time.time()  # the batch's send time; message_of's is 0.0
        shared = messages_of(frames, stamp, channel, True)
        for bus in _channels.get(channel, ()):
            if bus is self:
                if self.receive_own_messages:
                    bus._put_all(messages_of(frames, stamp, channel, False))
                continue
            bus._put_all(shared)

    def _put_all(self, msgs: list[can.Message]) -> None:
        self._queue.extend(msgs)
        if self._waiting:
            with self._ready:
                self._ready.notify()

    def recv_all(self) -> list[can.Message] | None:
        """Every message waiting now, without blocking; None when filters are set (``recv`` applies them)."""
        self._check_if_open()
        if self._filters is not None:
            return None
        q = self._queue
        pop = q.popleft  # popped one by one: a sender in another thread may append meanwhile
        return [pop() for _ in range(len(q))]

    def _put(self, msg: can.Message) -> None:
        self._queue.append(msg)
        if self._waiting:  # read after the append: a reader that set it re-checks the queue under the lock
            with self._ready:
                self._ready.notify()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        # The common case (a frame waiting, no filters) without BusABC.recv's timing loop.
        if self._filters is None and self._queue and self._open:
            return self._queue.popleft()
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._check_if_open()
        if self._queue:
            return self._queue.popleft(), False
        if timeout is not None and timeout <= 0:
            return None, False
        with self._ready:
            self._waiting += 1
            try:
                if not self._queue:
                    self._ready.wait(timeout)
            finally:
                self._waiting -= 1
        self._check_if_open()
        if self._queue:
            return self._queue.popleft(), False
        return None, False

    def shutdown(self) -> None:
        super().shutdown()
        if not self._open:
            return
        self._open = False
        with _channels_lock:
            rest = tuple(bus for bus in _channels.get(self.channel_id, ()) if bus is not self)
            if rest:
                _channels[self.channel_id] = rest
            else:
                _channels.pop(self.channel_id, None)
        with self._ready:
            self._ready.notify_all()
