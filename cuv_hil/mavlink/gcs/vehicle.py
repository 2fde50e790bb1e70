"""What the GCS services need from the vehicle, injected by whoever hosts them.

The autopilot process implements :class:`VehicleInterface` (and :class:`ParamStore`);
the GCS package never imports the autopilot, so these types are the whole contract.
Every action returns an :data:`Outcome` ``(ok, reason)``: ``reason`` is what the
operator reads in a STATUSTEXT when ``ok`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

Outcome = tuple[bool, str]


@dataclass(frozen=True)
class ModeInfo:
    """A flight mode as the ground station sees it: a name and a custom_mode number."""

    name: str
    custom_mode: int
    standard_mode: int = 0  # MAV_STANDARD_MODE (0 = none), for AVAILABLE_MODES


@dataclass(frozen=True)
class PositionEstimate:
    """The navigation estimate in the local NED frame whose origin the GCS config holds."""

    north_m: float
    east_m: float
    depth_m: float  # down from the surface, positive below it
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0


@dataclass(frozen=True)
class Attitude:
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_radps: float = 0.0
    q_radps: float = 0.0
    r_radps: float = 0.0


@dataclass(frozen=True)
class Battery:
    voltage_v: float
    current_a: float  # negative when unknown
    remaining_pct: int  # -1 when unknown
    consumed_mah: float = -1.0


@dataclass(frozen=True)
class VehicleSnapshot:
    """The vehicle's state at one instant, for heartbeat and telemetry."""

    armed: bool
    custom_mode: int
    estimator_healthy: bool
    failsafe: str | None = None  # the active failsafe's description, None when none is active
    position: PositionEstimate | None = None  # None while the estimator has no fix
    attitude: Attitude | None = None
    speed_through_water_mps: float = 0.0
    throttle_pct: int = 0
    battery: Battery | None = None
    servo_pwm_us: tuple[int, ...] = ()
    mission_seq: int = 0  # the current mission item


@dataclass(frozen=True)
class GeoTarget:
    """A place to go: latitude/longitude (deg) and depth (m, positive down)."""

    lat_deg: float
    lon_deg: float
    depth_m: float


@dataclass(frozen=True)
class ManualInput:
    """MANUAL_CONTROL axes normalised to -1..1 (z: 0..1 as sent, 0.5 = neutral for a sub)."""

    x: float
    y: float
    z: float
    r: float
    buttons: int


class VehicleInterface(Protocol):
    def modes(self) -> Sequence[ModeInfo]: ...

    def snapshot(self, now_ns: int) -> VehicleSnapshot: ...

    def arm(self, force: bool, now_ns: int) -> Outcome: ...

    def disarm(self, force: bool, now_ns: int) -> Outcome: ...

    def set_mode(self, custom_mode: int, now_ns: int) -> Outcome: ...

    def set_mission(self, items: tuple["MissionItem", ...]) -> Outcome: ...

    def start_mission(self, first_seq: int, last_seq: int, now_ns: int) -> Outcome: ...

    def set_current_item(self, seq: int) -> Outcome: ...

    def return_to_launch(self, now_ns: int) -> Outcome: ...

    def reposition(self, target: GeoTarget, speed_mps: float | None, now_ns: int) -> Outcome: ...

    def change_speed(self, speed_mps: float | None) -> Outcome:
        """DO_CHANGE_SPEED: a speed limit (m/s, > 0), or None to return to the vehicle's default."""
        ...

    def manual_control(self, manual: ManualInput, now_ns: int) -> None: ...

    def take_reached_items(self) -> Sequence[int]:
        """Mission items reached since the last call (each reported once)."""
        ...

    def gcs_link(self, alive: bool, now_ns: int) -> None:
        """Told when the ground station's heartbeat appears or times out (a failsafe input)."""
        ...


@dataclass(frozen=True)
class ParamDef:
    """One tunable: name (<= 16 chars), bounds, default, a line for the operator."""

    name: str
    default: float
    min: float
    max: float
    description: str = ""


class ParamStore(Protocol):
    def definitions(self) -> Sequence[ParamDef]: ...

    def get(self, name: str) -> float: ...

    def set(self, name: str, value: float) -> Outcome:
        """Apply a value already checked against the definition's bounds; may still refuse."""
        ...


@dataclass(frozen=True)
class MissionItem:
    """One accepted mission item, as on the wire (MISSION_ITEM_INT) plus its meaning.

    Depth convention: frames GLOBAL_RELATIVE_ALT(_INT) with z = altitude relative to
    the surface, so z = -depth_m (a waypoint 5 m down has z = -5).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int  # latitude * 1e7 (global frames) or a free integer (MAV_FRAME_MISSION)
    y: int  # longitude * 1e7
    z: float

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def depth_m(self) -> float:
        return -self.z
