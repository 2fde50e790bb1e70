"""From forces to thrusters to PWM: eq. (29)'s C⁻¹, the inverse of §2.8's thruster fit, the PWM map.

- Horizontal: [X, N] = C·[F_HL, F_HR] with C = [[1, 1], [l_L, −l_R]] (eq. 29), so
  F_HL = (l_R·X + N)/(l_L + l_R), F_HR = (l_L·X − N)/(l_L + l_R). Yaw has priority: the
  surge controller is told how much surge force is left once the yaw moment is allocated
  (``surge_headroom_n``), so it saturates (and stops integrating) instead of the allocation
  silently cutting its demand.
- Vertical: the heave force Z (positive down, as the plant's layout: positive vertical
  thrust pushes +z) is shared equally by the four vertical thrusters (roll and pitch are
  passively stable, §2.8, and not controlled).
- Thrust → duty: the inverse of τ = sign(D)·max(0, slope·|D| − offset), i.e.
  |D| = (|τ| + offset)/slope. The fit is continuous at the dead-band edge (τ → 0⁺ at
  |D| = offset/slope = 4.6 %), so every demand above ``min_thrust_n`` maps to a duty just past
  the edge; a demand below it maps to duty 0 (the thruster stays off rather than toggling
  between 0 and 4.6 % on noise). Duty is clamped to ±max_duty_pct.
- Duty → PWM: neutral + duty/100·full_scale (1100…1900 µs ↔ −100…+100 %, 1500 neutral),
  rounded to whole µs (SERVO_OUTPUT_RAW carries integers), per-thruster reversal.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

from cuv_hil.autopilot.params import AllocationParams, PwmMapParams, ThrusterFitParams

Thrusts = tuple[float, float, float, float, float, float]  # HL, HR, VFL, VFR, VBL, VBR in N
_copysign = math.copysign


def clip(value: float, lo: float, hi: float) -> float:
    """``value`` limited to [lo, hi]; NaN stays NaN (min/max would turn it into a limit)."""
    return lo if value < lo else hi if value > hi else value


def max_thrust_n(fit: ThrusterFitParams) -> float:
    """Thrust at full duty: 0.446·100 − 2.05 = 42.55 N."""
    return fit.slope_n_per_pct * fit.max_duty_pct - fit.offset_n


def duty_to_thrust_n(duty_pct: float, fit: ThrusterFitParams) -> float:
    """§2.8's fit, mirrored for reverse thrust, dead band below |D| = offset/slope."""
    d = min(abs(duty_pct), fit.max_duty_pct)
    return math.copysign(max(0.0, fit.slope_n_per_pct * d - fit.offset_n), duty_pct)


def thrust_to_duty_pct(thrust_n: float, fit: ThrusterFitParams) -> float:
    """The duty that gives ``thrust_n`` by the fit (0 below ``min_thrust_n`` and for NaN, clamped at full duty)."""
    magnitude = abs(thrust_n)
    if not magnitude >= fit.min_thrust_n or thrust_n == 0.0:  # NaN fails every comparison: off
        return 0.0
    d = (magnitude + fit.offset_n) / fit.slope_n_per_pct
    full = fit.max_duty_pct
    return _copysign(full if full < d else d, thrust_n)  # min(d, full)


def _thrusts_to_duty_pct_source() -> str:
    """``thrust_to_duty_pct``'s expressions written out for six thrusters (no loop, call or append per thruster)."""
    lines = [
        "def thrusts_to_duty_pct(thrust_n, fit):",
        "    if len(thrust_n) != 6:",
        "        return tuple(thrust_to_duty_pct(t, fit) for t in thrust_n)",
        "    floor, offset, slope, full = fit.min_thrust_n, fit.offset_n, fit.slope_n_per_pct, fit.max_duty_pct",
        "    t0, t1, t2, t3, t4, t5 = thrust_n",
    ]
    for i in range(6):
        lines += [
            f"    magnitude = abs(t{i})",
            f"    if not magnitude >= floor or t{i} == 0.0:  # NaN fails every comparison: off",
            f"        d{i} = 0.0",
            "    else:",
            "        d = (magnitude + offset) / slope",
            f"        d{i} = copysign(full if full < d else d, t{i})  # min(d, full)",
        ]
    lines.append("    return (d0, d1, d2, d3, d4, d5)")
    return "\n".join(lines) + "\n"


_namespace: dict = {"copysign": _copysign, "thrust_to_duty_pct": thrust_to_duty_pct}
exec(compile(_thrusts_to_duty_pct_source(), "<cuv_hil thrusts_to_duty_pct>", "exec"), _namespace)  # noqa: S102
thrusts_to_duty_pct: Callable[[Thrusts, ThrusterFitParams], tuple[float, ...]] = _namespace["thrusts_to_duty_pct"]
thrusts_to_duty_pct.__doc__ = (
    "``thrust_to_duty_pct`` of each thruster (the control step's form: the fit read once for all six).")


def duty_pct_to_pwm_us(duty_pct: float, pwm: PwmMapParams, reversed_: bool = False) -> int:
    """±100 % ↔ neutral ± full scale, in whole µs; a NaN duty gives neutral."""
    d = 0.0 if math.isnan(duty_pct) else clip(-duty_pct if reversed_ else duty_pct, -100.0, 100.0)
    return int(round(pwm.neutral_us + d / 100.0 * pwm.full_scale_us))


def thrusts_to_pwm_us(thrust_n: Thrusts, params: AllocationParams) -> tuple[int, ...]:
    """Six thrust demands → six PWM pulse widths (HL, HR, VFL, VFR, VBL, VBR)."""
    return tuple(
        duty_pct_to_pwm_us(thrust_to_duty_pct(t, params.fit), params.pwm, rev)
        for t, rev in zip(thrust_n, params.pwm.reversed)
    )


def allocation_matrix(params: AllocationParams) -> tuple[tuple[float, float], tuple[float, float]]:
    """C of eq. (29)."""
    return (1.0, 1.0), (params.lever_left_m, -params.lever_right_m)


class HorizontalConstants(NamedTuple):
    """C⁻¹'s numbers, computed once per tuning (the control step then does float arithmetic only)."""

    lever_left_m: float
    lever_right_m: float
    span_m: float  # l_L + l_R
    limit_n: float  # a thruster's full thrust
    share: float  # the larger of l_L, l_R over the span: the thruster that binds first
    max_yaw_nm: float


def horizontal_constants(params: AllocationParams) -> HorizontalConstants:
    ll, lr = params.lever_left_m, params.lever_right_m
    limit = max_thrust_n(params.fit)
    return HorizontalConstants(ll, lr, ll + lr, limit, max(ll, lr) / (ll + lr), limit * (ll + lr))


def allocate_horizontal_c(c: HorizontalConstants, surge_n: float, yaw_nm: float) -> tuple[float, float]:
    """[F_HL, F_HR] = C⁻¹·[X, N], each clipped to the thruster's range."""
    ll, lr, span, limit = c[0], c[1], c[2], c[3]
    hl = (lr * surge_n + yaw_nm) / span
    hr = (ll * surge_n - yaw_nm) / span
    return (-limit if hl < -limit else limit if hl > limit else hl,
            -limit if hr < -limit else limit if hr > limit else hr)


def surge_headroom_c(c: HorizontalConstants, yaw_nm: float) -> float:
    """Largest |X| that C⁻¹ can add to ``yaw_nm`` (already within ``max_yaw_nm``) with no thruster saturated."""
    yaw_share = abs(yaw_nm) / c[2]  # |F| each thruster spends on the moment
    # F_HL gets l_R/(l_L+l_R) of X and F_HR l_L/(l_L+l_R): the one with the larger share binds first
    room = (c[3] - yaw_share) / c[4]
    return room if room > 0.0 else 0.0  # max(0.0, room); NaN -> 0


def allocate_horizontal(surge_n: float, yaw_nm: float, params: AllocationParams) -> tuple[float, float]:
    """[F_HL, F_HR] = C⁻¹·[X, N], each clipped to the thruster's range."""
    return allocate_horizontal_c(horizontal_constants(params), surge_n, yaw_nm)


def max_yaw_nm(params: AllocationParams) -> float:
    """Largest yaw moment with no surge force: both thrusters at full, opposite (34.04 N·m)."""
    return max_thrust_n(params.fit) * (params.lever_left_m + params.lever_right_m)


def surge_headroom_n(yaw_nm: float, params: AllocationParams) -> float:
    """Largest |X| that C⁻¹ can add to ``yaw_nm`` (already within ``max_yaw_nm``) with no thruster saturated."""
    return surge_headroom_c(horizontal_constants(params), yaw_nm)


def allocate_vertical(heave_n: float, params: AllocationParams) -> tuple[float, float, float, float]:
    """Heave force (positive down) shared by VFL, VFR, VBL, VBR, each clipped."""
    limit = max_thrust_n(params.fit)
    each = clip(heave_n / 4.0, -limit, limit)
    return each, each, each, each
