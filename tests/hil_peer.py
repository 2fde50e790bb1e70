"""A small real pymavlink peer for the HIL tests: it answers each HIL_SENSOR as told.

Not a fake of any product part: it stands in for "some autopilot on the HIL link"
(PX4, ArduSub, or ours) the way a real one would talk, over a real UDP socket.
"""

from __future__ import annotations

import threading
from typing import Callable

import cuv_hil.mavlink  # noqa: F401  (MAVLink 2 before mavutil)
from pymavlink import mavutil

Answer = Callable[[object, object], list]  # (HIL_SENSOR, mav) -> messages or raw bytes to send


class ScriptedPeer(threading.Thread):
    def __init__(self, url: str, answer: Answer, *, system: int = 1, component: int = 1) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(url, source_system=system, source_component=component)
        self.answer = answer
        self.sensors = 0
        self.types: dict[str, int] = {}
        self._stop_event = threading.Event()

    def run(self) -> None:
        while not self._stop_event.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            kind = msg.get_type()
            self.types[kind] = self.types.get(kind, 0) + 1
            if kind != "HIL_SENSOR":
                continue
            self.sensors += 1
            for out in self.answer(msg, self.conn.mav):
                if isinstance(out, (bytes, bytearray)):
                    self.conn.write(out)
                else:
                    self.conn.mav.send(out)

    def stop(self) -> None:
        self._stop_event.set()
        self.join(timeout=5)
        self.conn.close()
