"""Opening a python-can bus from config, and the frame conversions at its edge.

``udp_multicast`` sends real datagrams: outside a private network namespace they could
leave the machine, so it is refused unless ``/proc/self/net/dev`` lists ``lo`` alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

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


def message_of(can_id: int, data: bytes) -> can.Message:
    """A python-can message of one codec frame (always an extended data frame)."""
    # positional (timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame, channel, dlc, data):
    # a third cheaper than keywords, and this runs for every frame sent
    return can.Message(0.0, can_id & CAN_EFF_MASK, True, False, False, None, None, data)


def pending(bus: can.BusABC, counters: dict[str, int]) -> Iterator[can.Message]:
    """The frames waiting on ``bus`` now, without blocking.

    A datagram the interface cannot decode (udp_multicast raises CanOperationError for
    garbage) is counted in ``counters["bus_errors"]`` and ends this pass; the frames after
    it stay queued for the next one, so a broken bus cannot spin the caller forever.
    """
    while True:
        try:
            message = bus.recv(timeout=0)
        except can.CanError:
            counters["bus_errors"] += 1
            return
        if message is None:
            return
        yield message


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame waiting on ``bus`` now, without blocking."""
    out = []
    while (message := bus.recv(timeout=0)) is not None:
        out.append(message)
    return out
