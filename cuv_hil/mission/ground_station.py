"""A ground station for scripted missions: pymavlink over UDP on 127.0.0.1, stepped in simulated time.

It does what an operator with QGroundControl would: heartbeat at 1 Hz, upload the mission with
the mission protocol (MISSION_COUNT → MISSION_REQUEST_INT(seq) ↔ MISSION_ITEM_INT → MISSION_ACK),
arm (MAV_CMD_COMPONENT_ARM_DISARM), start it (MAV_CMD_MISSION_START), then watch
MISSION_ITEM_REACHED and STATUSTEXT. It never blocks: ``step(now_ns)`` reads what is pending,
moves its state machine on and sends. In a lockstep run the runner steps it once per tick in
the same process as the autopilot, right before the autopilot serves its links, so the upload
is done in the first few ticks of simulated time (the vehicle is disarmed until then) however
fast lockstep runs. A request not answered within ``retry_s`` of simulated time is sent again.

Its scripted events: ``gcs_loss`` (no heartbeat, nothing read or sent, for a while) and
``param`` (PARAM_SET), played once the vehicle has been heard (udpin learns its address then).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import cuv_hil.mavlink  # noqa: F401  (MAVLink 2 before mavutil)
from pymavlink import mavutil

from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mission.items import FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT, Item
from cuv_hil.mission.mission_file import GcsLoss, ParamChange

GCS_SYSTEM, GCS_COMPONENT = 255, 190  # QGroundControl's ids
_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@dataclass
class GroundStationLog:
    reached: list[tuple[int, int]] = field(default_factory=list)  # (t_ns, seq) from MISSION_ITEM_REACHED
    statustext: list[tuple[int, str]] = field(default_factory=list)
    upload_result: int | None = None  # MAV_MISSION_RESULT of the upload
    armed_ns: int | None = None
    started_ns: int | None = None
    refusals: list[str] = field(default_factory=list)  # COMMAND_ACK results other than ACCEPTED
    heartbeats_seen: int = 0


def item_int(item: Item, seq: int, target: tuple[int, int]):
    frame = FRAME_GLOBAL_RELATIVE_ALT_INT if item.frame == FRAME_GLOBAL_RELATIVE_ALT else item.frame
    return mavlink.MAVLink_mission_item_int_message(
        target[0], target[1], seq, frame, item.command, 0, int(item.autocontinue),
        *item.params, int(round(item.lat_deg * 1e7)), int(round(item.lon_deg * 1e7)), item.alt_m,
        mavlink.MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


class GroundStation:
    """``step(now_ns)`` once per tick; ``done_starting`` once AUTO was accepted."""

    def __init__(
        self,
        items: Sequence[Item],
        events: Sequence[GcsLoss | ParamChange] = (),
        *,
        target: tuple[int, int] = (1, 1),
        retry_s: float = 0.5,
        heartbeat_s: float = 1.0,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=GCS_SYSTEM, source_component=GCS_COMPONENT, robust_parsing=True
        )
        self.port = self.conn.port.getsockname()[1]
        self.items = list(items)
        self.target = target
        self.log = GroundStationLog()
        self._events = sorted(events, key=lambda e: e.at_s)
        self._silent_until_ns: int | None = None
        self._retry_ns = round(retry_s * 1e9)
        self._heartbeat_ns = round(heartbeat_s * 1e9)
        self._next_heartbeat_ns = 0
        self._state = "connect"  # connect → upload → arm → start → flying
        self._sent_ns: int | None = None  # when the pending request was sent

    @property
    def url(self) -> str:
        """Where the vehicle's GCS server must send to (its ``connection``)."""
        return f"udpout:127.0.0.1:{self.port}"

    @property
    def state(self) -> str:
        return self._state

    def close(self) -> None:
        self.conn.close()

    # ------------------------------------------------------------------ the loop

    def step(self, now_ns: int) -> None:
        if self._state != "connect":  # udpin learns where the vehicle is from its first message
            self._play_events(now_ns)
        if self._silent(now_ns):
            return
        self._silent_until_ns = None
        for msg in self._receive():
            self._handle(msg, now_ns)
        if now_ns >= self._next_heartbeat_ns:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_heartbeat_ns = now_ns + self._heartbeat_ns
        if self._sent_ns is not None and now_ns - self._sent_ns >= self._retry_ns:
            self._request(now_ns)  # unanswered: again, as QGC retries

    def _receive(self) -> list:
        out = []
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
        return out

    def _silent(self, now_ns: int) -> bool:
        return self._silent_until_ns is not None and now_ns < self._silent_until_ns

    def _play_events(self, now_ns: int) -> None:
        while self._events and round(self._events[0].at_s * 1e9) <= now_ns:
            if isinstance(self._events[0], ParamChange) and self._silent(now_ns):
                break  # an operator without a link cannot set a parameter: held until it is back
            e = self._events.pop(0)
            if isinstance(e, GcsLoss):
                self._silent_until_ns = (now_ns + round(e.duration_s * 1e9)) if e.duration_s else 1 << 62
            else:
                self.conn.mav.param_set_send(*self.target, e.name.encode(), e.value, mavlink.MAV_PARAM_TYPE_REAL32)

    # ------------------------------------------------------------- state machine

    def _request(self, now_ns: int) -> None:
        sys_id, comp = self.target
        if self._state == "upload":
            self.conn.mav.mission_count_send(sys_id, comp, len(self.items), mavlink.MAV_MISSION_TYPE_MISSION)
        elif self._state == "arm":
            self.conn.mav.command_long_send(sys_id, comp, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        elif self._state == "start":
            self.conn.mav.command_long_send(sys_id, comp, mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        self._sent_ns = now_ns if self._state in ("upload", "arm", "start") else None

    def _to(self, state: str, now_ns: int) -> None:
        self._state = state
        self._request(now_ns)

    def _handle(self, msg, now_ns: int) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.log.heartbeats_seen += 1
            if self._state == "connect" and msg.get_srcSystem() == self.target[0]:
                self._next_heartbeat_ns = now_ns  # ours before sent went nowhere: one now, so the vehicle sees us
                self._to("upload", now_ns)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self._state == "upload":
            if 0 <= msg.seq < len(self.items):
                self.conn.mav.send(item_int(self.items[msg.seq], msg.seq, self.target))
                self._sent_ns = now_ns
        elif kind == "MISSION_ACK" and self._state == "upload":
            self.log.upload_result = msg.type
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                self._to("arm", now_ns)
            else:
                self._to("failed", now_ns)
        elif kind == "COMMAND_ACK":
            self._on_ack(msg, now_ns)
        elif kind == "MISSION_ITEM_REACHED":
            self.log.reached.append((now_ns, msg.seq))
        elif kind == "STATUSTEXT":
            self.log.statustext.append((now_ns, msg.text))

    def _on_ack(self, msg, now_ns: int) -> None:
        expected = {"arm": mavlink.MAV_CMD_COMPONENT_ARM_DISARM, "start": mavlink.MAV_CMD_MISSION_START}.get(self._state)
        if msg.command != expected:
            return
        if msg.result == mavlink.MAV_RESULT_ACCEPTED:
            if self._state == "arm":
                self.log.armed_ns = now_ns
                self._to("start", now_ns)
            else:
                self.log.started_ns = now_ns
                self._to("flying", now_ns)
        elif msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
            self.log.refusals.append(f"{self._state}: result {msg.result}")  # retried after retry_s (not yet ready)
