"""The navigation stack the autopilot's process loop drives: estimate → guidance → control → thrust.

``Navigator(params, estimator)``: the estimator is an injected object (``EkfEstimator`` or
``RawEstimator``, the paper's with/without EKF), never chosen by name here. The loop calls
``on_measurement(m)`` for every decoded measurement and ``command(t_ns, mode)`` at its control
rate; the answer is six thrust demands in newtons (HL, HR, VFL, VFR, VBL, VBR) and a flat dict
of setpoints, errors and outputs for the flight log. Modes are ``modes.Mode`` (the mode
machine's own enum); MANUAL and DISARMED are the process loop's business and get zero here.
``update``/``inputs``/``thrust_demand_n`` serve the process loop's ``Navigator`` protocol; a HIL_SENSOR
tick's measurements come at once through ``update_sample`` (``measurements.SensorSample``).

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

Speed: ``command`` runs at 250 Hz inside the loop's tick, so the step is plain float arithmetic
on constants computed once per tuning (``_Tuning``: PID gains as tuples, C⁻¹'s numbers, the
vertical limits); the controllers' states are floats, and the snapshot is kept as the values
it is made of and built into its dict only when asked for (``last_snapshot``: the flight log
asks every step, a run without a log never does).
"""

from __future__ import annotations

import math

from cuv_hil.autopilot import allocation
from cuv_hil.autopilot.allocation import allocate_horizontal_c, horizontal_constants
from cuv_hil.autopilot.control import PidConstants, pid_constants, pid_update, speed_cap_bounds_n
from cuv_hil.autopilot.estimate import Estimator, Health, NavEstimate
from cuv_hil.autopilot.guidance import LineOfSight, PointTarget, Reference, Target, Waypoint, WaypointMission
from cuv_hil.autopilot.measurements import Measurement, SensorSample, sample_measurements
from cuv_hil.autopilot.modes import Mode, ModeInputs
from cuv_hil.autopilot.params import NavigationParams

ZERO: allocation.Thrusts = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_PI, _TAU, _remainder = math.pi, math.tau, math.remainder
_DEPTH_OFF = "off: no (fresh) depth estimate"
_NON_FINITE = "non-finite thrust demand"
_THRUST_KEYS = ("thrust_hl_n", "thrust_hr_n", "thrust_vfl_n", "thrust_vfr_n", "thrust_vbl_n", "thrust_vbr_n")
_HEADING_KEYS = ("heading_demand_rad", "heading_error_rad", "yaw_moment_nm")
_DEPTH_KEYS = ("depth_target_m", "depth_m", "depth_error_m", "heave_force_n", "depth_saturated", "depth_integral")
# Mode members as module constants: ``Mode.AUTO`` is a class-attribute lookup through the enum's
# metaclass and a Mode-keyed dict lookup hashes in Python, each a good part of a microsecond.
_AUTO, _POSITION_HOLD, _DEPTH_HOLD, _SURFACE = Mode.AUTO, Mode.POSITION_HOLD, Mode.DEPTH_HOLD, Mode.SURFACE
# the snapshot's parts, in its key order: (t_ns, mode, speed, heading, depth, track, inhibited, thrust)
_T, _MODE, _SPEED, _HEADING, _DEPTH, _TRACK, _INHIBITED, _THRUST = range(8)


def _wrap_pi(angle_rad: float) -> float:
    """``cuv_hil.geo.wrap_pi``, here to save a module lookup per call (same operations, same floats)."""
    wrapped = _remainder(angle_rad, _TAU)
    return _PI if wrapped == -_PI else wrapped


class _Tuning:
    """What a step needs from the params, as plain floats: computed at construction and on ``retune``."""

    __slots__ = ("surge", "yaw", "depth", "horizontal", "max_yaw_nm", "vertical_limit_n", "heave_ff_n",
                 "heave_lo_n", "heave_hi_n", "surface_n", "speed_default_mps")

    def __init__(self, params: NavigationParams) -> None:
        ctl, alloc = params.control, params.allocation
        self.surge: PidConstants = pid_constants(ctl.surge)
        self.yaw: PidConstants = pid_constants(ctl.yaw)
        self.depth: PidConstants = pid_constants(ctl.depth)
        self.horizontal = horizontal_constants(alloc)
        self.max_yaw_nm = allocation.max_yaw_nm(alloc)
        limit = allocation.max_thrust_n(alloc.fit)
        full = 4.0 * limit
        self.vertical_limit_n = limit
        self.heave_ff_n = ctl.net_buoyancy_n  # positive buoyancy pushes up: the verticals push down (+z) to cancel it
        self.heave_lo_n, self.heave_hi_n = -full - ctl.net_buoyancy_n, full - ctl.net_buoyancy_n
        self.surface_n = ctl.surface_vertical_thrust_n
        self.speed_default_mps = params.guidance.speed_limit_mps or None


class Navigator:
    def __init__(self, params: NavigationParams, estimator: Estimator) -> None:
        self.params = params
        self.estimator = estimator
        # the process loop's ``update`` goes straight to the estimator (a call less per measurement, 750 a second)
        self.update = self.on_measurement = estimator.on_measurement
        # and its HIL_SENSOR tick's sample too, where the estimator takes one whole (else measurement by measurement)
        self.update_sample = getattr(estimator, "on_sensor_sample", None) or self._sample_by_parts
        self._tuning = _Tuning(params)
        self._los = LineOfSight(params.guidance)
        self._mode: Mode | None = None
        self._last_t_ns: int | None = None
        self._surge_i = self._yaw_i = self._depth_i = 0.0  # the PI integrals
        self._hold_reference: Reference | None = None  # set_target; else captured on engaging POSITION_HOLD
        self._auto_reference: Reference | None = None
        self._depth_target_m: float | None = None  # set_depth_target; else captured on engaging
        self._engaged_depth_m: float | None = None
        self._engaged_hold: Reference | None = None
        self._engaged_heading_rad: float | None = None
        self._speed_cmd: tuple[Mode, float, bool] | None = None  # (mode given in, m/s, from the GCS): the speed limit
        self._speed_index: int | None = None  # the mission waypoint whose speed was applied; None: none yet
        self._parts: list | None = None  # the last step's snapshot, unbuilt
        self._snapshot: dict | None = None  # ... and built, once asked for
        self._depth_fresh = False  # this step's depth health, set by command()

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
        return self._tuning.speed_default_mps

    @property
    def mission(self) -> Reference | None:
        return self._auto_reference

    def retune(self, params: NavigationParams) -> None:
        """New gains, limits and guidance radii from the next command on (a GCS's PARAM_SET).

        The controllers' states are kept; a mission already set keeps its acceptance radius.
        The estimator is retuned by its owner (it is injected, so is its noise model).
        """
        self.params = params
        self._tuning = _Tuning(params)
        self._los = LineOfSight(params.guidance)

    # ---- engagement

    def can_engage(self, mode: Mode, now_ns: int | None = None) -> tuple[bool, str]:
        """Whether ``mode`` has what it steers by, and if not, why (one line)."""
        reason = self._refusal(mode, self.estimator.health(now_ns), self.estimator.estimate())
        return (reason is None), (reason or "ok")

    def _refusal(self, mode: Mode, health: Health, est: NavEstimate | None) -> str | None:
        if mode is _SURFACE:
            return None
        if mode is not _AUTO and mode is not _POSITION_HOLD and mode is not _DEPTH_HOLD:
            return f"{mode.name} is not served by the navigation stack"
        if est is None:
            return "no estimate yet"
        if not health.healthy:
            return f"estimator unhealthy: {health.reason}"
        if mode is _DEPTH_HOLD and not health.depth_ok:
            return f"depth: {health.depth_reason}"
        if mode is _AUTO and self._auto_reference is None:
            return "no mission or reference set"
        return None

    def _engage(self, mode: Mode, est: NavEstimate | None) -> None:
        self._mode = mode
        self._surge_i = self._yaw_i = self._depth_i = 0.0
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
        thrust = self._step(t_ns, mode)
        return thrust, self.last_snapshot

    @property
    def last_snapshot(self) -> dict:
        """The last step's setpoints, errors and outputs as a flat dict (built on first asking)."""
        if self._snapshot is None:
            self._snapshot = _snapshot(self._parts) if self._parts is not None else {}
        return self._snapshot

    def _step(self, t_ns: int, mode: Mode) -> allocation.Thrusts:
        return self.thrust_demand_n(mode, t_ns)

    def thrust_demand_n(self, mode: Mode, t_ns: int) -> allocation.Thrusts:
        """``command``'s thrusts (the process loop's call); its snapshot is kept (unbuilt) for ``last_snapshot``."""
        estimator = self.estimator
        est = estimator.estimate()
        if mode is not self._mode:
            self._engage(mode, est)
        last = self._last_t_ns
        dt_s = 0.0
        if last is not None:
            dt_s = (t_ns - last) * 1e-9
            if not dt_s > 0.0:  # max(0.0, dt)
                dt_s = 0.0
        self._last_t_ns = t_ns
        parts = [t_ns, mode, None, None, None, None, None, ZERO]
        self._parts, self._snapshot = parts, None
        health = estimator.health(t_ns)
        self._depth_fresh = health.depth_ok
        if mode is _AUTO and est is not None and health.healthy and self._auto_reference is not None:
            reason = None  # _refusal's verdict for AUTO with all it needs, without the call
        else:
            reason = self._refusal(mode, health, est)
        if reason is not None:
            parts[_INHIBITED] = reason
            return ZERO
        if mode is _AUTO:
            thrust = self._track(t_ns, dt_s, est, self._auto_reference, parts)
        elif mode is _POSITION_HOLD:
            if self._engaged_hold is None:  # engaged before the first estimate: hold where it now is
                self._engaged_hold = PointTarget(est.north_m, est.east_m)
            thrust = self._track(t_ns, dt_s, est, self._engaged_hold, parts)
        elif mode is _DEPTH_HOLD:
            thrust = self._depth_hold(dt_s, est, parts)
        else:  # SURFACE (_refusal let only the served modes through)
            v = self._tuning.surface_n
            thrust = (0.0, 0.0, v, v, v, v)
        a, b, c, d, e, f = thrust
        if (a - a) + (b - b) + (c - c) + (d - d) + (e - e) + (f - f) != 0.0:  # never hand NaN or inf to the thrusters
            parts[_INHIBITED] = _NON_FINITE
            return ZERO
        parts[_THRUST] = thrust
        return thrust

    # ---- the process loop's Navigator protocol (cuv_hil.autopilot.process)

    def update(self, measurement: Measurement) -> None:
        self.estimator.on_measurement(measurement)

    def update_sample(self, sample: SensorSample) -> int:
        """A HIL_SENSOR's measurements (``measurements.SensorSample``) folded in; returns how many it held."""
        return self._sample_by_parts(sample)

    def _sample_by_parts(self, sample: SensorSample) -> int:
        measurements = sample_measurements(sample)
        for m in measurements:
            self.estimator.on_measurement(m)
        return len(measurements)

    def inputs(self, t_ns: int) -> ModeInputs:
        """What the mode machine may steer by: heading and position need a healthy estimate."""
        health = self.estimator.health(t_ns)
        steerable = self.estimator.estimate() is not None and health.healthy
        return ModeInputs(heading=steerable, depth=health.depth_ok, position=steerable,
                          mission=self._auto_reference is not None)

    # ---- the modes

    def _depth_hold(self, dt_s: float, est: NavEstimate | None, parts: list) -> allocation.Thrusts:
        if self._engaged_heading_rad is None:  # engaged before the first estimate: hold the heading it now has
            self._engaged_heading_rad = est.heading_rad
        tuning = self._tuning
        yaw_error = _wrap_pi(self._engaged_heading_rad - est.heading_rad)
        limit = tuning.max_yaw_nm
        yaw, _, _, self._yaw_i = pid_update(tuning.yaw, self._yaw_i, yaw_error, dt_s, est.yaw_rate_rads, -limit, limit)
        hl, hr = allocate_horizontal_c(tuning.horizontal, 0.0, yaw)
        parts[_HEADING] = (self._engaged_heading_rad, yaw_error, yaw)
        return (hl, hr, *self._verticals(dt_s, est, None, parts))

    def _mission_speed(self, ref: Reference, index: int) -> None:
        """A mission's DO_CHANGE_SPEED takes effect at its waypoint: on arriving there, or starting AUTO there.

        Starting, a speed the GCS already commanded in AUTO is kept (it came after the item);
        arriving, the waypoint's own speed overrides whatever was in force (it is the newer).
        """
        starting = self._speed_index is None
        self._speed_index = index  # (for any reference: the next steps skip the call)
        if not isinstance(ref, WaypointMission):
            return
        if starting:
            cmd = self._speed_cmd
            speed = None if cmd is not None and cmd[0] is _AUTO and cmd[2] else ref.speed_in_effect_mps(index)
        else:
            speed = ref.waypoints[index].speed_mps
        if speed is not None:
            self._speed_cmd = (_AUTO, speed, False)

    def _track(self, t_ns: int, dt_s: float, est: NavEstimate, ref: Reference, parts: list) -> allocation.Thrusts:
        tuning = self._tuning
        mode = self._mode
        north, east, heading = est.north_m, est.east_m, est.heading_rad
        target: Target = ref.target(t_ns * 1e-9, north, east)
        if mode is _AUTO and target[4] != self._speed_index:  # a new waypoint, or (re)starting
            self._mission_speed(ref, target[4])
        demand, distance, along, holding = self._los.step_values(north, east, heading, target)
        yaw_error = _remainder(demand - heading, _TAU)  # _wrap_pi, written out (as the allocation below)
        if yaw_error == -_PI:
            yaw_error = _PI
        limit = tuning.max_yaw_nm
        yaw, _, yaw_sat, self._yaw_i = pid_update(tuning.yaw, self._yaw_i, yaw_error, dt_s, est.yaw_rate_rads,
                                                  -limit, limit)
        ll, lr, span, thrust_limit, share, _ = tuning.horizontal
        headroom = (thrust_limit - abs(yaw) / span) / share  # allocation.surge_headroom_c
        headroom = headroom if headroom > 0.0 else 0.0
        cmd = self._speed_cmd
        speed_limit = cmd[1] if cmd is not None and cmd[0] is mode else tuning.speed_default_mps
        if speed_limit is None:
            surge, _, surge_sat, self._surge_i = pid_update(tuning.surge, self._surge_i, along, dt_s, 0.0,
                                                            -headroom, headroom)
        else:
            surge, surge_sat = self._capped_surge(along, dt_s, est.surge_mps, speed_limit, headroom, parts)
        hl = (lr * surge + yaw) / span  # allocation.allocate_horizontal_c
        hr = (ll * surge - yaw) / span
        hl = -thrust_limit if hl < -thrust_limit else thrust_limit if hl > thrust_limit else hl
        hr = -thrust_limit if hr < -thrust_limit else thrust_limit if hr > thrust_limit else hr
        verticals = self._verticals(dt_s, est, target[2], parts)
        parts[_TRACK] = (target, distance, along, demand, yaw_error, holding, surge, surge_sat, self._surge_i,
                         yaw, yaw_sat, est)
        return (hl, hr, *verticals)

    def _capped_surge(self, error_m: float, dt_s: float, surge_mps: float, limit_mps: float, headroom_n: float,
                      parts: list) -> tuple[float, bool]:
        """The surge PI inside the speed cap's bounds (so it stops integrating while capped)."""
        cap_lo, cap_hi = speed_cap_bounds_n(self.params.control.speed_limit, limit_mps, surge_mps)
        lo = max(-headroom_n, min(cap_lo, headroom_n))
        hi = min(headroom_n, max(cap_hi, -headroom_n))
        out, raw, saturated, self._surge_i = pid_update(self._tuning.surge, self._surge_i, error_m, dt_s, 0.0, lo, hi)
        capped = (raw > hi and cap_hi < headroom_n) or (raw < lo and cap_lo > -headroom_n)
        parts[_SPEED] = (limit_mps, capped)
        return out, saturated

    def _verticals(
        self, dt_s: float, est: NavEstimate | None, depth_target_m: float | None, parts: list
    ) -> tuple[float, float, float, float]:
        target = depth_target_m if depth_target_m is not None else self._engaged_depth_m
        if est is None or est.depth_m is None or target is None or not self._depth_fresh:
            parts[_DEPTH] = _DEPTH_OFF
            return (0.0, 0.0, 0.0, 0.0)
        tuning = self._tuning
        error = target - est.depth_m
        out, _, saturated, self._depth_i = pid_update(tuning.depth, self._depth_i, error, dt_s,
                                                      est.depth_rate_mps or 0.0, tuning.heave_lo_n, tuning.heave_hi_n)
        heave = tuning.heave_ff_n + out
        parts[_DEPTH] = (target, est.depth_m, error, heave, saturated, self._depth_i)
        limit = tuning.vertical_limit_n
        each = heave / 4.0
        each = -limit if each < -limit else limit if each > limit else each  # allocation.allocate_vertical
        return each, each, each, each


def _snapshot(parts: list) -> dict:
    """A step's parts as the flight log's flat dict (keys in the order the step produced them)."""
    t_ns, mode, speed, heading, depth, track, inhibited, thrust = parts
    snap: dict = {"t_ns": t_ns, "mode": mode.name}
    if speed is not None:
        snap["speed_limit_mps"], snap["speed_capped"] = speed
    if heading is not None:
        snap.update(zip(_HEADING_KEYS, heading))
    if depth is _DEPTH_OFF:
        snap["depth_control"] = depth
    elif depth is not None:
        snap.update(zip(_DEPTH_KEYS, depth))
    if track is not None:
        target, distance, along, demand, yaw_error, holding, surge, surge_sat, surge_i, yaw, yaw_sat, est = track
        snap.update({
            "target_north_m": target.north_m, "target_east_m": target.east_m, "target_index": target.index,
            "target_final": target.final, "distance_m": distance, "along_track_error_m": along,
            "heading_demand_rad": demand, "heading_error_rad": yaw_error, "holding": holding,
            "surge_force_n": surge, "surge_saturated": surge_sat, "surge_integral": surge_i,
            "yaw_moment_nm": yaw, "yaw_saturated": yaw_sat,
            "north_m": est.north_m, "east_m": est.east_m, "heading_rad": est.heading_rad, "surge_mps": est.surge_mps,
            "position_sigma_m": est.position_sigma_m,
        })
    if inhibited is not None:
        snap["inhibited"] = inhibited
    snap.update(zip(_THRUST_KEYS, thrust))
    return snap


def _check_finite(*values: float | None) -> None:
    for v in values:
        if v is not None and not math.isfinite(v):
            raise ValueError(f"navigation target {v!r}: must be a finite number")
