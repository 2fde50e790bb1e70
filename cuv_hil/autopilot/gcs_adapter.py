"""The autopilot process as the GCS link's ``VehicleInterface`` (``cuv_hil.mavlink.gcs.vehicle``).

The ground station talks in modes, arming, lat/lon waypoints and sticks; this adapter
turns that into the process's mode machine (``AutopilotProcess.request_mode``, whose
refusal reasons go back to the operator) and the ``Navigator``'s targets and missions.

- Arming: pre-arm checks (HIL link alive, estimator healthy; skipped when forced), then
  POSITION_HOLD at the present estimate, or DEPTH_HOLD when there is no position.
  Other modes are asked for with DO_SET_MODE once armed; DISARMED disarms.
- Missions: WAYPOINT / LOITER_TIME items become Navigator waypoints (lat/lon → NED about
  the configured origin, z = −depth) with their hold time (param1) and, for WAYPOINT, their
  acceptance radius (param2; 0: the configured one); RETURN_TO_LAUNCH a waypoint at the
  launch point at the surface; a DO_CHANGE_SPEED item (speed type 0 or 1, param2 > 0) sets
  the speed limit from the next waypoint on. The Navigator's waypoint progress
  (``WaypointMission.reached``, on arrival, before the hold) becomes MISSION_ITEM_REACHED.
- RTL: POSITION_HOLD at the launch point (the estimate when armed) at 0 m depth: it
  surfaces and comes back. DO_REPOSITION: POSITION_HOLD at the target, its param1 speed
  (when > 0) as the speed limit.
- Speed: DO_CHANGE_SPEED caps |u| (``Navigator.set_speed_limit``) in the present mode, until
  overridden or the mode changes; None (-2 on the wire) returns to ``guidance.speed_limit_mps``.
- Failsafes (``snapshot().failsafe``, announced by the GCS status monitor as STATUSTEXT):
  GCS heartbeat lost while armed → ``gcs_loss_action`` (surface, or continue); a dead
  ESC (no fresh ESC_STATUS); the HIL link lost. A GCS-loss failsafe stays until the
  operator acts (arm, disarm, a mode, RTL, mission start); when the link returns its text
  says how long it was gone and what was done, so the operator reads it on reconnecting.

The GCS passes its own clock (``gcs_time``: wall or simulated) as ``now_ns``; navigation uses the process's
simulated time ``process.t_ns``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

from cuv_hil.autopilot.allocation import duty_pct_to_pwm_us
from cuv_hil.autopilot.guidance import Waypoint, WaypointMission
from cuv_hil.autopilot.modes import Mode, mode_from_custom
from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.outputs import by_channel
from cuv_hil.autopilot.process import AutopilotProcess
from cuv_hil.geo import GeoOrigin, lat_lon_to_ned
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.vehicle import (
    Attitude,
    GeoTarget,
    ManualInput,
    MissionItem,
    ModeInfo,
    Outcome,
    PositionEstimate,
    VehicleSnapshot,
)

_POSITION_COMMANDS = (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME)
_STICK_SCALE = 1000  # MANUAL_CONTROL units per full stick
_ESC_NAMES = ("HL", "HR", "VFL", "VFR", "VBL", "VBR")
_ZERO6 = (0.0,) * 6


class GcsAdapter:
    def __init__(self, process: AutopilotProcess, navigator: Navigator, origin: GeoOrigin) -> None:
        self._process = process
        self._nav = navigator
        self._origin = origin
        self._modes = tuple(ModeInfo(m.name, int(m)) for m in Mode)
        self._waypoints: tuple[Waypoint, ...] = ()
        self._seqs: tuple[int, ...] = ()  # mission seq of each waypoint
        self._first = 0  # the waypoint the Navigator's mission starts at
        self._reported = 0  # entries of the Navigator mission's ``reached`` already reported
        self._launch: tuple[float, float] | None = None
        self._gcs_lost_at_ns: int | None = None
        self._gcs_failsafe: str | None = None
        self._servo_key: tuple | None = None  # (duties, PWM map, channels) that _servo was built from
        self._servo: tuple[int, ...] = ()

    @property
    def launch_ned(self) -> tuple[float, float] | None:
        """Where the vehicle was armed (north, east m): RTL's destination."""
        return self._launch

    # ---------------------------------------------------------------- state

    def modes(self) -> Sequence[ModeInfo]:
        return self._modes

    def snapshot(self, now_ns: int) -> VehicleSnapshot:
        p = self._process
        t_ns = p.t_ns
        est = self._nav.estimator.estimate()
        health = self._nav.estimator.health(t_ns)
        position = attitude = None
        speed = 0.0
        if est is not None:
            c, s = math.cos(est.heading_rad), math.sin(est.heading_rad)
            position = PositionEstimate(est.north_m, est.east_m, est.depth_m or 0.0, est.surge_mps * c,
                                        est.surge_mps * s, est.depth_rate_mps or 0.0)
            attitude = Attitude(0.0, 0.0, est.heading_rad, 0.0, 0.0, est.yaw_rate_rads)  # the EKF holds heading only
            speed = est.surge_mps
        armed = p.mode.armed
        duty = p.duty_pct if armed else _ZERO6
        return VehicleSnapshot(
            armed=armed,
            custom_mode=int(p.mode),
            estimator_healthy=health.healthy,
            failsafe=self._failsafe(t_ns),
            position=position,
            attitude=attitude,
            speed_through_water_mps=speed,
            throttle_pct=int(round(max((abs(d) for d in duty[:2]), default=0.0))),
            battery=p.escs.battery(t_ns),
            servo_pwm_us=self._servo_pwm_us(duty),
            mission_seq=self._current_seq(),
        )

    def _servo_pwm_us(self, duty: Sequence[float]) -> tuple[int, ...]:
        """The outputs by channel, remembered while the duties and the maps stay (the GCS asks every step)."""
        params = self._process.params
        pwm, channels = params.navigation.allocation.pwm, params.output.channels
        key = (duty, pwm, channels)
        last = self._servo_key
        if last is None or last[0] != duty or last[1] is not pwm or last[2] is not channels:
            self._servo = tuple(by_channel([duty_pct_to_pwm_us(d, pwm, r) for d, r in zip(duty, pwm.reversed)],
                                           channels, 0))
            self._servo_key = key
        return self._servo

    def _failsafe(self, t_ns: int) -> str | None:
        texts = [self._gcs_failsafe] if self._gcs_failsafe else []
        dead = self._process.escs.dead(t_ns)
        if dead:
            texts.append("ESC dead (no status): " + ", ".join(_ESC_NAMES[i] for i in dead))
        if self._process.plant_lost:
            texts.append("HIL link lost")
        return "; ".join(texts) or None

    # ------------------------------------------------------------- arming, modes

    def arm(self, force: bool, now_ns: int) -> Outcome:
        p = self._process
        if p.mode.armed:
            return True, ""
        t_ns = p.t_ns
        if not force:
            if not p.plant_alive:
                return False, "HIL link not alive: no sensor data from the plant"
            health = self._nav.estimator.health(t_ns)
            if not health.healthy:
                return False, f"estimator not healthy: {health.reason}"
        est = self._nav.estimator.estimate()
        if est is not None:
            self._nav.set_target(est.north_m, est.east_m, None)  # hold here, not at an old reposition target
            self._launch = (est.north_m, est.east_m)
        self._clear_gcs_failsafe()
        result = p.request_mode(Mode.POSITION_HOLD)
        if not result.accepted:
            fallback = p.request_mode(Mode.DEPTH_HOLD)
            if not fallback.accepted:
                return False, result.reason
        return True, ""

    def disarm(self, force: bool, now_ns: int) -> Outcome:
        self._clear_gcs_failsafe()
        self._process.request_mode(Mode.DISARMED)
        return True, ""

    def set_mode(self, custom_mode: int, now_ns: int) -> Outcome:
        mode = mode_from_custom(custom_mode)
        if mode is None:
            return False, f"no mode {custom_mode}"
        if mode is Mode.DISARMED:
            return self.disarm(False, now_ns)
        if not self._process.mode.armed:
            return False, f"{mode.name}: arm first"
        return self._request(mode)

    def _request(self, mode: Mode) -> Outcome:
        result = self._process.request_mode(mode)
        if result.accepted:
            self._clear_gcs_failsafe()
        return result.accepted, result.reason

    # ----------------------------------------------------------------- mission

    def set_mission(self, items: tuple[MissionItem, ...]) -> Outcome:
        if self._process.mode is Mode.AUTO:
            return False, "mission running: change mode before uploading"
        waypoints, seqs = [], []
        speed: float | None = None  # from a DO_CHANGE_SPEED item, for the next waypoint
        for item in items:
            if item.command in _POSITION_COMMANDS:
                n, e = lat_lon_to_ned(item.lat_deg, item.lon_deg, self._origin)
                radius = item.param2 if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and item.param2 > 0 else None
                waypoints.append(Waypoint(n, e, item.depth_m, hold_s=item.param1 if item.param1 > 0 else 0.0,
                                          accept_radius_m=radius, speed_mps=speed))
            elif item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                n, e = self._launch or (0.0, 0.0)
                waypoints.append(Waypoint(n, e, 0.0, speed_mps=speed))
            else:
                if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and _horizontal_speed(item):
                    speed = item.param2
                continue
            speed = None
            seqs.append(item.seq)
        try:
            self._nav.set_mission(tuple(waypoints))
        except ValueError as exc:
            return False, str(exc)
        self._waypoints, self._seqs, self._first, self._reported = tuple(waypoints), tuple(seqs), 0, 0
        return True, ""

    def start_mission(self, first_seq: int, last_seq: int, now_ns: int) -> Outcome:
        if not self._waypoints:
            return False, "no mission loaded"
        if not self._process.mode.armed:
            return False, "arm first"
        if first_seq > 0 or self._mission_done():
            ok, reason = self.set_current_item(first_seq)
            if not ok:
                return ok, reason
        return self._request(Mode.AUTO)

    def set_current_item(self, seq: int) -> Outcome:
        index = next((i for i, s in enumerate(self._seqs) if s >= seq), None)
        if index is None:
            return False, f"no mission item {seq} with a position"
        rest = self._waypoints[index:]
        speed = WaypointMission(self._waypoints, 1.0).speed_in_effect_mps(index)  # set by an item before the cut
        self._nav.set_mission((replace(rest[0], speed_mps=speed), *rest[1:]))
        self._first, self._reported = index, 0
        return True, ""

    def _mission(self) -> WaypointMission | None:
        m = self._nav.mission
        return m if isinstance(m, WaypointMission) and self._waypoints else None

    def _mission_done(self) -> bool:
        m = self._mission()
        return m is not None and len(m.reached) == len(m.waypoints)

    def _current_seq(self) -> int:
        m = self._mission()
        return self._seqs[self._first + m.current] if m is not None else 0

    def take_reached_items(self) -> Sequence[int]:
        m = self._mission()
        if m is None:
            return ()
        new = m.reached[self._reported:]
        self._reported = len(m.reached)
        return [self._seqs[self._first + i] for i in new]

    # -------------------------------------------------------------- go-to commands

    def return_to_launch(self, now_ns: int) -> Outcome:
        if not self._process.mode.armed:
            return False, "not armed"
        n, e = self._launch or (0.0, 0.0)
        self._nav.set_target(n, e, 0.0)
        return self._request(Mode.POSITION_HOLD)

    def reposition(self, target: GeoTarget, speed_mps: float | None, now_ns: int) -> Outcome:
        if not self._process.mode.armed:
            return False, "not armed"
        n, e = lat_lon_to_ned(target.lat_deg, target.lon_deg, self._origin)
        try:
            self._nav.set_target(n, e, target.depth_m)
        except ValueError as exc:
            return False, str(exc)
        ok, reason = self._request(Mode.POSITION_HOLD)
        if ok and speed_mps is not None:
            self._nav.set_speed_limit(speed_mps, Mode.POSITION_HOLD)
        return ok, reason

    def change_speed(self, speed_mps: float | None) -> Outcome:
        mode = self._process.mode
        if mode not in (Mode.POSITION_HOLD, Mode.AUTO):
            return False, f"{mode.name} has no speed to limit (POSITION_HOLD and AUTO have)"
        try:
            self._nav.set_speed_limit(speed_mps, mode)
        except ValueError as exc:
            return False, str(exc)
        limit = self._nav.speed_limit_mps(mode)
        self._process.log_event(f"speed limit {limit:g} m/s" if limit is not None else "no speed limit")
        return True, ""

    def manual_control(self, manual: ManualInput, now_ns: int) -> None:
        # back to MANUAL_CONTROL's units (z 0..1000, 500 neutral), which MANUAL's stick law takes
        self._process.manual_input(
            round(manual.x * _STICK_SCALE), round(manual.z * _STICK_SCALE), round(manual.r * _STICK_SCALE)
        )

    # -------------------------------------------------------------- the GCS link

    def gcs_link(self, alive: bool, now_ns: int) -> None:
        p = self._process
        if not alive:
            if not p.mode.armed:
                return
            self._gcs_lost_at_ns = now_ns
            if p.params.gcs_loss_action == "surface":
                p.request_mode(Mode.SURFACE)
                self._gcs_failsafe = "GCS lost: surfacing"
            else:
                self._gcs_failsafe = f"GCS lost: continuing {p.mode.name}"
            p.log_event(self._gcs_failsafe)
            return
        if self._gcs_lost_at_ns is not None:
            gone_s = (now_ns - self._gcs_lost_at_ns) / 1e9
            done = "surfaced" if p.params.gcs_loss_action == "surface" else "continued"
            self._gcs_failsafe = f"GCS link was lost {gone_s:.1f} s: {done}"
            self._gcs_lost_at_ns = None
            p.log_event(self._gcs_failsafe)

    def _clear_gcs_failsafe(self) -> None:
        self._gcs_failsafe = None
        self._gcs_lost_at_ns = None


def _horizontal_speed(item: MissionItem) -> bool:
    """A DO_CHANGE_SPEED item with a speed (param2 > 0) through water (0) or over ground (1), not climb/descent."""
    kind = item.param1
    return item.param2 > 0 and (not math.isfinite(kind) or int(kind) in (0, 1))
