"""A MAVLink 2 link over a pymavlink connection string, with counters.

pymavlink's ``mavutil.mavlink_connection`` opens the transport (``udpin:``,
``udpout:``, ``tcp:``, ``tcpin:``, a serial device); this module packs and
parses with its own parser of the v2 ``common`` dialect, so the link speaks
MAVLink 2 whatever dialect mavutil picked. The HIL link's hot messages go
through :mod:`cuv_hil.mavlink.codec` (the same bytes and message objects,
several times faster); everything else, and every datagram that is not all
good hot frames, through pymavlink's parser. It counts everything a peer
sends that it cannot use:

- ``bad``: bytes that are no MAVLink frame (garbage, CRC errors, unknown ids,
  a datagram cut short);
- ``unexpected_source``: frames from a system/component other than the peer's.

Both are dropped; receiving never raises because of a peer's bytes.
"""

from __future__ import annotations

import collections.abc
import ipaddress
import os
import select
import socket
import time
from dataclasses import asdict, dataclass
from typing import Callable, Protocol, Sequence

import cuv_hil.mavlink  # noqa: F401  (sets MAVLINK20 before mavutil is imported)
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.errors import UserError
from cuv_hil.mavlink.codec import LAZY_MESSAGE_IDS, TUPLE_MESSAGE_IDS, FrameCodec

MAVLinkMessage = mavlink2.MAVLink_message
_STREAM_READ = 65536
_UDP_RCVBUF_BYTES = 4 << 20
_SPIN_PAUSE_MAX_WAITS = 64  # spins that keep running out pause 1, 2, 4, ... up to this many waits
_SPIN_CONTENDED_MIN_S = 50e-6  # a spin shorter than this never counts as contended (clock granularity)
_READABLE = select.POLLIN | select.POLLPRI | select.POLLERR | select.POLLHUP  # what select() calls readable


_NO_FRAMER = object()  # send_packed: a message the codec does not frame


@dataclass
class LinkCounters:
    sent: int = 0  # messages written
    received: int = 0  # messages parsed and accepted
    bad: int = 0  # garbage, CRC errors, unknown ids, truncated datagrams (one per bad stretch)
    unexpected_source: int = 0  # well-formed, but from another system/component than the peer
    send_errors: int = 0  # writes the transport refused (peer not listening yet, buffer full)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class LinkTap(Protocol):
    """Sees what a link moved (a flight recorder): the bytes of one write or one read, and the
    messages counted in ``sent``/``received`` for it, so a log can match the counters exactly.

    A tap may also have ``received_whole(data, count, msgs)``: the read was ``count`` whole, good
    frames and nothing else, all from the peer and all counted as received; ``msgs`` are those
    handed on (the link's unread messages are counted but not made, see ``Link.set_unread``)."""

    def sent(self, data: bytes, msgs: Sequence) -> None: ...
    def received(self, data: bytes, msgs: Sequence) -> None: ...


def pack_frames(codec, mav: mavlink2.MAVLink, msgs: Sequence[MAVLinkMessage]) -> bytes:
    """The messages packed back to back, each with the next sequence number of ``mav``."""
    frames = []
    pack = codec.pack
    for msg in msgs:
        frames.append(pack(msg))
        mav.seq = (mav.seq + 1) & 0xFF
    return b"".join(frames)


def parse_fast(codec, mav: mavlink2.MAVLink, data: bytes, peer: tuple[int, int] | None, counters: "LinkCounters",
               out: list, skip: bool) -> bool:
    """A received datagram's messages through the fast codec, those from ``peer`` (all when None)
    appended to ``out`` and counted as a link counts them; False, with nothing done, when the
    datagram is pymavlink's to parse (a stream's earlier read pending, or anything but whole
    good unsigned frames of hot messages). ``skip``: the link's unread messages (``set_unread``)
    are counted as the messages they are but not made."""
    if len(mav.buf) != mav.buf_index:
        return False
    msgs = codec.parse(data, True) if skip else codec.parse(data)
    if msgs is None:
        return False
    if skip and codec.skipped:  # counted, handed to nobody
        for source in codec.skipped:
            if peer is None or source == peer:
                counters.received += 1
            else:
                counters.unexpected_source += 1
    if peer is None:
        out.extend(msgs)
        counters.received += len(msgs)
        return True
    system, component = peer
    for msg in msgs:
        header = msg._header
        if header.srcSystem == system and header.srcComponent == component:
            counters.received += 1
            out.append(msg)
        else:
            counters.unexpected_source += 1
    return True


def parse_whole(codec, mav: mavlink2.MAVLink, data: bytes, peer: tuple[int, int] | None, counters: "LinkCounters",
                out: list, skip: bool) -> int:
    """:func:`parse_fast` for a tapped link: the number of frames of a datagram that is all whole,
    good hot frames from ``peer`` (all when None), counted and those not skipped appended to
    ``out``; -1, with nothing done, for any other datagram (the caller parses it as before). A
    tap told this needs no message's bytes: the datagram is exactly the counted frames."""
    if len(mav.buf) != mav.buf_index:
        return -1
    msgs = codec.parse(data, True) if skip else codec.parse(data)
    if msgs is None:
        return -1
    count = len(msgs)
    if skip:
        skipped = codec.skipped
        if skipped:
            if peer is not None and skipped.count(peer) != len(skipped):  # a stranger's frame among them
                return -1
            count += len(skipped)
    if peer is not None:
        system, component = peer
        for msg in msgs:
            header = msg._header
            if header.srcSystem != system or header.srcComponent != component:
                return -1
    counters.received += count
    out.extend(msgs)
    return count


def packed_frame(codec, framers: dict[int, Callable], mav: mavlink2.MAVLink, msg_id: int, payload: bytes) -> bytes | None:
    """The frame of a hot message's payload its encoder packed already, with the next sequence
    number of ``mav``; None (nothing advanced) when the codec does not frame it or signing is
    on: the caller then sends the message itself. ``framers``: the link's cache, by message id."""
    frame_payload = framers.get(msg_id)
    if frame_payload is None:
        frame_payload = framers[msg_id] = codec.framer(msg_id) or _NO_FRAMER
    if frame_payload is _NO_FRAMER or mav.signing.sign_outgoing:
        return None
    data = frame_payload(payload, mav.seq, mav.srcSystem, mav.srcComponent)  # codec.pack_payload, a call less
    mav.seq = (mav.seq + 1) & 0xFF
    return data


class OneMessage(collections.abc.Sequence):
    """The one message of a packed send, as a tap's ``msgs``: made by ``make`` only when read (a
    flight recorder's tap counts the messages of a write and reads none; building the answer's
    message object for it cost more than the rest of the tap)."""

    __slots__ = ("_make", "_msg")

    def __init__(self, make: Callable[[], MAVLinkMessage]) -> None:
        self._make = make
        self._msg: MAVLinkMessage | None = None

    def __len__(self) -> int:
        return 1

    def __getitem__(self, index):
        if self._msg is None:
            self._msg = self._make()
        return (self._msg,)[index]


def _is_loopback(host: str) -> bool:
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Receiving:
    """How a link takes one read: its messages counted and handed on, the tap told (``Link`` and
    the replay's ``ReplayLink``, one mechanism). The class using it has ``_codec``, ``_mav``,
    ``peer``, ``counters``, ``tap``, ``_unread`` (``set_unread`` was given ids) and ``_datagrams``
    (a read is a whole datagram: a frame cut short at its end is dropped, never kept)."""

    _unread = False

    def set_unread(self, msg_ids: Sequence[int]) -> None:
        """Messages the reader ignores (the autopilot's truth when it steers by its sensors): their
        frames are checked and counted as received, but not made into messages nor handed on by
        ``receive`` -- unless a tap that cannot take a whole datagram (``received_whole``) needs
        their bytes, or the datagram holds anything but the peer's good frames."""
        self._codec.set_unread(msg_ids)
        self._unread = bool(msg_ids)

    def _received(self, data: bytes, out: list[MAVLinkMessage]) -> None:
        tap = self.tap
        if tap is None:
            self._parse(data, out, self._unread)
            return
        first = len(out)
        whole = getattr(tap, "received_whole", None)
        if whole is not None:  # a healthy peer's datagram: the tap needs no message's bytes, unread ones are not made
            count = parse_whole(self._codec, self._mav, data, self.peer, self.counters, out, self._unread)
            if count >= 0:
                whole(data, count, out[first:])
                return
        self._parse(data, out, False)  # a tap without received_whole reads every message's bytes
        tap.received(data, out[first:])

    def _parse(self, data: bytes, out: list[MAVLinkMessage], skip: bool = False) -> None:
        if parse_fast(self._codec, self._mav, data, self.peer, self.counters, out, skip):
            return
        peer = self.peer
        msgs = self._parse_pymavlink(data)
        for msg in msgs:
            if isinstance(msg, (mavlink2.MAVLink_bad_data, mavlink2.MAVLink_unknown)):
                self.counters.bad += 1
            elif peer is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != peer:
                self.counters.unexpected_source += 1
            else:
                self.counters.received += 1
                out.append(msg)

    def _parse_pymavlink(self, data: bytes) -> Sequence[MAVLinkMessage]:
        try:
            msgs = self._mav.parse_buffer(data) or ()
        except Exception:  # pymavlink raises on some malformed headers even when robust
            msgs = ()
            self.counters.bad += 1
            self._reset_parser()
        if self._datagrams and self._mav.buf_len() > 0:
            # A datagram is complete or lost: a frame cut short never gets its tail,
            # and keeping it would corrupt the next datagram's first frame.
            self.counters.bad += 1
            self._reset_parser()
        return msgs

    def _reset_parser(self) -> None:
        self._mav.buf = bytearray()
        self._mav.buf_index = 0
        self._mav.expected_length = mavlink2.HEADER_LEN_V1 + 2


class Link(Receiving):
    """One MAVLink 2 connection: ``send``/``send_many``, non-blocking ``receive``, ``wait``.

    ``peer`` is the (system id, component id) whose messages are accepted; ``None``
    accepts every source (a GCS link, where clients are many).
    """

    def __init__(
        self,
        url: str,
        *,
        name: str,
        source_system: int,
        source_component: int,
        peer: tuple[int, int] | None = None,
    ) -> None:
        self.name = name
        self.url = url
        self.peer = peer
        self.counters = LinkCounters()
        self.tap: LinkTap | None = None
        try:
            self._conn = mavutil.mavlink_connection(
                url, source_system=source_system, source_component=source_component, retries=0
            )
        except (OSError, ValueError) as exc:
            raise UserError(f"link {name}: cannot open {url!r}: {exc}") from None
        self._datagrams = isinstance(self._conn, mavutil.mavudp)
        self._destination: tuple[str, int] | None = None  # a udpout: peer's resolved address
        if self._datagrams and not self._conn.udp_server and _is_loopback(self._conn.destination_addr[0]):
            # Left unbound, a sending socket is bound by the kernel to 0.0.0.0 at its first
            # datagram, and every interface can then reach it: a loopback peer gets a loopback socket.
            self._conn.port.bind(("127.0.0.1", 0))
        if self._datagrams:
            # A burst beyond the receive buffer is lost silently by the kernel; ask for
            # room for a few thousand datagrams (the kernel caps it at net.core.rmem_max).
            self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF_BYTES)
        self._mav = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._mav.robust_parsing = True
        self._codec = FrameCodec(self._mav, lazy_ids=LAZY_MESSAGE_IDS, lazy_rest=True, tuple_ids=TUPLE_MESSAGE_IDS)
        self._pollers: dict[tuple[int, ...], select.poll] = {}
        self._framers: dict[int, Callable] = {}  # send_packed's, by message id
        self._spin_pause = 0  # waits left that do not spin (after a spin that ran out)
        self._spin_backoff = 1  # the pause after the next spin that runs out (doubles while they do)
        self.spin_misses = 0  # spins that ran out or found the core contended (wall-time dependent: not in the run's counters)

    @property
    def mav(self) -> mavlink2.MAVLink:
        """The link's packer and parser (its ``signing`` state is set up by the GCS link)."""
        return self._mav

    @property
    def local_port(self) -> int | None:
        """The local UDP port (a ``udpout:`` link's port is chosen by the OS); None otherwise."""
        return self._conn.port.getsockname()[1] if self._datagrams else None

    # ------------------------------------------------------------------ sending

    def send(self, msg: MAVLinkMessage) -> None:
        """One message as one write: ``send_many((msg,))`` without its loop (the answer of every tick)."""
        mav = self._mav
        data = self._codec.pack(msg)
        mav.seq = (mav.seq + 1) & 0xFF
        if type(data) is not bytes:  # pymavlink's pack (a fallback) gives its bytearray
            data = bytes(data)
        if self.write_bytes(data):
            self.counters.sent += 1
            if self.tap is not None:
                self.tap.sent(data, (msg,))

    def send_packed(self, msg_id: int, payload: bytes, message: Callable[[], MAVLinkMessage]) -> None:
        """``send(message())`` for a hot message whose payload its encoder packed already (the
        answer of every tick): the same frame and counts; ``message()`` is made only for the tap
        (or for ``send`` itself when the codec cannot frame the payload: signing)."""
        data = packed_frame(self._codec, self._framers, self._mav, msg_id, payload)
        if data is None:
            self.send(message())
            return
        if self.write_bytes(data):
            self.counters.sent += 1
            if self.tap is not None:
                self.tap.sent(data, OneMessage(message))

    def send_many(self, msgs: Sequence[MAVLinkMessage]) -> None:
        """Write the messages as one write (one datagram on UDP: a tick's messages travel together)."""
        data = pack_frames(self._codec, self._mav, msgs)
        if not data:
            return
        if self.write_bytes(data):
            self.counters.sent += len(msgs)
            if self.tap is not None:
                self.tap.sent(data, msgs)

    def write_bytes(self, data: bytes) -> bool:
        """Raw bytes on the transport (also how tests inject garbage); False if refused."""
        try:
            if self._datagrams and not self._conn.broadcast:
                self._write_datagram(data)
            else:
                self._conn.write(data)
        except OSError:
            self.counters.send_errors += 1
            return False
        return True

    def _write_datagram(self, data: bytes) -> None:
        """pymavlink's ``mavudp.write`` without its ``except socket.error: pass``: a refused
        datagram (too long, no buffer, no route) raises here and is counted as a send error.

        A ``udpin:`` link answers every address it has heard from (as ``mavudp`` does with its
        default client timeout 0); before any has spoken there is nobody to send to.
        """
        conn = self._conn
        if conn.udp_server:
            for address in tuple(conn.clients):
                conn.port.sendto(data, address)
            return
        if self._destination is None:  # a name resolved once, as mavudp does
            host, port = conn.destination_addr
            self._destination = (socket.gethostbyname(host), port)
        conn.port.sendto(data, self._destination)

    # ---------------------------------------------------------------- receiving

    def receive(self) -> list[MAVLinkMessage]:
        """Every message pending now, in arrival order; never blocks."""
        out: list[MAVLinkMessage] = []
        conn = self._conn
        if self._datagrams:
            # Ask the socket before each read: a read that finds nothing costs an exception
            # (EAGAIN) and two syscalls, a poll one; a lockstep tick reads one datagram.
            pending = self._poller(()).poll
            while pending(0):
                try:
                    data = conn.recv()
                except OSError:
                    break  # the socket is closed
                if not data:
                    break  # an error, not data (a refused port): nothing to read now
                self._received(data, out)
            return out
        while True:
            try:
                data = conn.recv(_STREAM_READ)
            except OSError:
                break  # a stream peer went away: nothing more to read now
            if not data:
                break
            self._received(data, out)
        return out

    def wait(self, timeout_s: float, spin_s: float = 0.0, *, also: Sequence["Link"] = ()) -> bool:
        """Block until bytes are readable or ``timeout_s`` (wall time: this is I/O) has passed.

        ``also``: other links whose bytes end the wait too (the autopilot's GCS link); the
        answer is still whether THIS link is readable.

        ``spin_s`` > 0 polls without sleeping for up to that long first: a sleeping
        process takes ~0.05-0.3 ms to be woken on a small VM, which is most of a
        lockstep round trip; spinning trades a busy core for it. Between polls the
        spinner yields the core (``sched_yield``), so a peer or another job runnable
        on the same core runs at once instead of waiting for the spin to end. A spin
        that runs out (the peer was slower than ``spin_s``: a loaded host, a start-up,
        real time's 4 ms between ticks), or during which the spinner had less than half
        of its core (other jobs runnable on it: a sleeper would have been woken sooner),
        makes the next waits sleep at once, 1, 2, 4, ...
        up to 64 of them while spins keep running out (a spin that pays, or a paused
        wait whose bytes came within ``spin_s``, resets it): a host too busy for
        spinning to pay does not lose a core to it, and one slow tick on an idle host
        costs a wake-up or two, not the spin's benefit.
        """
        fd = self._conn.fd
        if fd is None:
            return True
        if spin_s > 0:
            if self._spin_pause:
                self._spin_pause -= 1
                return self._sleep_paused(fd, timeout_s, spin_s, also)
            paid = self._spin(min(spin_s, timeout_s))
            if paid:
                self._spin_backoff = 1
                return True
            self.spin_misses += 1  # ran out, or the core was contended: back off
            self._spin_pause = self._spin_backoff
            self._spin_backoff = min(2 * self._spin_backoff, _SPIN_PAUSE_MAX_WAITS)
            if paid is None:
                return True
        return self._sleep(fd, timeout_s, also)

    def _sleep(self, fd: int, timeout_s: float, also: Sequence["Link"]) -> bool:
        try:
            events = self._poller(also).poll(max(0.0, timeout_s) * 1e3)
        except (OSError, ValueError):
            return False
        return any(ready_fd == fd and mask & _READABLE for ready_fd, mask in events)

    def _sleep_paused(self, fd: int, timeout_s: float, spin_s: float, also: Sequence["Link"]) -> bool:
        """A wait while spinning is paused; bytes within ``spin_s`` (a spin would have paid) end the pause."""
        start = time.monotonic()
        readable = self._sleep(fd, timeout_s, also)
        if readable and time.monotonic() - start < spin_s:
            self._spin_pause = 0
            self._spin_backoff = 1
        return readable

    def _spin(self, spin_s: float) -> bool | None:
        """Poll this link's socket without sleeping for up to ``spin_s``: True once readable,
        False if it ran out, None if readable but the core was mostly someone else's meanwhile.

        A spinner that yields to other runnable jobs loses the scheduler's wake-up boost a
        sleeper gets: on a contended core, sleeping answers sooner. The spin's own CPU time
        against its wall time tells which (``sched_yield`` returns at once on a free core).
        """
        own = self._poller(()).poll
        start = time.monotonic()
        end = start + spin_s
        cpu_start = time.thread_time()
        while True:
            events = own(0)
            if events and events[0][1] & _READABLE:  # (not POLLNVAL: a closed socket)
                wall = time.monotonic() - start
                if wall > _SPIN_CONTENDED_MIN_S and time.thread_time() - cpu_start < 0.5 * wall:
                    return None
                return True
            if time.monotonic() >= end:
                return False
            os.sched_yield()

    def _poller(self, also: Sequence["Link"]) -> "select.poll":
        """A poll object on this link's socket and those of ``also`` (made once per set of sockets)."""
        fds = (self._conn.fd, *(link._conn.fd for link in also if link._conn.fd is not None))
        poller = self._pollers.get(fds)
        if poller is None:
            poller = select.poll()
            for fd in fds:
                poller.register(fd, select.POLLIN | select.POLLPRI)
            self._pollers[fds] = poller
        return poller

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
