"""The mission protocol, vehicle side (mavlink-devguide services/mission.md).

- Upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) <-> MISSION_ITEM_INT ... -> MISSION_ACK.
  An item not received within ``item_timeout_s`` is requested again, ``retries`` times,
  then the upload is cancelled (ACK OPERATION_CANCELLED). Out-of-order items are dropped
  and the expected one re-requested. A bad item (unsupported command or frame, latitude,
  longitude or depth out of range) ends the upload with the matching error ACK. Until
  the last item is accepted the old mission stays, whatever happens.
- Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT <-> MISSION_ITEM_INT;
  the GCS's ACK closes it. Requests are answered statelessly, so a GCS retry just works.
- Legacy MISSION_REQUEST is answered with MISSION_ITEM_INT, legacy MISSION_ITEM accepted
  in an upload (positions in degrees, converted), as the protocol page asks.
- Fence and rally are not implemented (and not claimed in AUTOPILOT_VERSION): their
  download is MISSION_COUNT 0, clearing them succeeds, uploading any is UNSUPPORTED.
- Depth: positional items use MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT), z = -depth_m.
  There is no home item: seq 0 is the first real item.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.gcs_params import MissionParams
from cuv_hil.mavlink.gcs.status import statustext
from cuv_hil.mavlink.gcs.vehicle import MissionItem, VehicleInterface

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL

POSITIONAL_COMMANDS = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME}
OTHER_COMMANDS = {mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_CHANGE_SPEED}
RELATIVE_FRAMES = {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def validate(item: MissionItem, max_depth_m: float) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong."""
    if item.command not in POSITIONAL_COMMANDS | OTHER_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    for i, p in enumerate((item.param1, item.param2, item.param3, item.param4)):
        if math.isinf(p):
            return mavlink.MAV_MISSION_INVALID_PARAM1 + i
    if item.command in POSITIONAL_COMMANDS:
        if item.frame not in RELATIVE_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if not -900_000_000 <= item.x <= 900_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if not (math.isfinite(item.z) and -max_depth_m <= item.z <= 0.0):
            return mavlink.MAV_MISSION_INVALID_PARAM7  # above the surface, too deep, or NaN
        if item.command == mavlink.MAV_CMD_NAV_LOITER_TIME and not item.param1 >= 0:
            return mavlink.MAV_MISSION_INVALID_PARAM1
    if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and not (item.param2 > 0 or item.param2 == -1):
        return mavlink.MAV_MISSION_INVALID_PARAM2
    return mavlink.MAV_MISSION_ACCEPTED


def item_from_message(msg: Message) -> MissionItem:
    """MISSION_ITEM_INT as is; legacy MISSION_ITEM with its degrees scaled to 1e7 integers."""
    if msg.get_type() == "MISSION_ITEM":
        x, y = msg.x, msg.y
        if math.isfinite(x) and math.isfinite(y) and abs(x) <= 215 and abs(y) <= 215:
            xi, yi = int(round(x * 1e7)), int(round(y * 1e7))
        else:
            xi, yi = 2**31 - 1, 2**31 - 1  # unrepresentable: validate() refuses it
    else:
        xi, yi = msg.x, msg.y
    return MissionItem(
        msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
        msg.param1, msg.param2, msg.param3, msg.param4, xi, yi, msg.z,
    )  # fmt: skip


@dataclass
class _Upload:
    sender: tuple[int, int]
    mission_type: int
    count: int
    deadline_ns: int
    retries_left: int
    items: list[MissionItem] = field(default_factory=list)


@dataclass
class MissionCounters:
    uploads_accepted: int = 0
    uploads_failed: int = 0
    rerequests: int = 0
    out_of_order: int = 0
    downloads: int = 0
    items_sent: int = 0
    dropped: int = 0  # items or acks that belong to no operation


class MissionService:
    def __init__(self, vehicle: VehicleInterface, params: MissionParams) -> None:
        self._vehicle = vehicle
        self._params = params
        self._timeout_ns = int(params.item_timeout_s * 1e9)
        self.items: tuple[MissionItem, ...] = ()
        self._upload: _Upload | None = None
        self._last_accepted: tuple[tuple[int, int], int, int] | None = None  # sender, type, count
        self._current_seq: int | None = None
        self.counters = MissionCounters()

    # ------------------------------------------------------------------ routing

    def handle(self, msg: Message, now_ns: int) -> list[Message]:
        kind = msg.get_type()
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_COUNT":
            return self._start_upload(msg, sender, now_ns)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._receive_item(msg, sender, now_ns)
        if kind == "MISSION_REQUEST_LIST":
            count = len(self.items) if msg.mission_type == MISSION else 0
            self.counters.downloads += 1
            return [mavlink.MAVLink_mission_count_message(*sender, count, msg.mission_type)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._send_item(msg, sender)
        if kind == "MISSION_CLEAR_ALL":
            return self._clear(msg, sender)
        if kind == "MISSION_SET_CURRENT":
            return self._set_current(msg.seq, now_ns)
        if kind == "MISSION_ACK":
            return []  # the GCS closing a download: nothing left to do
        return []

    # ------------------------------------------------------------------- upload

    def _ack(self, sender: tuple[int, int], result: int, mission_type: int) -> Message:
        return mavlink.MAVLink_mission_ack_message(sender[0], sender[1], result, mission_type)

    def _request(self, up: _Upload, now_ns: int) -> Message:
        up.deadline_ns = now_ns + self._timeout_ns
        return mavlink.MAVLink_mission_request_int_message(*up.sender, len(up.items), up.mission_type)

    def _start_upload(self, msg: Message, sender: tuple[int, int], now_ns: int) -> list[Message]:
        mtype, count = msg.mission_type, msg.count
        if self._upload is not None and self._upload.sender != sender:
            return [self._ack(sender, mavlink.MAV_MISSION_DENIED, mtype)]  # busy with another GCS
        self._upload = None  # the same GCS starting again replaces its own upload
        if mtype != MISSION:
            result = mavlink.MAV_MISSION_ACCEPTED if count == 0 else mavlink.MAV_MISSION_UNSUPPORTED
            return [self._ack(sender, result, mtype)]
        if count > self._params.max_items:
            self.counters.uploads_failed += 1
            return [self._ack(sender, mavlink.MAV_MISSION_NO_SPACE, mtype)]
        if count == 0:
            return self._commit((), sender, mtype)
        self._upload = _Upload(sender, mtype, count, 0, self._params.retries)
        return [self._request(self._upload, now_ns)]

    def _receive_item(self, msg: Message, sender: tuple[int, int], now_ns: int) -> list[Message]:
        up = self._upload
        if up is None or up.sender != sender or msg.mission_type != up.mission_type:
            last = self._last_accepted
            if last is not None and last == (sender, msg.mission_type, msg.seq + 1):
                return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)]  # our ACK was lost
            self.counters.dropped += 1
            return []
        if msg.seq != len(up.items):
            self.counters.out_of_order += 1
            return [self._request(up, now_ns)]  # drop it, ask again for the one we need
        item = item_from_message(msg)
        result = validate(item, self._params.max_depth_m)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None
            self.counters.uploads_failed += 1
            return [self._ack(sender, result, up.mission_type)] + statustext(
                mavlink.MAV_SEVERITY_WARNING, f"Mission item {item.seq} refused ({_result_name(result)}); old mission kept"
            )
        up.items.append(item)
        up.retries_left = self._params.retries
        if len(up.items) < up.count:
            return [self._request(up, now_ns)]
        self._upload = None
        return self._commit(tuple(up.items), sender, up.mission_type)

    def _commit(self, items: tuple[MissionItem, ...], sender: tuple[int, int], mtype: int) -> list[Message]:
        ok, reason = self._vehicle.set_mission(items)
        if not ok:
            self.counters.uploads_failed += 1
            return [self._ack(sender, mavlink.MAV_MISSION_ERROR, mtype)] + statustext(
                mavlink.MAV_SEVERITY_WARNING, f"Mission refused: {reason}"
            )
        self.items = items
        self._last_accepted = (sender, mtype, len(items))
        self.counters.uploads_accepted += 1
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED, mtype)]

    # ----------------------------------------------------------------- download

    def _send_item(self, msg: Message, sender: tuple[int, int]) -> list[Message]:
        items = self.items if msg.mission_type == MISSION else ()
        if not 0 <= msg.seq < len(items):
            return [self._ack(sender, mavlink.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)]
        it = items[msg.seq]
        self.counters.items_sent += 1
        return [
            mavlink.MAVLink_mission_item_int_message(
                *sender, it.seq, it.frame, it.command, int(it.seq == self._vehicle_seq()), it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, MISSION,
            )
        ]  # fmt: skip

    # ------------------------------------------------------------ clear, current

    def _clear(self, msg: Message, sender: tuple[int, int]) -> list[Message]:
        if msg.mission_type not in (MISSION, ALL_TYPES):
            return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)]  # nothing stored
        ok, reason = self._vehicle.set_mission(())
        if not ok:
            return [self._ack(sender, mavlink.MAV_MISSION_ERROR, msg.mission_type)] + statustext(
                mavlink.MAV_SEVERITY_WARNING, f"Mission clear refused: {reason}"
            )
        self.items = ()
        self._last_accepted = None
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)]

    def _set_current(self, seq: int, now_ns: int) -> list[Message]:
        if not 0 <= seq < len(self.items):
            return statustext(mavlink.MAV_SEVERITY_WARNING, f"No mission item {seq}")
        ok, reason = self._vehicle.set_current_item(seq)
        if not ok:
            return statustext(mavlink.MAV_SEVERITY_WARNING, f"Set current item refused: {reason}")
        return [self.mission_current(now_ns)]

    def _vehicle_seq(self) -> int:
        return self._current_seq if self._current_seq is not None else 0

    def mission_current(self, now_ns: int) -> Message:
        seq = self._vehicle.snapshot(now_ns).mission_seq
        self._current_seq = seq
        state = mavlink.MISSION_STATE_NO_MISSION if not self.items else mavlink.MISSION_STATE_UNKNOWN
        return mavlink.MAVLink_mission_current_message(seq, len(self.items), state, 0)

    # --------------------------------------------------------------------- poll

    def poll(self, now_ns: int) -> list[Message]:
        out: list[Message] = []
        up = self._upload
        if up is not None and now_ns >= up.deadline_ns:
            if up.retries_left > 0:
                up.retries_left -= 1
                self.counters.rerequests += 1
                out.append(self._request(up, now_ns))
            else:
                self._upload = None
                self.counters.uploads_failed += 1
                out.append(self._ack(up.sender, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type))
                out += statustext(mavlink.MAV_SEVERITY_WARNING, "Mission upload timed out; old mission kept")
        for seq in self._vehicle.take_reached_items():
            out.append(mavlink.MAVLink_mission_item_reached_message(seq))
        seq = self._vehicle.snapshot(now_ns).mission_seq
        if self._current_seq is not None and seq != self._current_seq:
            out.append(self.mission_current(now_ns))  # broadcast on change, besides the stream
        self._current_seq = seq
        return out


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else str(result)
