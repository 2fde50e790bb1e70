"""A mission's events timeline, played in simulated time.

Plant-side events (thruster fails or weakens, the current changes, the DVL drops out) are
applied by :class:`PlantTimeline`, which the plant bridge calls with ``t_ns`` at every tick
boundary (``PlantBridge(events=...)``): an event at ``at_s`` takes effect on the first tick
at or after it. Ground-station events (GCS link lost, a parameter changed) are the ground
station's to play: :func:`ground_events` hands them over in the same time base.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

from cuv_hil.esc.emulator import NO_FAULT, EscFault
from cuv_hil.errors import UserError
from cuv_hil.mission.mission_file import (
    THRUSTERS,
    CurrentChange,
    DvlDropout,
    Event,
    GcsLoss,
    ParamChange,
    ThrusterFail,
    ThrusterWeaken,
)
from cuv_hil.plant.sensor_params import Fault

_DVL_OFF = Fault(kind="off")


class _Escs(Protocol):
    def inject_fault(self, index: int, fault: EscFault) -> None: ...


class _Sensors(Protocol):
    def set_fault(self, name: str, fault: Fault) -> None: ...
    def clear_fault(self, name: str) -> None: ...


class _Environment(Protocol):
    has_current: bool

    def set_mean_ned_mps(self, mean_ned_mps: tuple[float, float, float]) -> None: ...


@dataclass(frozen=True)
class PlantTargets:
    escs: _Escs
    sensors: _Sensors
    environment: _Environment


Action = Callable[[PlantTargets], None]


def _s_to_ns(s: float) -> int:
    return round(s * 1e9)


def _thruster_fail(e: ThrusterFail) -> list[tuple[int, str, Action]]:
    index = THRUSTERS.index(e.thruster)
    return [(_s_to_ns(e.at_s), f"thruster {e.thruster} failed", lambda p: p.escs.inject_fault(index, EscFault(dead=True)))]


def _thruster_weaken(e: ThrusterWeaken) -> list[tuple[int, str, Action]]:
    index = THRUSTERS.index(e.thruster)
    fault = EscFault(thrust_scale=e.thrust_scale) if e.thrust_scale < 1.0 else NO_FAULT
    return [(_s_to_ns(e.at_s), f"thruster {e.thruster} at {e.thrust_scale:.0%} thrust", lambda p: p.escs.inject_fault(index, fault))]


def _current(e: CurrentChange) -> list[tuple[int, str, Action]]:
    return [(_s_to_ns(e.at_s), f"current mean {list(e.mean_ned_mps)} m/s", lambda p: p.environment.set_mean_ned_mps(e.mean_ned_mps))]


def _dvl_dropout(e: DvlDropout) -> list[tuple[int, str, Action]]:
    out: list[tuple[int, str, Action]] = [(_s_to_ns(e.at_s), "DVL dropped out", lambda p: p.sensors.set_fault("dvl", _DVL_OFF))]
    if e.duration_s is not None:
        out.append((_s_to_ns(e.at_s + e.duration_s), "DVL back", lambda p: p.sensors.clear_fault("dvl")))
    return out


PLANT_EVENTS: dict[type, Callable] = {
    ThrusterFail: _thruster_fail,
    ThrusterWeaken: _thruster_weaken,
    CurrentChange: _current,
    DvlDropout: _dvl_dropout,
}
GROUND_EVENTS = (GcsLoss, ParamChange)


def check_plant_events(events: Sequence[Event], *, has_current: bool, source: str) -> None:
    """A current event needs a run whose water has a current: a still-water model has no such terms."""
    for i, e in enumerate(events):
        if isinstance(e, CurrentChange) and not has_current:
            raise UserError(
                f"{source}: events.{i}.kind = 'current': the run's environment is still water; give the mission "
                "a current (config: environment.current.sigma_ned_mps or mean_ned_mps) so the model has its terms"
            )


class PlantTimeline:
    """Called with ``t_ns`` at each tick boundary; applies what is due; ``applied`` lists (t_ns, what)."""

    def __init__(self, events: Sequence[Event], targets: PlantTargets) -> None:
        actions = [a for e in events if type(e) in PLANT_EVENTS for a in PLANT_EVENTS[type(e)](e)]
        self._pending = sorted(actions, key=lambda a: a[0])  # stable: same time keeps file order
        self._targets = targets
        self.applied: list[tuple[int, str]] = []

    def __call__(self, t_ns: int) -> None:
        while self._pending and self._pending[0][0] <= t_ns:
            _, what, action = self._pending.pop(0)
            action(self._targets)
            self.applied.append((t_ns, what))


def ground_events(events: Sequence[Event]) -> tuple[GcsLoss | ParamChange, ...]:
    return tuple(e for e in events if isinstance(e, GROUND_EVENTS))
