"""The controllers of §4.3 as pure functions: PI on position (surge), P on yaw, PI on depth.

One law serves all three: u = kp·e + ki·∫e − kd·(measured rate), clamped to [lo, hi].
Anti-windup by conditional integration: the integral does not grow while the output is
clamped and the error pushes further into the clamp; it may always unwind. The integral
term |ki·∫e| is also bounded by ``integral_limit``. The state is a frozen value: a step
returns the new state, nothing is changed in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cuv_hil.autopilot.params import PidGains, SpeedLimitParams


@dataclass(frozen=True, slots=True)
class PidState:
    integral: float = 0.0  # ∫e dt, in the error's unit × s


@dataclass(frozen=True, slots=True)
class PidResult:
    output: float  # clamped
    unclamped: float
    saturated: bool
    state: PidState


PidConstants = tuple[float, float, float, float, float]  # kp, ki, kd, output_limit, integral bound (∫ units)


def pid_constants(gains: PidGains) -> PidConstants:
    """The gains as plain floats for ``pid_update`` (computed once per tuning, not per step)."""
    bound = gains.integral_limit / gains.ki if gains.ki > 0.0 else 0.0
    return gains.kp, gains.ki, gains.kd, gains.output_limit, bound


def pid_update(
    c: PidConstants, integral: float, error: float, dt_s: float, rate: float, lo: float, hi: float
) -> tuple[float, float, bool, float]:
    """One control step on plain floats: (output, unclamped, saturated, new integral).

    [lo, hi] narrows ±output_limit (pass ∓inf for none). The conditionals are written out as
    ``max``/``min`` would decide them, so the floats are those of ``pid_step`` to the last bit.
    """
    kp, ki, kd, limit, bound = c
    low = -limit if -limit > lo else lo  # max(lo, -limit)
    high = limit if limit < hi else hi  # min(hi, limit)
    raw = kp * error + ki * integral - kd * rate
    out = low if raw < low else high if raw > high else raw  # NaN stays NaN: the caller refuses it
    saturated = out != raw
    if ki > 0.0 and dt_s > 0.0 and raw - raw == 0.0 and not (saturated and (raw > out) == (error > 0.0) and error != 0.0):
        integral += error * dt_s  # (raw - raw == 0.0: raw is finite)
        integral = integral if integral > -bound else -bound  # max(-bound, ∫)
        integral = integral if integral < bound else bound  # min(bound, ...)
    return out, raw, saturated, integral


def pid_step(
    gains: PidGains,
    state: PidState,
    error: float,
    dt_s: float,
    *,
    rate: float = 0.0,
    lo: float | None = None,
    hi: float | None = None,
) -> PidResult:
    """One control step. ``lo``/``hi`` narrow the ±output_limit (e.g. surge headroom left by yaw)."""
    out, raw, saturated, integral = pid_update(
        pid_constants(gains), state.integral, error, dt_s, rate,
        -math.inf if lo is None else lo, math.inf if hi is None else hi,
    )  # fmt: skip
    return PidResult(out, raw, saturated, PidState(integral))


def speed_cap_bounds_n(params: SpeedLimitParams, limit_mps: float, surge_mps: float) -> tuple[float, float]:
    """(lo, hi): the surge forces that keep |u| under ``limit_mps`` (a commanded speed limit).

    hi = D(limit) + kp·(limit − u), lo = −(D(limit) + kp·(limit + u)), with D the surge drag of
    Table 2: the force that holds the vehicle at the limit, so u settles at it from below (a
    first-order approach, no overshoot) and the small kp on the noisy estimated u only trims
    it (a larger gain would chase the estimate's noise). lo < hi always (limit > 0).
    """
    hold = params.drag_linear_kg_s * limit_mps + params.drag_quadratic_kg_m * limit_mps * limit_mps
    return -(hold + params.kp_n_per_mps * (limit_mps + surge_mps)), hold + params.kp_n_per_mps * (limit_mps - surge_mps)
