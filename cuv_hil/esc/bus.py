"""Opening a python-can bus from config, and the frame conversions at its edge.

``udp_multicast`` sends real datagrams: outside a private network namespace they could
leave the machine, so it is refused unless ``/proc/self/net/dev`` lists ``lo`` alone.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Sequence

import can

from cuv_hil.errors import UserError
from cuv_hil.esc.dronecan import CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_RTR_FLAG
from cuv_hil.esc.params import BusParams

NET_DEV = Path("/proc/self/net/dev")
MULTICAST = "udp_multicast"


def network_interfaces(net_dev: Path = NET_DEV) -> list[str]:
    """Interface names of the current network namespace."""
    lines = net_dev.read_text().splitlines()[2:]  # two header lines
    return [line.split(":", 1)[0].strip() for line in lines if ":" in line]


def require_private_namespace(net_dev: Path = NET_DEV) -> None:
    """Raise UserError unless this process's network namespace holds only the loopback."""
    try:
        names = network_interfaces(net_dev)
    except OSError as exc:
        raise UserError(f"CAN interface {MULTICAST}: cannot read {net_dev} to check the network namespace: {exc}") from None
    if names != ["lo"]:
        raise UserError(
            f"CAN interface {MULTICAST} refused: this network namespace has {', '.join(names) or 'no'} interfaces, "
            "not lo alone, so multicast could leave the machine; run inside `unshare --net` "
            "(ip link set lo up; ip route add 224.0.0.0/4 dev lo)"
        )


def open_bus(params: BusParams, *, net_dev: Path = NET_DEV) -> can.BusABC:
    """A python-can bus for ``params``; a bad interface or channel is a one-line UserError."""
    if params.interface == MULTICAST:
        require_private_namespace(net_dev)
    extra = {} if params.bitrate_bps is None else {"bitrate": params.bitrate_bps}
    try:
        return can.Bus(interface=params.interface, channel=params.channel, **extra)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        raise UserError(f"cannot open CAN bus {params.interface}:{params.channel}: {exc}") from None


def can_id_of(message: can.Message) -> int:
    """A received message's identifier in the SocketCAN convention the codec uses."""
    if message.is_extended_id and not (message.is_remote_frame or message.is_error_frame):  # every DroneCAN frame
        return message.arbitration_id | CAN_EFF_FLAG
    can_id = message.arbitration_id
    if message.is_extended_id:
        can_id |= CAN_EFF_FLAG
    if message.is_remote_frame:
        can_id |= CAN_RTR_FLAG
    if message.is_error_frame:
        can_id |= CAN_ERR_FLAG
    return can_id


class Frame(can.Message):
    """A :class:`can.Message` this package built: an extended data frame whose ``data`` is ``bytes``.

    Its data never changes, so a copy may share it: ``copy.deepcopy`` (python-can's
    ``virtual`` bus deep-copies every frame for every receiving bus) makes a new message
    with the same fields and the same data object, which costs a tenth of a
    :class:`can.Message`'s deep copy. A copy is a ``Frame`` again; it is a message like
    any other (``timestamp``, ``channel``, ``is_rx`` can be set), only ``data[i] = x`` fails.
    """

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> "Frame":
        channel = self.channel
        if not (channel is None or type(channel) in (str, int)):  # shared when immutable, as deepcopy would
            channel = copy.deepcopy(channel, memo)
        return _frame(self.timestamp, self.arbitration_id, self.is_extended_id, self.is_remote_frame,
                      self.is_error_frame, channel, self.dlc, self.data, self.is_fd, self.is_rx,
                      self.bitrate_switch, self.error_state_indicator)

    def __copy__(self) -> "Frame":
        return _frame(self.timestamp, self.arbitration_id, self.is_extended_id, self.is_remote_frame,
                      self.is_error_frame, self.channel, self.dlc, self.data, self.is_fd, self.is_rx,
                      self.bitrate_switch, self.error_state_indicator)


_new_frame = can.Message.__new__


def _frame(timestamp: float, arbitration_id: int, is_extended_id: bool, is_remote_frame: bool, is_error_frame: bool,
           channel: Any, dlc: int, data: bytes, is_fd: bool, is_rx: bool, bitrate_switch: bool,
           error_state_indicator: bool) -> Frame:
    # the fields set directly: can.Message.__init__ would turn the bytes into a bytearray
    out = _new_frame(Frame)
    out.timestamp = timestamp
    out.arbitration_id = arbitration_id
    out.is_extended_id = is_extended_id
    out.is_remote_frame = is_remote_frame
    out.is_error_frame = is_error_frame
    out.channel = channel
    out.dlc = dlc
    out.data = data
    out.is_fd = is_fd
    out.is_rx = is_rx
    out.bitrate_switch = bitrate_switch
    out.error_state_indicator = error_state_indicator
    return out


def messages_of(frames: Sequence[tuple[int, bytes]], timestamp: float, channel: Any, is_rx: bool) -> list[Frame]:
    """One :class:`Frame` per codec frame ``(can_id, data bytes)``, all with this timestamp, channel and
    ``is_rx`` (what a bus stamps on the copies it delivers); ``_frame``'s body inlined: a batch
    of a control step makes twenty."""
    out = []
    append = out.append
    for can_id, data in frames:
        m = _new_frame(Frame)
        m.timestamp = timestamp
        m.arbitration_id = can_id & CAN_EFF_MASK
        m.is_extended_id = True
        m.is_remote_frame = False
        m.is_error_frame = False
        m.channel = channel
        m.dlc = len(data)
        m.data = data
        m.is_fd = False
        m.is_rx = is_rx
        m.bitrate_switch = False
        m.error_state_indicator = False
        append(m)
    return out


def message_of(can_id: int, data: bytes) -> Frame:
    """A python-can message of one codec frame (always an extended data frame)."""
    if type(data) is not bytes:
        data = bytes(data)
    return _frame(0.0, can_id & CAN_EFF_MASK, True, False, False, None, len(data), data, False, True, False, False)




def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame waiting on ``bus`` now, without blocking."""
    out = []
    while (message := bus.recv(timeout=0)) is not None:
        out.append(message)
    return out
