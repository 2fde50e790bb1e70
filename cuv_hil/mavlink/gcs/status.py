"""STATUSTEXT: building them (long texts in 50-byte chunks) and the monitor that emits
them when the mode, the arming state or a failsafe changes."""

from __future__ import annotations

import itertools

from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.vehicle import VehicleInterface

_CHUNK = 50  # STATUSTEXT.text is char[50]
_ids = itertools.count(1)


def statustext(severity: int, text: str) -> list[Message]:
    """One STATUSTEXT, or several sharing an ``id`` with ``chunk_seq`` when text > 50 bytes."""
    data = text.encode("utf-8", "replace")
    if len(data) <= _CHUNK:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    msg_id = next(_ids) % 65535 + 1
    chunks = [data[i : i + _CHUNK] for i in range(0, len(data), _CHUNK)]
    if len(chunks[-1]) == _CHUNK:
        chunks.append(b"")  # a chunk shorter than 50 (here empty) marks the end
    return [mavlink.MAVLink_statustext_message(severity, c, msg_id, n) for n, c in enumerate(chunks)]


class StatusMonitor:
    """Announces mode changes, arming and failsafes as they happen."""

    def __init__(self, vehicle: VehicleInterface) -> None:
        self._vehicle = vehicle
        self._names = {m.custom_mode: m.name for m in vehicle.modes()}
        self._last: tuple[int, bool, str | None] | None = None

    def poll(self, now_ns: int) -> list[Message]:
        snap = self._vehicle.snapshot(now_ns)
        current = (snap.custom_mode, snap.armed, snap.failsafe)
        last, self._last = self._last, current
        if last is None:
            return []
        out: list[Message] = []
        if snap.custom_mode != last[0]:
            out += statustext(mavlink.MAV_SEVERITY_INFO, f"Mode {self._names.get(snap.custom_mode, snap.custom_mode)}")
        if snap.armed != last[1]:
            out += statustext(mavlink.MAV_SEVERITY_INFO, "Armed" if snap.armed else "Disarmed")
        if snap.failsafe != last[2]:
            if snap.failsafe is not None:
                out += statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: {snap.failsafe}")
            else:
                out += statustext(mavlink.MAV_SEVERITY_NOTICE, "Failsafe cleared")
        return out
