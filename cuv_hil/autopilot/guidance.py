"""Guidance of §4.3: where to go (references) and which way to point (line of sight).

- References give a target point at a time: ``PointTarget`` (Fig. 6/7: (0, 0) → (−30, −30)),
  ``WaypointMission`` (AUTO: waypoints in turn, each reached inside its own acceptance radius
  or the mission's, held for its hold time, holding at the last), ``EllipseTrajectory`` (Fig. 5: an ellipse followed ``laps`` times,
  the vehicle starting at its centre, then holding at the trajectory's end point).
- ``LineOfSight``: ψ_d = atan2(y_t − y_c, x_t − x_c) (x north, y east; PAPER_NOTES erratum 5),
  and the position error the surge PI acts on: the distance to the target projected on the
  vehicle's heading, d·cos(ψ_d − ψ), signed, so a target behind is a negative error (the
  vehicle backs up rather than circling) and a target abeam is zero (it turns first).
  At the FINAL point of a reference, inside ``hold_radius_m`` the heading demand is frozen
  (line of sight from noisy positions a few centimetres from the target would spin the
  vehicle); it is re-aimed once the vehicle drifts beyond ``hold_release_radius_m``.
- ``paper_fig3_acceleration_profile``: the paper's Fig. 3 is not in the text; ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from cuv_hil.autopilot.params import EllipseParams, GuidanceParams
from cuv_hil.geo import wrap_pi

# Fig. 3 ("accelerates for a few seconds, then cruises"): u̇(t) = a₀·e^(−t/τ), so u(t) =
# a₀τ(1 − e^(−t/τ)) → 0.5 m/s, 99 % after 4.6 s. a₀ = 0.5 m/s² matches x̂₀'s u̇ = 0.5 (§3)
# and the 0.566 m/s² full thrust gives from rest (85.1 N / 150.3 kg, Table 2).
FIG3_PEAK_ACCEL_MPS2 = 0.5
FIG3_TIME_CONSTANT_S = 1.0


def paper_fig3_acceleration_profile(t_s: float) -> float:
    """Surge acceleration (m/s²) of the Fig. 3 run at ``t_s`` ≥ 0."""
    return FIG3_PEAK_ACCEL_MPS2 * math.exp(-t_s / FIG3_TIME_CONSTANT_S)


def paper_fig3_kinematics(t_s: float) -> tuple[float, float, float]:
    """(acceleration m/s², speed m/s, distance m) of the Fig. 3 run at ``t_s``, in closed form."""
    tau, a0 = FIG3_TIME_CONSTANT_S, FIG3_PEAK_ACCEL_MPS2
    decay = math.exp(-t_s / tau)
    return a0 * decay, a0 * tau * (1.0 - decay), a0 * tau * (t_s - tau * (1.0 - decay))


# --------------------------------------------------------------------------- references


class Target(NamedTuple):  # a tuple: built every control step, so it must be cheap
    north_m: float
    east_m: float
    depth_m: float | None  # None: keep the depth the vehicle has (or no depth control in 2-D)
    final: bool  # the last point of its reference: hold here
    index: int = 0  # which waypoint (for MISSION_CURRENT)


_new_tuple = tuple.__new__  # a Target from its five fields without NamedTuple's Python-level __new__ (one per step)
_cos, _sin, _atan2, _hypot, _PI, _TAU = math.cos, math.sin, math.atan2, math.hypot, math.pi, math.tau


class Reference(Protocol):
    def target(self, t_s: float, north_m: float, east_m: float) -> Target:
        """The point to steer for at ``t_s`` seconds, given where the vehicle thinks it is."""


@dataclass(frozen=True, slots=True)
class PointTarget:
    north_m: float
    east_m: float
    depth_m: float | None = None
    _target: Target | None = field(default=None, init=False, repr=False, compare=False)  # the one answer, made once

    def __post_init__(self) -> None:
        object.__setattr__(self, "_target", Target(self.north_m, self.east_m, self.depth_m, final=True))

    def target(self, t_s: float, north_m: float, east_m: float) -> Target:
        return self._target


@dataclass(frozen=True, slots=True)
class Waypoint:
    north_m: float
    east_m: float
    depth_m: float | None = None
    hold_s: float = 0.0  # once reached, hold here this long before going on (NAV_WAYPOINT param1)
    accept_radius_m: float | None = None  # reached inside this; None: the mission's default (param2 = 0)
    speed_mps: float | None = None  # speed limit from here on (a DO_CHANGE_SPEED item before it); None: unchanged


class WaypointMission:
    """Waypoints in turn; each reached inside its own radius (else the mission's), held ``hold_s``; hold at the last.

    ``reached`` grows when the vehicle comes inside a waypoint's radius (MISSION_ITEM_REACHED
    then, as PX4 and ArduPilot report it: on arrival, before the hold). While a waypoint is
    held its target is ``final`` (the line of sight freezes the heading close to it, as at the
    last point), and the mission goes on once ``hold_s`` has passed since it was reached.
    """

    def __init__(self, waypoints: tuple[Waypoint, ...], acceptance_radius_m: float) -> None:
        if not waypoints:
            raise ValueError("a mission needs at least one waypoint")
        self.waypoints = waypoints
        self.radii_m = tuple(wp.accept_radius_m or acceptance_radius_m for wp in waypoints)
        self.current = 0
        self.reached: list[int] = []  # indices in the order they were reached (increasing)
        self._hold_until_s = 0.0  # the current waypoint, once reached, is held until then
        self._target: Target | None = None  # the last answer, handed out again while it holds

    def target(self, t_s: float, north_m: float, east_m: float) -> Target:
        last = len(self.waypoints) - 1
        reached = self.reached
        i = self.current
        while True:
            if not reached or reached[-1] != i:
                wp = self.waypoints[i]
                if math.hypot(wp.north_m - north_m, wp.east_m - east_m) > self.radii_m[i]:
                    break
                reached.append(i)
                self._hold_until_s = t_s + wp.hold_s
            if i == last or t_s < self._hold_until_s:
                break
            i += 1
        self.current = i
        holding = i == last or (bool(reached) and reached[-1] == i)  # reached and not yet left: hold here
        cached = self._target
        if cached is None or cached[4] != i or cached[3] is not holding:
            wp = self.waypoints[i]
            cached = self._target = Target(wp.north_m, wp.east_m, wp.depth_m, holding, i)
        return cached

    def speed_in_effect_mps(self, index: int) -> float | None:
        """The speed set by the last waypoint up to ``index`` that sets one (None: none does)."""
        for wp in reversed(self.waypoints[: index + 1]):
            if wp.speed_mps is not None:
                return wp.speed_mps
        return None


class EllipseTrajectory:
    """Fig. 5: a point running round an ellipse ``laps`` times from ``start_t_s``, then holding.

    The point starts at the north end of the north semi-axis, straight ahead of a vehicle at
    the centre with zero yaw, and runs clockwise seen from above (north → east).
    """

    def __init__(self, params: EllipseParams, start_t_s: float = 0.0, depth_m: float | None = None) -> None:
        self._p = params
        self._start_t_s = start_t_s
        self._depth_m = depth_m
        # the params as floats: a point is asked for at every control step
        self._period_s = params.period_s
        self._end_s = params.period_s * params.laps  # time after the start when the last lap ends
        self._centre = (params.centre_north_m, params.centre_east_m)
        self._axes = (params.semi_axis_north_m, params.semi_axis_east_m)

    def point(self, t_s: float) -> tuple[float, float]:
        return self._point(t_s - self._start_t_s)

    def _point(self, since_start_s: float) -> tuple[float, float]:
        tau = since_start_s
        tau = 0.0 if 0.0 > tau else tau  # max(tau, 0.0)
        end = self._end_s
        tau = end if end < tau else tau  # min(tau, end)
        angle = _TAU * tau / self._period_s
        (cn, ce), (an, ae) = self._centre, self._axes
        return cn + an * _cos(angle), ce + ae * _sin(angle)

    def target(self, t_s: float, north_m: float, east_m: float) -> Target:
        since_start = t_s - self._start_t_s
        tau = 0.0 if 0.0 > since_start else since_start  # _point, written out (one call less per step)
        end = self._end_s
        tau = end if end < tau else tau
        angle = _TAU * tau / self._period_s
        (cn, ce), (an, ae) = self._centre, self._axes
        return _new_tuple(Target, (cn + an * _cos(angle), ce + ae * _sin(angle), self._depth_m, since_start >= end, 0))


# --------------------------------------------------------------------------- line of sight


def line_of_sight_rad(north_m: float, east_m: float, target_north_m: float, target_east_m: float) -> float:
    """ψ_d = atan2(y_t − y_c, x_t − x_c), in (−π, π]."""
    return wrap_pi(math.atan2(target_east_m - east_m, target_north_m - north_m))


@dataclass(frozen=True, slots=True)
class GuidanceOutput:
    heading_demand_rad: float
    distance_m: float  # to the target
    along_track_error_m: float  # distance projected on the heading: what surge can close
    holding: bool  # heading frozen at the final point


class LineOfSight:
    """Heading demand and surge error from the estimate and the target (holds at a final point)."""

    def __init__(self, params: GuidanceParams) -> None:
        self._p = params
        self._hold_radius_m = params.hold_radius_m
        self._hold_release_radius_m = params.hold_release_radius_m
        self._held_heading_rad: float | None = None

    def reset(self) -> None:
        self._held_heading_rad = None

    def step(self, north_m: float, east_m: float, heading_rad: float, target: Target) -> GuidanceOutput:
        return GuidanceOutput(*self.step_values(north_m, east_m, heading_rad, target))

    def step_values(
        self, north_m: float, east_m: float, heading_rad: float, target: Target
    ) -> tuple[float, float, float, bool]:
        """``step`` as a plain tuple (heading demand, distance, along-track error, holding): the control step's form."""
        tn, te, _, final, _ = target
        dn, de = tn - north_m, te - east_m
        distance = _hypot(dn, de)
        held = self._held_heading_rad
        if not final or distance > self._hold_release_radius_m:
            held = None
        if held is None and final and distance < self._hold_radius_m:
            held = heading_rad
        self._held_heading_rad = held
        if held is not None:
            demand = held
        else:  # line_of_sight_rad, written out: atan2 is already in [-π, π], where wrap_pi only maps -π to π
            demand = _atan2(te - east_m, tn - north_m)
            if demand == -_PI:
                demand = _PI
        # the component of the target vector along the body x axis
        along = dn * _cos(heading_rad) + de * _sin(heading_rad)
        return demand, distance, along, held is not None
