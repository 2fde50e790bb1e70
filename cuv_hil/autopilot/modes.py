"""The autopilot's modes and the rule for changing between them.

The numbers are the HEARTBEAT ``custom_mode`` values the GCS link shows; they
are part of the protocol and never change. A mode is entered only when the
inputs it steers by are present; otherwise the request is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Mode(IntEnum):
    DISARMED = 0  # all channels neutral (1500 us), thrusters stopped
    MANUAL = 1  # thrusts from MANUAL_CONTROL or a scripted open-loop profile
    DEPTH_HOLD = 2  # depth and heading held, horizontal thrust from the pilot
    POSITION_HOLD = 3  # position, depth and heading held
    AUTO = 4  # the mission's waypoints
    SURFACE = 5  # up to the surface, heading held

    @property
    def armed(self) -> bool:
        return self is not _DISARMED  # (``Mode.DISARMED`` is a lookup through the enum's metaclass: ~0.2 µs)


_DISARMED = Mode.DISARMED


@dataclass(frozen=True, slots=True)
class ModeInputs:
    """What the autopilot has right now to steer by."""

    manual_input: bool = False  # a fresh MANUAL_CONTROL or a scripted profile
    heading: bool = False  # a heading estimate
    depth: bool = False  # a depth estimate
    position: bool = False  # a horizontal position estimate
    mission: bool = False  # a mission loaded


# The inputs each mode steers by, in the order a refusal names them.
REQUIRED_INPUTS: dict[Mode, tuple[str, ...]] = {
    Mode.DISARMED: (),
    Mode.MANUAL: ("manual_input",),
    Mode.DEPTH_HOLD: ("depth", "heading"),
    Mode.POSITION_HOLD: ("depth", "heading", "position"),
    Mode.AUTO: ("depth", "heading", "position", "mission"),
    Mode.SURFACE: ("depth",),
}

_INPUT_NAMES = {
    "manual_input": "no manual input (MANUAL_CONTROL) and no scripted profile",
    "heading": "no heading estimate",
    "depth": "no depth estimate",
    "position": "no position estimate",
    "mission": "no mission loaded",
}


@dataclass(frozen=True, slots=True)
class Transition:
    mode: Mode  # the mode after the request (the old one when refused)
    accepted: bool
    reason: str  # why refused; "" when accepted


def missing_inputs(mode: Mode, inputs: ModeInputs) -> tuple[str, ...]:
    return tuple(name for name in REQUIRED_INPUTS[mode] if not getattr(inputs, name))


def transition(current: Mode, requested: Mode, inputs: ModeInputs) -> Transition:
    """The mode after ``requested`` is asked for in ``current``; DISARMED is always allowed."""
    missing = missing_inputs(requested, inputs)
    if missing:
        reasons = "; ".join(_INPUT_NAMES[name] for name in missing)
        return Transition(current, False, f"{requested.name} refused: {reasons}")
    return Transition(requested, True, "")


def mode_from_custom(custom_mode: int) -> Mode | None:
    """The mode a GCS asks for by number, or ``None`` if no such mode."""
    try:
        return Mode(custom_mode)
    except ValueError:
        return None
