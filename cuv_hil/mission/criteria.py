"""Watch a run's ground truth against its mission and judge the criteria.

:class:`TrackMonitor` is fed the truth once per tick (simulated time, plant NED). A waypoint
counts as reached when the truth comes within its acceptance radius, in order (as the
autopilot's guidance counts it, but on the truth, not on the estimate). The cross-track
error is the horizontal distance from the leg being flown (previous waypoint, or the start,
to the next one); energy is the thrusters' electrical power integrated over time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cuv_hil.mission.mission_file import Criteria

Point3 = tuple[float, float, float]


def distance_to_segment_m(n: float, e: float, a: tuple[float, float], b: tuple[float, float]) -> float:
    (an, ae), (bn, be) = a, b
    dn, de = bn - an, be - ae
    length2 = dn * dn + de * de
    s = 0.0 if length2 == 0.0 else min(max(((n - an) * dn + (e - ae) * de) / length2, 0.0), 1.0)
    return math.hypot(n - (an + s * dn), e - (ae + s * de))


@dataclass
class TrackMonitor:
    waypoints: tuple[Point3, ...]
    radii_m: tuple[float, ...]
    track_every_ns: int = 200_000_000  # the track kept for plots: 5 Hz
    reached_s: list[float] = field(default_factory=list)
    max_cross_track_m: float = 0.0
    energy_j: float = 0.0
    track: list[tuple[float, float, float, float]] = field(default_factory=list)  # t_s, north, east, depth
    _start: tuple[float, float] | None = None
    _last_t_ns: int | None = None
    _last_power_w: float = 0.0
    _final: Point3 = (0.0, 0.0, 0.0)

    def record(self, t_ns: int, north_m: float, east_m: float, depth_m: float, power_w: float) -> None:
        if self._start is None:
            self._start = (north_m, east_m)
        if self._last_t_ns is not None:
            self.energy_j += self._last_power_w * (t_ns - self._last_t_ns) * 1e-9
        self._last_t_ns, self._last_power_w = t_ns, power_w
        k = len(self.reached_s)
        while k < len(self.waypoints):
            wn, we, _ = self.waypoints[k]
            if math.hypot(wn - north_m, we - east_m) > self.radii_m[k]:
                break
            self.reached_s.append(t_ns * 1e-9)
            k += 1
        if k < len(self.waypoints):
            a = self._start if k == 0 else self.waypoints[k - 1][:2]
            xte = distance_to_segment_m(north_m, east_m, a, self.waypoints[k][:2])
            self.max_cross_track_m = max(self.max_cross_track_m, xte)
        if not self.track or t_ns - round(self.track[-1][0] * 1e9) >= self.track_every_ns:
            self.track.append((t_ns * 1e-9, north_m, east_m, depth_m))
        self._final = (north_m, east_m, depth_m)

    def metrics(self) -> dict:
        ln, le, _ = self.waypoints[-1]
        fn, fe, fd = self._final
        done = len(self.reached_s) == len(self.waypoints)
        return {
            "waypoints": len(self.waypoints),
            "reached": len(self.reached_s),
            "all_reached_s": self.reached_s[-1] if done else None,
            "max_cross_track_m": self.max_cross_track_m,
            "final_error_m": math.hypot(fn - ln, fe - le),
            "final_depth_m": fd,
            "energy_wh": self.energy_j / 3600.0,
        }


@dataclass(frozen=True)
class Verdict:
    criterion: str
    value: object
    limit: object
    ok: bool


def judge(criteria: Criteria, metrics: dict) -> list[Verdict]:
    """One verdict per criterion the mission sets; ``metrics`` also holds ``failsafe`` (a reason or None)."""
    out = []
    if criteria.all_reached_by_s is not None:
        t = metrics["all_reached_s"]
        value = f"{metrics['reached']}/{metrics['waypoints']}" + (f" by {t:.1f} s" if t is not None else "")
        out.append(Verdict("all waypoints reached", value, f"by {criteria.all_reached_by_s:g} s",
                           t is not None and t <= criteria.all_reached_by_s))
    for name, key, limit in (
        ("max cross-track error (m)", "max_cross_track_m", criteria.max_cross_track_m),
        ("final error (m)", "final_error_m", criteria.max_final_error_m),
        ("energy (Wh)", "energy_wh", criteria.max_energy_wh),
    ):
        if limit is not None:
            out.append(Verdict(name, round(metrics[key], 3), f"<= {limit:g}", metrics[key] <= limit))
    if criteria.no_failsafe:
        out.append(Verdict("no failsafe", metrics.get("failsafe") or "none", "none", not metrics.get("failsafe")))
    return out


def passed(verdicts: list[Verdict]) -> bool:
    return all(v.ok for v in verdicts)
