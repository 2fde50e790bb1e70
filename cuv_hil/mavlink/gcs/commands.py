"""The command protocol: every COMMAND_LONG / COMMAND_INT gets one COMMAND_ACK, addressed
to its sender; what we do not do is UNSUPPORTED at once.

Retries: a GCS that lost our ack sends the command again (COMMAND_LONG with
``confirmation`` > 0; COMMAND_INT has no such field, so an identical one counts).
Within ``dedupe_ns`` a retry gets the first answer without running the action twice.
Requests for information (REQUEST_MESSAGE, message intervals) are simply answered again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.gcs_params import OriginParams
from cuv_hil.mavlink.gcs.status import statustext
from cuv_hil.mavlink.gcs.telemetry import TelemetryService
from cuv_hil.mavlink.gcs.vehicle import GeoTarget, VehicleInterface

ARM_FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: skip pre-arm checks
INT32_MAX = 2**31 - 1
RESULT_UNSUPPORTED_MAV_FRAME = 9  # MAV_RESULT_COMMAND_UNSUPPORTED_MAV_FRAME (newer than this pymavlink's enum)

# REQUEST_MESSAGE helpers not in the telemetry streams: (param2, now_ns) -> messages
OnRequest = Callable[[float, int], list[Message]]


@dataclass(frozen=True)
class Command:
    """COMMAND_LONG and COMMAND_INT in one shape: positions as degrees (NaN = not given)."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    lat_deg: float
    lon_deg: float
    z: float
    frame: int
    confirmation: int
    is_int: bool

    @staticmethod
    def from_message(msg: Message) -> "Command":
        if msg.get_type() == "COMMAND_INT":
            lat = math.nan if msg.x == INT32_MAX else msg.x * 1e-7
            lon = math.nan if msg.y == INT32_MAX else msg.y * 1e-7
            return Command(msg.command, msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, msg.z, msg.frame, 0, True)
        return Command(
            msg.command, msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7,
            mavlink.MAV_FRAME_GLOBAL, msg.confirmation, False,
        )  # fmt: skip

    def key(self, sender: tuple[int, int]) -> tuple:
        values = (self.p1, self.p2, self.p3, self.p4, self.lat_deg, self.lon_deg, self.z)
        return (sender, self.command, self.is_int, self.frame, tuple("nan" if math.isnan(v) else v for v in values))


def _given(v: float) -> bool:
    return math.isfinite(v)


_INFORMATIONAL = {
    mavlink.MAV_CMD_REQUEST_MESSAGE,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION,
}
_GLOBAL_AMSL_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT}
_GLOBAL_RELATIVE_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


class CommandService:
    def __init__(
        self,
        vehicle: VehicleInterface,
        telemetry: TelemetryService,
        origin: OriginParams,
        on_request: Mapping[int, OnRequest],
        *,
        dedupe_ns: int,
    ) -> None:
        self._vehicle = vehicle
        self._telemetry = telemetry
        self._origin = origin
        self._on_request = dict(on_request)
        self._dedupe_ns = dedupe_ns
        self._answered: dict[tuple, tuple[int, int]] = {}  # key -> (result, t_ns)
        self._handlers: dict[int, Callable[[Command, int], tuple[int, list[Message]]]] = {
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c, t: self._send(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0.0, t),
            mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: lambda c, t: self._send(300, 0.0, t),
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval,
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self._set_mode,
            mavlink.MAV_CMD_MISSION_START: self._mission_start,
            mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, t: self._outcome(self._vehicle.return_to_launch(t), "Return"),
            mavlink.MAV_CMD_DO_REPOSITION: self._reposition,
            mavlink.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
        }
        self.retries_answered = 0
        self.unsupported = 0

    def handle(self, msg: Message, now_ns: int) -> list[Message]:
        if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
            return []
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = Command.from_message(msg)
        key = cmd.key(sender)
        self._answered = {k: v for k, v in self._answered.items() if now_ns - v[1] <= self._dedupe_ns}
        cached = self._answered.get(key)
        is_retry = cached is not None and (cmd.is_int or cmd.confirmation > 0)
        if is_retry and cmd.command not in _INFORMATIONAL:
            self.retries_answered += 1
            return [self._ack(cmd.command, cached[0], sender)]
        handler = self._handlers.get(cmd.command)
        if handler is None:
            self.unsupported += 1
            result, extra = mavlink.MAV_RESULT_UNSUPPORTED, []
        else:
            result, extra = handler(cmd, now_ns)
        self._answered[key] = (result, now_ns)
        return [self._ack(cmd.command, result, sender)] + extra

    def poll(self, now_ns: int) -> list[Message]:
        return []

    @staticmethod
    def _ack(command: int, result: int, sender: tuple[int, int]) -> Message:
        return mavlink.MAVLink_command_ack_message(command, result, 0, 0, sender[0], sender[1])

    @staticmethod
    def _outcome(outcome: tuple[bool, str], what: str) -> tuple[int, list[Message]]:
        ok, reason = outcome
        if ok:
            return mavlink.MAV_RESULT_ACCEPTED, []
        return mavlink.MAV_RESULT_FAILED, statustext(mavlink.MAV_SEVERITY_WARNING, f"{what} refused: {reason}")

    # ------------------------------------------------------------- information

    def _send(self, msg_id: int, param2: float, now_ns: int) -> tuple[int, list[Message]]:
        if msg_id in self._on_request:
            msgs = self._on_request[msg_id](param2, now_ns)
        elif self._telemetry.streamable(msg_id):
            one = self._telemetry.produce(msg_id, now_ns)
            msgs = [one] if one is not None else []
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED, []
        if not msgs:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, []  # no data for it yet
        return mavlink.MAV_RESULT_ACCEPTED, msgs

    def _request_message(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        if not _given(c.p1) or c.p1 < 0:
            return mavlink.MAV_RESULT_DENIED, []
        return self._send(int(c.p1), c.p2 if _given(c.p2) else 0.0, now_ns)

    def _set_interval(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        if not (_given(c.p1) and _given(c.p2)) or c.p2 < -1:
            return mavlink.MAV_RESULT_DENIED, []
        if not self._telemetry.set_interval(int(c.p1), c.p2):
            return mavlink.MAV_RESULT_UNSUPPORTED, []  # not a message we stream
        return mavlink.MAV_RESULT_ACCEPTED, []

    def _get_interval(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        if not _given(c.p1):
            return mavlink.MAV_RESULT_DENIED, []
        msg_id = int(c.p1)
        return mavlink.MAV_RESULT_ACCEPTED, [
            mavlink.MAVLink_message_interval_message(msg_id, self._telemetry.interval_us(msg_id))
        ]

    # ----------------------------------------------------------------- actions

    def _arm_disarm(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        force = c.p2 == ARM_FORCE_MAGIC
        if c.p1 == 1.0:
            return self._outcome(self._vehicle.arm(force, now_ns), "Arming")
        if c.p1 == 0.0:
            return self._outcome(self._vehicle.disarm(force, now_ns), "Disarming")
        return mavlink.MAV_RESULT_DENIED, []

    def _set_mode(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        known = {m.custom_mode: m.name for m in self._vehicle.modes()}
        if not (_given(c.p1) and _given(c.p2)) or not int(c.p1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, statustext(mavlink.MAV_SEVERITY_WARNING, "Only custom modes are supported")
        mode = int(c.p2)
        if mode not in known:
            return mavlink.MAV_RESULT_DENIED, statustext(mavlink.MAV_SEVERITY_WARNING, f"No mode {mode}")
        return self._outcome(self._vehicle.set_mode(mode, now_ns), f"Mode {known[mode]}")

    def _mission_start(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        first = int(c.p1) if _given(c.p1) else 0
        last = int(c.p2) if _given(c.p2) else -1
        return self._outcome(self._vehicle.start_mission(first, last, now_ns), "Mission start")

    def _set_mission_current(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        if not _given(c.p1) or c.p1 < 0:
            return mavlink.MAV_RESULT_DENIED, []
        result, text = self._outcome(self._vehicle.set_current_item(int(c.p1)), "Set current item")
        current = self._telemetry.produce(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, now_ns)
        return result, text + ([current] if current is not None else [])

    def _reposition(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        if not (_given(c.lat_deg) and _given(c.lon_deg)) or abs(c.lat_deg) > 90 or abs(c.lon_deg) > 180:
            return mavlink.MAV_RESULT_DENIED, statustext(mavlink.MAV_SEVERITY_WARNING, "Reposition needs a valid lat/lon")
        if not _given(c.z):
            pos = self._vehicle.snapshot(now_ns).position
            depth_m = pos.depth_m if pos is not None else 0.0  # keep the present depth
        elif c.frame in _GLOBAL_RELATIVE_FRAMES:
            depth_m = -c.z
        elif c.frame in _GLOBAL_AMSL_FRAMES:
            depth_m = self._origin.alt_m - c.z
        else:
            return RESULT_UNSUPPORTED_MAV_FRAME, []
        speed = c.p1 if _given(c.p1) and c.p1 > 0 else None
        return self._outcome(self._vehicle.reposition(GeoTarget(c.lat_deg, c.lon_deg, depth_m), speed, now_ns), "Reposition")

    def _change_speed(self, c: Command, now_ns: int) -> tuple[int, list[Message]]:
        """param1 speed type (0 air = through water, 1 ground; climb/descent not), param2 m/s: -1 no change, -2 default."""
        if _given(c.p1) and int(c.p1) not in (mavlink.SPEED_TYPE_AIRSPEED, mavlink.SPEED_TYPE_GROUNDSPEED):
            return mavlink.MAV_RESULT_DENIED, statustext(
                mavlink.MAV_SEVERITY_WARNING, f"Speed change refused: speed type {c.p1:g}: only 0 (water) or 1 (ground)")
        if not _given(c.p2) or c.p2 == -1.0:
            return mavlink.MAV_RESULT_ACCEPTED, []  # -1: no change
        if c.p2 != -2.0 and not c.p2 > 0:
            return mavlink.MAV_RESULT_DENIED, statustext(
                mavlink.MAV_SEVERITY_WARNING, f"Speed change refused: {c.p2:g} m/s: must be > 0 (-1 no change, -2 default)")
        speed = None if c.p2 == -2.0 else c.p2
        result, msgs = self._outcome(self._vehicle.change_speed(speed), "Speed change")
        if result == mavlink.MAV_RESULT_ACCEPTED:  # the operator reads what is now in force
            text = "Speed limit: the vehicle's default" if speed is None else f"Speed limit {speed:.2f} m/s"
            msgs = statustext(mavlink.MAV_SEVERITY_INFO, text)
        return result, msgs
