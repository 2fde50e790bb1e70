"""MANUAL mode's open-loop laws: pilot sticks or a scripted profile → six thrusts (N).

Thruster order HL, HR, VFL, VFR, VBL, VBR. Surge is shared by HL and HR, yaw is
their difference, heave is shared by the four verticals. Pure functions.
"""

from __future__ import annotations

import bisect
from typing import Sequence

Six = tuple[float, float, float, float, float, float]
MANUAL_CONTROL_FULL = 1000.0  # MANUAL_CONTROL axes span -1000..1000
MANUAL_CONTROL_Z_NEUTRAL = 500.0  # z spans 0..1000 with 500 neutral (MAVLink's convention, as ArduSub uses it)


def sticks_thrust_n(x: int, z: int, r: int, max_thrust_n: float) -> Six:
    """MANUAL_CONTROL x (surge), z (heave, 0..1000, 500 neutral, up positive), r (yaw) → thrusts.

    Each thruster's share is limited to ``max_thrust_n`` after mixing, so full
    surge plus full yaw saturates rather than exceeding the thruster.
    """
    surge = _unit(x / MANUAL_CONTROL_FULL)
    yaw = _unit(r / MANUAL_CONTROL_FULL)
    up = _unit((z - MANUAL_CONTROL_Z_NEUTRAL) / MANUAL_CONTROL_Z_NEUTRAL)
    left = _unit(surge + yaw) * max_thrust_n  # yaw right (positive r) = port thruster pushes harder
    right = _unit(surge - yaw) * max_thrust_n
    vertical = -up * max_thrust_n  # thrust down (FRD +z) is positive; "up" pushes -z
    return (left, right, vertical, vertical, vertical, vertical)


def profile_thrust_n(starts_ns: Sequence[int], thrusts_n: Sequence[Six], t_ns: int) -> Six:
    """The segment in force at ``t_ns`` (piecewise constant); zero before the first one."""
    i = bisect.bisect_right(starts_ns, t_ns) - 1
    return thrusts_n[i] if i >= 0 else (0.0,) * 6


def _unit(v: float) -> float:
    return max(-1.0, min(1.0, v))
