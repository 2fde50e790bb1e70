"""Taps that log what crosses a link: MAVLink datagrams and CAN frames, raw and decoded.

A :class:`MavlinkTap` is set as ``Link.tap`` (``cuv_hil.mavlink.connection``): for every
write and every read it logs the raw bytes on ``<prefix>`` (``cuv_hil.LinkBytes``, what
replay and the tlog export read back) and each message the link counted as sent or
received on ``<prefix>/tx/<NAME>`` / ``<prefix>/rx/<NAME>`` (one topic per message type,
its fields as JSON), so the log's message counts equal the link's ``sent``/``received``.
A :class:`CanTap` does the same for a CAN node's frames (``EscGateway.tap``).

Messages are duck-typed (pymavlink's ``fieldnames``/``get_type``): this package imports
nothing of ``cuv_hil.mavlink``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from operator import attrgetter
from typing import Any, Protocol

from cuv_hil.log.errors import LogSchemaError

Now = Callable[[], int]


class RecorderLike(Protocol):
    """What the taps and the processes' telemetry need of a :class:`~cuv_hil.log.Recorder`."""

    def write(self, topic: str, t_ns: int, message: dict, **kwargs: Any) -> object: ...
    def write_raw(self, topic: str, t_ns: int, data: bytes, **kwargs: Any) -> object: ...
    def channel(self, topic: str, schema_name: str, json_schema: dict | None = None) -> None: ...


def _plain(value: Any) -> Any:
    """bytes (uint8 arrays some pymavlink versions hand out) as a list of ints for JSON."""
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


class MavlinkTap:
    """Logs a MAVLink link's datagrams (raw) and messages (decoded) in both directions.

    ``now`` gives the log time (simulated ns); ``rx_time`` may give a read's time from its
    messages instead (the autopilot learns the new time from the HIL_SENSOR it receives).
    """

    def __init__(
        self,
        recorder: RecorderLike,
        prefix: str,
        link: str,
        now: Now,
        rx_time: Callable[[Sequence], int | None] | None = None,
    ) -> None:
        self._rec = recorder
        self._prefix = prefix
        self._link = link
        self._now = now
        self._rx_time = rx_time
        self._topics: dict[tuple[str, str], str] = {}
        self._getters: dict[str, tuple[tuple[str, ...], Callable]] = {}

    def sent(self, data: bytes, msgs: Sequence) -> None:
        self._log("tx", self._now(), data, msgs)

    def received(self, data: bytes, msgs: Sequence) -> None:
        t_ns = self._rx_time(msgs) if self._rx_time is not None else None
        self._log("rx", self._now() if t_ns is None else t_ns, data, msgs)

    def _log(self, direction: str, t_ns: int, data: bytes, msgs: Sequence) -> None:
        rec = self._rec
        rec.write_raw(self._prefix, t_ns, data, protocol="mavlink", link=self._link, direction=direction)
        for msg in msgs:
            name = msg.get_type()
            topic = self._topics.get((direction, name))
            if topic is None:
                topic = self._topics[(direction, name)] = f"{self._prefix}/{direction}/{name}"
            fields = self._fields(name, msg)
            try:
                rec.write(topic, t_ns, fields)
            except LogSchemaError:  # a field orjson cannot take: log it in plain types
                rec.write(topic, t_ns, {k: _plain(v) for k, v in fields.items()})

    def _fields(self, name: str, msg: Any) -> dict:
        getter = self._getters.get(name)
        if getter is None:
            names = tuple(msg.fieldnames)
            getter = self._getters[name] = (names, attrgetter(*names) if len(names) > 1 else _one(names[0]))
        names, get = getter
        return dict(zip(names, get(msg)))


def _one(name: str) -> Callable:
    get = attrgetter(name)
    return lambda msg: (get(msg),)


class CanTap:
    """Logs one CAN node's frames on ``topic`` (``cuv_hil.LinkBytes``, identifier in ``ids``)."""

    def __init__(self, recorder: RecorderLike, topic: str, link: str, now: Now) -> None:
        self._rec = recorder
        self._topic = topic
        self._link = link
        self._now = now

    def sent(self, can_id: int, data: bytes) -> None:
        self._frame("tx", can_id, data)

    def received(self, can_id: int, data: bytes) -> None:
        self._frame("rx", can_id, data)

    def _frame(self, direction: str, can_id: int, data: bytes) -> None:
        extended = 1 if can_id & 0x80000000 else 0  # SocketCAN's CAN_EFF_FLAG
        self._rec.write_raw(
            self._topic, self._now(), data, protocol="can", link=self._link, direction=direction,
            ids={"can_id": can_id & 0x1FFFFFFF, "extended": extended},
        )
