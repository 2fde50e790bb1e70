"""Telemetry streams at settable rates, and the same messages on request.

Positions come from the estimate in the local NED frame; GLOBAL_POSITION_INT and
HOME_POSITION place it on the globe with the configured origin (the local tangent
plane, plenty for a vehicle that stays within kilometres of it). Altitudes follow the
mission convention: relative altitude = -depth.
"""

from __future__ import annotations

import math
from typing import Callable, Mapping

from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.gcs_params import OriginParams, StreamRates
from cuv_hil.mavlink.gcs.heartbeat import next_due_ns
from cuv_hil.mavlink.gcs.vehicle import VehicleInterface, VehicleSnapshot

_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3
_UINT16_MAX = 65535
_INT16_MAX = 32767


def ned_to_lat_lon(north_m: float, east_m: float, origin: OriginParams) -> tuple[float, float]:
    """Local tangent plane to latitude/longitude (deg) with the WGS-84 radii of curvature at the origin."""
    lat0 = math.radians(origin.lat_deg)
    s = math.sin(lat0)
    rn = _WGS84_A_M / math.sqrt(1.0 - _WGS84_E2 * s * s)  # prime vertical radius
    rm = rn * (1.0 - _WGS84_E2) / (1.0 - _WGS84_E2 * s * s)  # meridian radius
    return origin.lat_deg + math.degrees(north_m / rm), origin.lon_deg + math.degrees(east_m / (rn * math.cos(lat0)))


def _heading_cdeg(yaw_rad: float) -> int:
    return int(round(math.degrees(yaw_rad) % 360.0 * 100)) % 36000


def _ms(now_ns: int) -> int:
    return (now_ns // 1_000_000) & 0xFFFFFFFF


class Builders:
    """Each telemetry message from a snapshot; ``None`` when the vehicle has no data for it."""

    def __init__(self, origin: OriginParams) -> None:
        self._origin = origin

    def sys_status(self, s: VehicleSnapshot, now_ns: int) -> Message:
        ahrs = mavlink.MAV_SYS_STATUS_AHRS
        battery = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY if s.battery is not None else 0
        present = ahrs | battery
        health = (ahrs if s.estimator_healthy else 0) | battery
        b = s.battery
        return mavlink.MAVLink_sys_status_message(
            present, present, health, 0,
            int(round(b.voltage_v * 1000)) if b else _UINT16_MAX,
            int(round(b.current_a * 100)) if b and b.current_a >= 0 else -1,
            b.remaining_pct if b else -1,
            0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def attitude(self, s: VehicleSnapshot, now_ns: int) -> Message | None:
        a = s.attitude
        if a is None:
            return None
        return mavlink.MAVLink_attitude_message(
            _ms(now_ns), a.roll_rad, a.pitch_rad, a.yaw_rad, a.p_radps, a.q_radps, a.r_radps
        )

    def global_position_int(self, s: VehicleSnapshot, now_ns: int) -> Message | None:
        p = s.position
        if p is None:
            return None
        lat, lon = ned_to_lat_lon(p.north_m, p.east_m, self._origin)
        hdg = _heading_cdeg(s.attitude.yaw_rad) if s.attitude else _UINT16_MAX
        return mavlink.MAVLink_global_position_int_message(
            _ms(now_ns), int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round((self._origin.alt_m - p.depth_m) * 1000)), int(round(-p.depth_m * 1000)),
            int(round(p.vn_mps * 100)), int(round(p.ve_mps * 100)), int(round(p.vd_mps * 100)), hdg,
        )  # fmt: skip

    def local_position_ned(self, s: VehicleSnapshot, now_ns: int) -> Message | None:
        p = s.position
        if p is None:
            return None
        return mavlink.MAVLink_local_position_ned_message(
            _ms(now_ns), p.north_m, p.east_m, p.depth_m, p.vn_mps, p.ve_mps, p.vd_mps
        )

    def vfr_hud(self, s: VehicleSnapshot, now_ns: int) -> Message | None:
        p = s.position
        heading = int(_heading_cdeg(s.attitude.yaw_rad) // 100) if s.attitude else 0
        ground = math.hypot(p.vn_mps, p.ve_mps) if p else 0.0
        return mavlink.MAVLink_vfr_hud_message(
            s.speed_through_water_mps, ground, heading, s.throttle_pct,
            -p.depth_m if p else 0.0, -p.vd_mps if p else 0.0,
        )  # fmt: skip

    def home_position(self, s: VehicleSnapshot, now_ns: int) -> Message:
        o = self._origin
        return mavlink.MAVLink_home_position_message(
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1000)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, now_ns // 1000,
        )  # fmt: skip

    def servo_output_raw(self, s: VehicleSnapshot, now_ns: int) -> Message:
        pwm = (list(s.servo_pwm_us) + [0] * 16)[:16]
        return mavlink.MAVLink_servo_output_raw_message((now_ns // 1000) & 0xFFFFFFFF, 0, *pwm)

    def battery_status(self, s: VehicleSnapshot, now_ns: int) -> Message | None:
        b = s.battery
        if b is None:
            return None
        # No per-cell data: the pack voltage goes in cell 1, as the message definition allows.
        cells = [min(int(round(b.voltage_v * 1000)), _UINT16_MAX - 1)] + [_UINT16_MAX] * 9
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LION, _INT16_MAX, cells,
            int(round(b.current_a * 100)) if b.current_a >= 0 else -1,
            int(round(b.consumed_mah)) if b.consumed_mah >= 0 else -1, -1, b.remaining_pct,
        )  # fmt: skip

    def extended_sys_state(self, s: VehicleSnapshot, now_ns: int) -> Message:
        landed = mavlink.MAV_LANDED_STATE_IN_AIR if s.armed else mavlink.MAV_LANDED_STATE_ON_GROUND
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)


Producer = Callable[[VehicleSnapshot, int], "Message | None"]


class TelemetryService:
    """Streams messages at their intervals; ``produce`` builds one on request."""

    def __init__(
        self,
        vehicle: VehicleInterface,
        rates: StreamRates,
        origin: OriginParams,
        extra: Mapping[int, Producer] = {},
    ) -> None:
        self._vehicle = vehicle
        b = Builders(origin)
        self._producers: dict[int, Producer] = {
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: b.sys_status,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: b.attitude,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: b.global_position_int,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: b.local_position_ned,
            mavlink.MAVLINK_MSG_ID_VFR_HUD: b.vfr_hud,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: b.home_position,
            mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: b.servo_output_raw,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: b.battery_status,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: b.extended_sys_state,
            **extra,
        }
        by_name = {
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: rates.sys_status_hz,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: rates.attitude_hz,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: rates.global_position_int_hz,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: rates.local_position_ned_hz,
            mavlink.MAVLINK_MSG_ID_VFR_HUD: rates.vfr_hud_hz,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: rates.home_position_hz,
            mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: rates.mission_current_hz,
            mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: rates.servo_output_raw_hz,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: rates.battery_status_hz,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: rates.extended_sys_state_hz,
        }
        self._default_interval_ns = {
            i: (int(1e9 / hz) if hz > 0 else 0) for i, hz in by_name.items() if i in self._producers
        }
        self._interval_ns = dict(self._default_interval_ns)
        self._due_ns: dict[int, int | None] = {i: None for i in self._interval_ns}

    def streamable(self, msg_id: int) -> bool:
        return msg_id in self._producers

    def produce(self, msg_id: int, now_ns: int) -> Message | None:
        producer = self._producers.get(msg_id)
        return producer(self._vehicle.snapshot(now_ns), now_ns) if producer else None

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 = off, 0 = default, > 0 = interval; False if not ours."""
        if msg_id not in self._producers or not math.isfinite(interval_us) or interval_us < -1:
            return False
        if interval_us == -1:
            ns = 0
        elif interval_us == 0:
            ns = self._default_interval_ns.get(msg_id, 0)
        else:
            ns = max(int(interval_us * 1000), 1_000_000)  # at most 1 kHz
        self._interval_ns[msg_id] = ns
        self._due_ns[msg_id] = None
        return True

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL semantics: -1 = off, 0 = not available, else µs."""
        if msg_id not in self._producers:
            return 0
        ns = self._interval_ns.get(msg_id, 0)
        return ns // 1000 if ns > 0 else -1

    def poll(self, now_ns: int) -> list[Message]:
        due = [i for i, ns in self._interval_ns.items() if ns > 0 and (self._due_ns[i] is None or now_ns >= self._due_ns[i])]
        if not due:
            return []
        snap = self._vehicle.snapshot(now_ns)
        out: list[Message] = []
        for msg_id in due:
            self._due_ns[msg_id] = next_due_ns(self._due_ns[msg_id], now_ns, self._interval_ns[msg_id])
            msg = self._producers[msg_id](snap, now_ns)
            if msg is not None:
                out.append(msg)
        return out
