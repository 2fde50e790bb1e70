"""The navigation stack the autopilot's process loop drives: estimate → guidance → control → thrust.

``Navigator(params, estimator)``: the estimator is an injected object (``EkfEstimator`` or
``RawEstimator``, the paper's with/without EKF), never chosen by name here. The loop calls
``on_measurement(m)`` for every decoded measurement and ``command(t_ns, mode)`` at its control
rate; the answer is six thrust demands in newtons (HL, HR, VFL, VFR, VBL, VBR) and a flat dict
of setpoints, errors and outputs for the flight log. Modes are ``modes.Mode`` (the mode
machine's own enum); MANUAL and DISARMED are the process loop's business and get zero here.
``update``/``inputs``/``thrust_demand_n`` serve the process loop's ``Navigator`` protocol.

Modes served:
- DEPTH_HOLD: verticals hold the depth at engagement (or ``set_depth_target``): PI on depth
  plus the net-buoyancy feed-forward; the heading at engagement is held by the yaw P
  controller, no surge (the loop may add the pilot's input).
- POSITION_HOLD: hold the position at engagement (or ``set_target``), depth as DEPTH_HOLD.
- AUTO: follow the mission (``set_mission``) or a reference (``set_reference``: ellipse, point),
  holding at its last point; depth from the waypoint, else the depth at engagement.
- SURFACE: horizontals zero, verticals at ``surface_vertical_thrust_n`` (up, or off at 0).
Depth is controlled while the estimator has a fresh depth; a 2-D run without one leaves the
verticals at zero. A mode whose inputs are missing refuses to engage (``can_engage``), and
if they go missing while engaged ``command`` returns zero thrust and says why in the snapshot.
"""

from __future__ import annotations

import math

from cuv_hil.autopilot import allocation
from cuv_hil.autopilot.control import PidResult, PidState, pid_step, speed_cap_bounds_n
from cuv_hil.autopilot.estimate import Estimator, Health, NavEstimate
from cuv_hil.autopilot.guidance import LineOfSight, PointTarget, Reference, Target, Waypoint, WaypointMission
from cuv_hil.autopilot.measurements import Measurement
from cuv_hil.autopilot.modes import Mode, ModeInputs
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.geo import wrap_pi

ZERO: allocation.Thrusts = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class Navigator:
    def __init__(self, params: NavigationParams, estimator: Estimator) -> None:
        self.params = params
        self.estimator = estimator
        self._los = LineOfSight(params.guidance)
        self._mode: Mode | None = None
        self._last_t_ns: int | None = None
        self._surge = PidState()
        self._yaw = PidState()
        self._depth = PidState()
        self._hold_reference: Reference | None = None  # set_target; else captured on engaging POSITION_HOLD
        self._auto_reference: Reference | None = None
        self._depth_target_m: float | None = None  # set_depth_target; else captured on engaging
        self._engaged_depth_m: float | None = None
        self._engaged_hold: Reference | None = None
        self._engaged_heading_rad: float | None = None
        self._speed_cmd: tuple[Mode, float, bool] | None = None  # (mode given in, m/s, from the GCS): the speed limit
        self._speed_index: int | None = None  # the mission waypoint whose speed was applied; None: none yet
        self.last_snapshot: dict = {}
        self._depth_fresh = False  # this step's depth health, set by command()
        self._serve = {
            Mode.DEPTH_HOLD: self._depth_hold,
            Mode.POSITION_HOLD: self._position_hold,
            Mode.AUTO: self._auto,
            Mode.SURFACE: self._surface,
        }

    # ---- inputs

    def on_measurement(self, m: Measurement) -> None:
        self.estimator.on_measurement(m)

    def set_target(self, north_m: float, east_m: float, depth_m: float | None = None) -> None:
        """The point POSITION_HOLD holds (instead of where the vehicle is when it engages).

        Raises ``ValueError`` for a non-finite coordinate (the caller counts and drops it).
        """
        _check_finite(north_m, east_m, depth_m)
        self._hold_reference = PointTarget(north_m, east_m, depth_m)
        self._engaged_hold = self._hold_reference

    def set_depth_target(self, depth_m: float | None) -> None:
        _check_finite(depth_m)
        self._depth_target_m = depth_m
        self._engaged_depth_m = depth_m

    def set_mission(self, waypoints: tuple[Waypoint, ...]) -> None:
        """AUTO's waypoints (reached inside the acceptance radius, hold at the last); none clears it.

        Raises ``ValueError`` for a non-finite coordinate; the old mission then stays.
        """
        for wp in waypoints:
            _check_finite(wp.north_m, wp.east_m, wp.depth_m)
        if not waypoints:
            self._auto_reference = None
            return
        self.set_reference(WaypointMission(waypoints, self.params.guidance.acceptance_radius_m))

    def set_reference(self, reference: Reference) -> None:
        self._auto_reference = reference
        self._speed_index = None
        self._los.reset()

    def set_speed_limit(self, speed_mps: float | None, mode: Mode) -> None:
        """DO_CHANGE_SPEED: |u| capped at ``speed_mps`` in POSITION_HOLD and AUTO; None: back to the default.

        ``mode`` is the mode it is given in: it lasts until overridden or the mode changes (the
        MAVLink command's rule), then ``guidance.speed_limit_mps`` applies again (0: no limit).
        Raises ``ValueError`` unless a finite speed > 0 (the caller refuses it).
        """
        if speed_mps is not None and not (math.isfinite(speed_mps) and speed_mps > 0.0):
            raise ValueError(f"speed {speed_mps!r}: must be a finite number > 0 m/s")
        self._speed_cmd = None if speed_mps is None else (mode, speed_mps, True)

    def speed_limit_mps(self, mode: Mode) -> float | None:
        """The |u| cap in force in ``mode`` (None: none)."""
        cmd = self._speed_cmd
        if cmd is not None and cmd[0] is mode:
            return cmd[1]
        return self.params.guidance.speed_limit_mps or None

    @property
    def mission(self) -> Reference | None:
        return self._auto_reference

    def retune(self, params: NavigationParams) -> None:
        """New gains, limits and guidance radii from the next command on (a GCS's PARAM_SET).

        The controllers' states are kept; a mission already set keeps its acceptance radius.
        The estimator is retuned by its owner (it is injected, so is its noise model).
        """
        self.params = params
        self._los = LineOfSight(params.guidance)

    # ---- engagement

    def can_engage(self, mode: Mode, now_ns: int | None = None) -> tuple[bool, str]:
        """Whether ``mode`` has what it steers by, and if not, why (one line)."""
        reason = self._refusal(mode, self.estimator.health(now_ns))
        return (reason is None), (reason or "ok")

    def _refusal(self, mode: Mode, health: Health) -> str | None:
        if mode not in self._serve:
            return f"{mode.name} is not served by the navigation stack"
        if mode is Mode.SURFACE:
            return None
        if self.estimator.estimate() is None:
            return "no estimate yet"
        if not health.healthy:
            return f"estimator unhealthy: {health.reason}"
        if mode is Mode.DEPTH_HOLD and not health.depth_ok:
            return f"depth: {health.depth_reason}"
        if mode is Mode.AUTO and self._auto_reference is None:
            return "no mission or reference set"
        return None

    def _engage(self, mode: Mode, est: NavEstimate | None) -> None:
        self._mode = mode
        self._surge, self._yaw, self._depth = PidState(), PidState(), PidState()
        self._speed_index = None  # AUTO (re)starts with the speed its mission has in force
        if self._speed_cmd is not None and self._speed_cmd[0] is not mode:
            self._speed_cmd = None  # a commanded speed lasts until the mode changes
        self._los.reset()
        self._last_t_ns = None
        depth_now = est.depth_m if est is not None else None
        self._engaged_depth_m = self._depth_target_m if self._depth_target_m is not None else depth_now
        self._engaged_heading_rad = est.heading_rad if est is not None else None
        if self._hold_reference is not None:
            self._engaged_hold = self._hold_reference
        else:
            self._engaged_hold = PointTarget(est.north_m, est.east_m) if est is not None else None

    # ---- output

    def command(self, t_ns: int, mode: Mode) -> tuple[allocation.Thrusts, dict]:
        """Thrust demands (N) for ``mode`` at ``t_ns``, and a snapshot for the log."""
        est = self.estimator.estimate()
        if mode is not self._mode:
            self._engage(mode, est)
        dt_s = 0.0 if self._last_t_ns is None else max(0.0, (t_ns - self._last_t_ns) * 1e-9)
        self._last_t_ns = t_ns
        snap: dict = {"t_ns": t_ns, "mode": mode.name}
        health = self.estimator.health(t_ns)
        self._depth_fresh = health.depth_ok
        reason = self._refusal(mode, health)
        if reason is not None:
            snap["inhibited"] = reason
            snap.update(_thrust_fields(ZERO))
            return ZERO, snap
        thrust = self._serve[mode](t_ns, dt_s, est, snap)
        if not all(math.isfinite(f) for f in thrust):  # never hand NaN to the thrusters
            snap["inhibited"] = "non-finite thrust demand"
            thrust = ZERO
        snap.update(_thrust_fields(thrust))
        return thrust, snap

    # ---- the process loop's Navigator protocol (cuv_hil.autopilot.process)

    def update(self, measurement: Measurement) -> None:
        self.on_measurement(measurement)

    def inputs(self, t_ns: int) -> ModeInputs:
        """What the mode machine may steer by: heading and position need a healthy estimate."""
        health = self.estimator.health(t_ns)
        steerable = self.estimator.estimate() is not None and health.healthy
        return ModeInputs(heading=steerable, depth=health.depth_ok, position=steerable,
                          mission=self._auto_reference is not None)

    def thrust_demand_n(self, mode: Mode, t_ns: int) -> allocation.Thrusts:
        """``command``'s thrusts; its snapshot is kept in ``last_snapshot`` for the loop to log."""
        thrust, self.last_snapshot = self.command(t_ns, mode)
        return thrust

    # ---- the modes

    def _surface(self, t_ns: int, dt_s: float, est: NavEstimate | None, snap: dict) -> allocation.Thrusts:
        v = self.params.control.surface_vertical_thrust_n
        return (0.0, 0.0, v, v, v, v)

    def _depth_hold(self, t_ns: int, dt_s: float, est: NavEstimate | None, snap: dict) -> allocation.Thrusts:
        assert est is not None and self._engaged_heading_rad is not None  # can_engage checked
        yaw_error = wrap_pi(self._engaged_heading_rad - est.heading_rad)
        yaw = self._yaw_step(yaw_error, dt_s, est)
        hl, hr = allocation.allocate_horizontal(0.0, yaw.output, self.params.allocation)
        snap.update({"heading_demand_rad": self._engaged_heading_rad, "heading_error_rad": yaw_error,
                     "yaw_moment_nm": yaw.output})
        return (hl, hr, *self._verticals(dt_s, est, None, snap))

    def _position_hold(self, t_ns: int, dt_s: float, est: NavEstimate | None, snap: dict) -> allocation.Thrusts:
        assert est is not None and self._engaged_hold is not None  # can_engage checked both
        return self._track(t_ns, dt_s, est, self._engaged_hold, snap)

    def _auto(self, t_ns: int, dt_s: float, est: NavEstimate | None, snap: dict) -> allocation.Thrusts:
        assert est is not None and self._auto_reference is not None
        return self._track(t_ns, dt_s, est, self._auto_reference, snap)

    def _mission_speed(self, ref: Reference, index: int) -> None:
        """A mission's DO_CHANGE_SPEED takes effect at its waypoint: on arriving there, or starting AUTO there.

        Starting, a speed the GCS already commanded in AUTO is kept (it came after the item);
        arriving, the waypoint's own speed overrides whatever was in force (it is the newer).
        """
        if index == self._speed_index or not isinstance(ref, WaypointMission):
            return
        starting = self._speed_index is None
        self._speed_index = index
        if starting:
            cmd = self._speed_cmd
            speed = None if cmd is not None and cmd[0] is Mode.AUTO and cmd[2] else ref.speed_in_effect_mps(index)
        else:
            speed = ref.waypoints[index].speed_mps
        if speed is not None:
            self._speed_cmd = (Mode.AUTO, speed, False)

    def _track(self, t_ns: int, dt_s: float, est: NavEstimate, ref: Reference, snap: dict) -> allocation.Thrusts:
        alloc = self.params.allocation
        target: Target = ref.target(t_ns * 1e-9, est.north_m, est.east_m)
        if self._mode is Mode.AUTO:
            self._mission_speed(ref, target.index)
        g = self._los.step(est.north_m, est.east_m, est.heading_rad, target)
        yaw_error = wrap_pi(g.heading_demand_rad - est.heading_rad)
        yaw = self._yaw_step(yaw_error, dt_s, est)
        headroom = allocation.surge_headroom_n(yaw.output, alloc)
        limit = self.speed_limit_mps(self._mode)
        if limit is None:
            surge = pid_step(self.params.control.surge, self._surge, g.along_track_error_m, dt_s,
                             lo=-headroom, hi=headroom)
        else:
            surge = self._capped_surge(g.along_track_error_m, dt_s, est.surge_mps, limit, headroom, snap)
        self._surge = surge.state
        hl, hr = allocation.allocate_horizontal(surge.output, yaw.output, alloc)
        verticals = self._verticals(dt_s, est, target.depth_m, snap)
        snap.update({
            "target_north_m": target.north_m, "target_east_m": target.east_m, "target_index": target.index,
            "target_final": target.final, "distance_m": g.distance_m, "along_track_error_m": g.along_track_error_m,
            "heading_demand_rad": g.heading_demand_rad, "heading_error_rad": yaw_error, "holding": g.holding,
            "surge_force_n": surge.output, "surge_saturated": surge.saturated, "surge_integral": surge.state.integral,
            "yaw_moment_nm": yaw.output, "yaw_saturated": yaw.saturated,
            "north_m": est.north_m, "east_m": est.east_m, "heading_rad": est.heading_rad, "surge_mps": est.surge_mps,
            "position_sigma_m": est.position_sigma_m,
        })
        return (hl, hr, *verticals)

    def _capped_surge(self, error_m: float, dt_s: float, surge_mps: float, limit_mps: float, headroom_n: float,
                      snap: dict) -> PidResult:
        """The surge PI inside the speed cap's bounds (so it stops integrating while capped)."""
        cap_lo, cap_hi = speed_cap_bounds_n(self.params.control.speed_limit, limit_mps, surge_mps)
        lo = max(-headroom_n, min(cap_lo, headroom_n))
        hi = min(headroom_n, max(cap_hi, -headroom_n))
        surge = pid_step(self.params.control.surge, self._surge, error_m, dt_s, lo=lo, hi=hi)
        capped = (surge.unclamped > hi and cap_hi < headroom_n) or (surge.unclamped < lo and cap_lo > -headroom_n)
        snap.update({"speed_limit_mps": limit_mps, "speed_capped": capped})
        return surge

    def _yaw_step(self, yaw_error: float, dt_s: float, est: NavEstimate) -> PidResult:
        limit = allocation.max_yaw_nm(self.params.allocation)
        yaw = pid_step(self.params.control.yaw, self._yaw, yaw_error, dt_s, rate=est.yaw_rate_rads, lo=-limit, hi=limit)
        self._yaw = yaw.state
        return yaw

    def _verticals(
        self, dt_s: float, est: NavEstimate | None, depth_target_m: float | None, snap: dict
    ) -> tuple[float, float, float, float]:
        target = depth_target_m if depth_target_m is not None else self._engaged_depth_m
        if est is None or est.depth_m is None or target is None or not self._depth_fresh:
            snap["depth_control"] = "off: no (fresh) depth estimate"
            return (0.0, 0.0, 0.0, 0.0)
        ctl, alloc = self.params.control, self.params.allocation
        full = 4.0 * allocation.max_thrust_n(alloc.fit)
        ff = ctl.net_buoyancy_n  # positive buoyancy pushes up: the verticals push down (+z) to cancel it
        error = target - est.depth_m
        depth = pid_step(ctl.depth, self._depth, error, dt_s, rate=est.depth_rate_mps or 0.0,
                         lo=-full - ff, hi=full - ff)
        self._depth = depth.state
        heave = ff + depth.output
        snap.update({"depth_target_m": target, "depth_m": est.depth_m, "depth_error_m": error, "heave_force_n": heave,
                     "depth_saturated": depth.saturated, "depth_integral": depth.state.integral})
        return allocation.allocate_vertical(heave, alloc)


def _check_finite(*values: float | None) -> None:
    for v in values:
        if v is not None and not math.isfinite(v):
            raise ValueError(f"navigation target {v!r}: must be a finite number")


def _thrust_fields(thrust: allocation.Thrusts) -> dict:
    return {f"thrust_{name}_n": value for name, value in zip(("hl", "hr", "vfl", "vfr", "vbl", "vbr"), thrust)}

