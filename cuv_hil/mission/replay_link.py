"""The HIL link of a replayed autopilot: the flight log is its transport, nothing goes on a socket.

``AutopilotProcess`` talks to a ``cuv_hil.mavlink.connection.Link``; in replay it gets a
:class:`ReplayLink` instead, which parses and packs exactly as ``Link`` does over UDP (the
same fast codec with pymavlink behind it, the same sequence numbers, the same counters and
tap calls), so the answers are the bytes the autopilot would have put on the wire, without a
socket, a poll and a kernel round trip per datagram.
"""

from __future__ import annotations

from typing import Callable, Sequence

import cuv_hil.mavlink  # noqa: F401  (sets MAVLINK20 before pymavlink's dialects are used)
from pymavlink.dialects.v20 import common as mavlink2

from fastcrc.crc16 import mcrf4xx

from cuv_hil.mavlink import hil
from cuv_hil.mavlink.codec import FRAME_OVERHEAD, LAZY_MESSAGE_IDS, MAGIC_V2, TUPLE_MESSAGE_IDS, FrameCodec, spec_for
from cuv_hil.mavlink.connection import LinkCounters, LinkTap, OneMessage, Receiving, pack_frames, packed_frame

_HIL_SENSOR = hil.ID_HIL_SENSOR


class ReplayLink(Receiving):
    """A ``Link`` for ``AutopilotProcess`` whose input is fed (``feed``) and whose output is kept (``sent``).

    ``feed(datagram)`` parses one logged datagram as ``Link.receive`` parses one it read
    (datagram framing: a frame cut short is counted bad and dropped; messages from anyone
    but ``peer`` are counted and dropped) and returns the messages to hand to the process.
    ``send``/``send_many`` pack as ``Link`` does; each write is appended to ``sent``.
    """

    _datagrams = True  # each fed datagram is a whole read, as on a UDP link

    def __init__(self, *, name: str, source_system: int, source_component: int, peer: tuple[int, int]) -> None:
        self.name = name
        self.url = "replay:"
        self.peer = peer
        self.counters = LinkCounters()
        self.tap: LinkTap | None = None
        self.sent: list[bytes] = []
        self._framers: dict[int, Callable] = {}  # send_packed's, by message id
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        self._codec = FrameCodec(self._mav, lazy_ids=LAZY_MESSAGE_IDS, lazy_rest=True, tuple_ids=TUPLE_MESSAGE_IDS)
        sensor = spec_for(hil.ID_HIL_SENSOR)
        self._sensor = (sensor.size, sensor.crc_extra, sensor.cls.unpacker.unpack_from, sensor.unpack, sensor.pad)
        self._unread_frames: dict[int, tuple[int, bytes]] = {}  # set_unread's ids: (size, CRC_EXTRA)
        self._sensor_unread = False

    @property
    def mav(self) -> mavlink2.MAVLink:
        return self._mav

    def set_unread(self, msg_ids) -> None:
        """As ``Link.set_unread``; also the frames ``sensor_fields`` lets pass beside a HIL_SENSOR."""
        super().set_unread(msg_ids)
        self._unread_frames = {i: (spec_for(i).size, spec_for(i).crc_extra) for i in msg_ids}
        self._sensor_unread = _HIL_SENSOR in self._unread_frames  # then feed's, which skips it

    @property
    def local_port(self) -> None:
        return None

    # ------------------------------------------------------------------ sending

    def send(self, msg) -> None:
        """``send_many((msg,))`` without its loop (the answer of every tick)."""
        mav = self._mav
        data = self._codec.pack(msg)
        mav.seq = (mav.seq + 1) & 0xFF
        if type(data) is not bytes:  # pymavlink's pack (a fallback) gives its bytearray
            data = bytes(data)
        self.sent.append(data)
        self.counters.sent += 1
        if self.tap is not None:
            self.tap.sent(data, (msg,))

    def send_packed(self, msg_id: int, payload: bytes, message: Callable[[], object]) -> None:
        """``send(message())`` for a payload packed already, as ``Link.send_packed``."""
        data = packed_frame(self._codec, self._framers, self._mav, msg_id, payload)
        if data is None:
            self.send(message())
            return
        self.sent.append(data)
        self.counters.sent += 1
        if self.tap is not None:
            self.tap.sent(data, OneMessage(message))

    def send_many(self, msgs: Sequence) -> None:
        data = pack_frames(self._codec, self._mav, msgs)
        if not data:
            return
        self.sent.append(data)
        self.counters.sent += len(msgs)
        if self.tap is not None:
            self.tap.sent(data, msgs)

    def write_bytes(self, data: bytes) -> bool:
        self.sent.append(bytes(data))
        return True

    # ---------------------------------------------------------------- receiving

    def feed(self, data: bytes) -> list:
        """The messages of one received datagram that the process handles, counted as ``Link`` counts
        them (its own parsing, ``Receiving``: the fast codec, pymavlink's parser, the tap)."""
        out: list = []
        self._received(data, out)
        return out

    def sensor_fields(self, data: bytes) -> tuple | None:
        """HIL_SENSOR's unpacked payload (wire order) when ``data`` is one HIL_SENSOR frame from the peer
        and, around it, only frames of the unread messages (``set_unread``) from the peer, all whole,
        good, unsigned MAVLink 2 frames, and no tap: counted as ``feed`` counts them (every frame
        received). None, with nothing done, for any other datagram: ``feed`` then parses it.

        A replay's usual datagram (the tick's sensors and its truth): its message object, which
        only the process would read, is not made (``AutopilotProcess.on_sensor_fields``)."""
        mav = self._mav
        if (self.tap is not None or self._sensor_unread or type(data) is not bytes or len(mav.buf) != mav.buf_index
                or mav.signing.secret_key is not None or mavlink2.MAVLINK_IGNORE_CRC):
            return None
        size, extra, unpack_from, unpack, pad = self._sensor
        unread = self._unread_frames
        system, component = self.peer
        fields = None
        frames = pos = 0
        n = len(data)
        while pos < n:  # FrameCodec.parse's checks of each frame, in its order
            if n - pos < FRAME_OVERHEAD or data[pos] != MAGIC_V2 or data[pos + 2]:
                return None
            mlen = data[pos + 1]
            end = pos + FRAME_OVERHEAD + mlen
            msg_id = data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16
            if end > n or data[pos + 5] != system or data[pos + 6] != component:
                return None
            if msg_id == _HIL_SENSOR:
                if fields is not None or mlen > size:
                    return None
                crc_extra = extra
            else:
                entry = unread.get(msg_id)
                if entry is None or mlen > entry[0]:
                    return None
                crc_extra = entry[1]
            if mcrf4xx(crc_extra, mcrf4xx(data[pos + 1:end - 2])) != data[end - 2] | data[end - 1] << 8:
                return None
            if msg_id == _HIL_SENSOR:
                fields = unpack_from(data, pos + 10) if mlen == size else unpack(data[pos + 10:end - 2] + pad[mlen:])
            frames += 1
            pos = end
        if fields is None:
            return None
        self.counters.received += frames
        return fields

    # ------------------------------------------------------------ no transport

    def receive(self) -> list:
        return []

    def wait(self, timeout_s: float, spin_s: float = 0.0, *, also: Sequence = ()) -> bool:
        return False

    def close(self) -> None:
        pass
