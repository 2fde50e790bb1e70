"""HEARTBEAT: ours at a fixed rate, and the ground station's, whose loss is detected."""

from __future__ import annotations

from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.status import statustext
from cuv_hil.mavlink.gcs.vehicle import VehicleInterface, VehicleSnapshot


def base_mode(snap: VehicleSnapshot) -> int:
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if snap.armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # MAVSDK reads "armed" from this bit only
    return flags


def system_status(snap: VehicleSnapshot) -> int:
    if snap.failsafe is not None:
        return mavlink.MAV_STATE_CRITICAL
    return mavlink.MAV_STATE_ACTIVE if snap.armed else mavlink.MAV_STATE_STANDBY


def heartbeat(snap: VehicleSnapshot) -> Message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE,
        mavlink.MAV_AUTOPILOT_GENERIC,
        base_mode(snap),
        snap.custom_mode,
        system_status(snap),
        3,  # mavlink_version field: always 3 (MAVLink protocol generation)
    )


def next_due_ns(due_ns: int | None, now_ns: int, period_ns: int) -> int:
    """The next send time: keeps the phase (no drift) but never a backlog after a stall."""
    if due_ns is None or now_ns - due_ns >= period_ns:
        return now_ns + period_ns
    return due_ns + period_ns


class HeartbeatService:
    def __init__(self, vehicle: VehicleInterface, *, period_ns: int, gcs_timeout_ns: int) -> None:
        self._vehicle = vehicle
        self._period_ns = period_ns
        self._gcs_timeout_ns = gcs_timeout_ns
        self._next_ns: int | None = None
        self._gcs_seen_ns: int | None = None
        self.gcs_alive = False
        self.gcs_heartbeats = 0

    def handle(self, msg: Message, now_ns: int) -> list[Message]:
        if msg.get_type() != "HEARTBEAT" or msg.type != mavlink.MAV_TYPE_GCS:
            return []
        self.gcs_heartbeats += 1
        self._gcs_seen_ns = now_ns
        if self.gcs_alive:
            return []
        self.gcs_alive = True
        self._vehicle.gcs_link(True, now_ns)
        return statustext(mavlink.MAV_SEVERITY_INFO, "GCS connected")

    def poll(self, now_ns: int) -> list[Message]:
        out: list[Message] = []
        if self._next_ns is None or now_ns >= self._next_ns:
            self._next_ns = next_due_ns(self._next_ns, now_ns, self._period_ns)
            out.append(heartbeat(self._vehicle.snapshot(now_ns)))
        if self.gcs_alive and self._gcs_seen_ns is not None and now_ns - self._gcs_seen_ns > self._gcs_timeout_ns:
            self.gcs_alive = False
            self._vehicle.gcs_link(False, now_ns)
            out += statustext(mavlink.MAV_SEVERITY_WARNING, "GCS heartbeat lost")
        return out
