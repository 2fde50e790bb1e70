"""Codec frames ``(can_id, data)`` in and out of a python-can bus, a batch at a time.

The gateway and the ESC bank talk to any :class:`can.BusABC` through a port: ``send``
puts a list of frames on the bus, ``receive`` takes every frame waiting, without blocking.
:func:`port_of` picks the port for the bus. For any interface it is the bus's own
``send``/``recv`` per frame (:class:`BusPort`). For the two in-process buses, whose every
frame would otherwise pay python-can's generic machinery (``virtual``: a ``deepcopy``, a
``queue.Queue`` put and get with their condition variables, ``BusABC.recv``'s timing loop
and an exception for every empty poll: ~7 µs a frame against ~1 µs of work), the port does
the same thing the bus would do for the batch at once:

- ``virtual`` (python-can's ``VirtualBus``): each other bus on the channel (and this one
  with ``receive_own_messages``) gets its own message per frame, stamped with the batch's
  send time (or the frame's, 0.0, with ``preserve_timestamps``), its channel and ``is_rx``
  as ``VirtualBus.send`` sets them, appended to its queue in order under the queue's lock;
  ``receive`` empties this bus's queue under its lock. Whenever the plain path could
  behave differently it is taken instead: a bounded receive queue (``rx_queue_size``: a
  full one blocks or fails per frame), filters set on the bus, python-can's receive
  logging enabled (``BusABC.recv`` logs each frame at level 9), a closed bus (the error
  it raises), or a python-can whose ``VirtualBus`` lacks the attributes used here.
- ``inproc`` (ours): :meth:`InProcBus.send_frames` / :meth:`InProcBus.recv_all`.

A received message is never the sender's: the ports build each receiver's message from the
codec frame (its ``data`` the immutable ``bytes``, a :class:`~cuv_hil.esc.bus.Frame`).
"""

from __future__ import annotations

import logging
import queue
import time
from typing import Sequence

import can

from cuv_hil.esc.bus import can_id_of, message_of, messages_of
from cuv_hil.esc.dronecan import CAN_EFF_FLAG
from cuv_hil.esc.inproc_bus import InProcBus

try:
    from can.interfaces.virtual import VirtualBus
except ImportError:  # pragma: no cover - python-can always has it; the generic port then serves
    VirtualBus = None

CodecFrame = tuple[int, bytes]

_BUS_LOG = logging.getLogger("can.bus")  # BusABC.recv's logger


class BusPort:
    """Frames through the bus's own ``send`` and ``recv``: works on every python-can interface."""

    __slots__ = ("bus",)

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus

    def send(self, frames: Sequence[CodecFrame], counters: dict[str, int]) -> Sequence[CodecFrame]:
        """Send ``frames`` in order; the ones that went out. A frame the bus refuses counts ``send_errors``."""
        send = self.bus.send
        went: list[CodecFrame] | None = None  # made only once a frame is refused
        for i, (can_id, data) in enumerate(frames):
            try:
                send(message_of(can_id, data))
            except can.CanError:
                counters["send_errors"] += 1
                if went is None:
                    went = list(frames[:i])
                continue
            if went is not None:
                went.append((can_id, data))
        return frames if went is None else went

    def receive(self, counters: dict[str, int]) -> list[CodecFrame]:
        """Every frame waiting now, without blocking.

        A datagram the interface cannot decode (udp_multicast raises CanOperationError for
        garbage) is counted in ``counters["bus_errors"]`` and ends this pass; the frames after
        it stay queued for the next one, so a broken bus cannot spin the caller forever.
        """
        out = []
        recv = self.bus.recv
        while True:
            try:
                message = recv(timeout=0)
            except can.CanError:
                counters["bus_errors"] += 1
                return out
            if message is None:
                return out
            out.append(_codec_frame(message))


def _codec_frame(message: can.Message) -> CodecFrame:
    if message.is_extended_id and not (message.is_remote_frame or message.is_error_frame):  # every DroneCAN frame
        return message.arbitration_id | CAN_EFF_FLAG, bytes(message.data)
    return can_id_of(message), bytes(message.data)


def _codec_frames(messages: list[can.Message]) -> list[CodecFrame]:
    out = []
    for m in messages:
        data = m.data
        if m.is_extended_id and not (m.is_remote_frame or m.is_error_frame):
            out.append((m.arbitration_id | CAN_EFF_FLAG, data if type(data) is bytes else bytes(data)))
        else:
            out.append((can_id_of(m), bytes(data)))
    return out


def _is_plain_queue(q: object) -> bool:
    return type(q) is queue.Queue and q.maxsize <= 0


class VirtualBusPort(BusPort):
    """python-can's ``virtual`` bus, a batch at a time (module docstring); the plain path when it could differ."""

    __slots__ = ()

    @staticmethod
    def fits(bus: can.BusABC) -> bool:
        """Is ``bus`` a ``VirtualBus`` laid out as this port expects (python-can 4.x)?"""
        if VirtualBus is None or type(bus) is not VirtualBus:
            return False
        needed = ("channel", "queue", "channel_id", "receive_own_messages", "preserve_timestamps", "_open", "_filters",
                  "RECV_LOGGING_LEVEL")
        return all(hasattr(bus, name) for name in needed) and isinstance(bus.channel, list) and \
            type(bus.queue) is queue.Queue

    def send(self, frames: Sequence[CodecFrame], counters: dict[str, int]) -> Sequence[CodecFrame]:
        bus = self.bus
        own = bus.queue
        queues = tuple(bus.channel)  # the channel's list changes as buses open and close
        if not bus._open or not all(map(_is_plain_queue, queues)):
            return BusPort.send(self, frames, counters)
        channel = bus.channel_id
        own_too = bus.receive_own_messages
        stamp = 0.0 if bus.preserve_timestamps else time.time()  # the batch's send time; message_of's timestamp is 0.0
        for q in queues:
            if q is own and not own_too:
                continue
            copies = messages_of(frames, stamp, channel, q is not own)
            with q.mutex:  # what Queue.put does per item: append, count, wake a reader
                q.queue.extend(copies)
                q.unfinished_tasks += len(copies)
                q.not_empty.notify(len(copies))
        return frames

    def receive(self, counters: dict[str, int]) -> list[CodecFrame]:
        bus = self.bus
        q = bus.queue
        if not q.queue:  # nothing waiting: no lock, no exception (a frame arriving now is read next time)
            if bus._open:
                return []
            return BusPort.receive(self, counters)  # raises, counted, as recv would
        if bus._filters is not None or not bus._open or _BUS_LOG.isEnabledFor(bus.RECV_LOGGING_LEVEL):
            return BusPort.receive(self, counters)
        with q.mutex:  # what Queue.get does per item: take (and wake a writer: none ever waits on an unbounded queue)
            messages = list(q.queue)
            q.queue.clear()
            if q.maxsize > 0:
                q.not_full.notify(len(messages))
        return _codec_frames(messages)


class InProcBusPort(BusPort):
    """Our ``inproc`` bus through its batch calls."""

    __slots__ = ()

    def send(self, frames: Sequence[CodecFrame], counters: dict[str, int]) -> Sequence[CodecFrame]:
        try:
            self.bus.send_frames(frames)
        except can.CanError:
            counters["send_errors"] += len(frames)
            return ()
        return frames

    def receive(self, counters: dict[str, int]) -> list[CodecFrame]:
        try:
            messages = self.bus.recv_all()
        except can.CanError:
            counters["bus_errors"] += 1
            return []
        if messages is None:  # filters set: the bus's own recv applies them
            return BusPort.receive(self, counters)
        return _codec_frames(messages)


def port_of(bus: can.BusABC) -> BusPort:
    """The port for ``bus``: a batch path for the in-process buses, the bus's own calls for any other."""
    if type(bus) is InProcBus:
        return InProcBusPort(bus)
    if VirtualBusPort.fits(bus):
        return VirtualBusPort(bus)
    return BusPort(bus)

