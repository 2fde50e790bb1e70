"""The numbers of the experiments and the verdicts on the paper's three claims (pure functions).

Every metric is computed on arrays the caller owns and never changes. Positions are the
plant's TRUE positions unless a name says ``estimate``: the paper's Fig. 5 and 7 show the
real path. Thruster effort counts the two horizontal thrusters (HL, HR), the ones eq. (29)
drives and Fig. 6 shows.
"""

from __future__ import annotations

import math

import numpy as np

SETTLE_RADIUS_M = 1.0  # the "within 1 m" band of the brief; also the settling band


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else math.nan


def position_error_m(truth_ne: np.ndarray, estimate_ne: np.ndarray) -> np.ndarray:
    """|estimate − truth| per sample, (N, 2) each."""
    return np.hypot(*(np.asarray(estimate_ne) - np.asarray(truth_ne)).T)


def ellipse_points(centre_ne: tuple[float, float], semi_axes_m: tuple[float, float], n: int = 4096) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack((centre_ne[0] + semi_axes_m[0] * np.cos(a), centre_ne[1] + semi_axes_m[1] * np.sin(a)))


def cross_track_error_m(ne: np.ndarray, curve: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Distance of each point (N, 2) to a closed curve given as dense points (M, 2)."""
    out = np.empty(len(ne))
    for i in range(0, len(ne), chunk):
        d = ne[i:i + chunk, None, :] - curve[None, :, :]
        out[i:i + chunk] = np.sqrt(np.min(np.einsum("nmk,nmk->nm", d, d), axis=1))
    return out


def per_lap_rms(t_s: np.ndarray, error: np.ndarray, start_s: float, period_s: float, laps: int) -> list[float]:
    out = []
    for k in range(laps):
        sel = (t_s >= start_s + k * period_s) & (t_s < start_s + (k + 1) * period_s)
        out.append(rms(error[sel]))
    return out


def total_variation_n(thrust_n: np.ndarray) -> float:
    """Σ |Δthrust| over time and over the thrusters given (N, k): how much the demands move."""
    return float(np.sum(np.abs(np.diff(thrust_n, axis=0))))


def thrust_squared_integral_n2s(t_s: np.ndarray, thrust_n: np.ndarray) -> float:
    """∫ Σ thrust² dt (N²·s), a proxy for the power the thrusters draw."""
    dt = np.diff(t_s, append=t_s[-1] + (t_s[-1] - t_s[-2] if len(t_s) > 1 else 0.0))
    return float(np.sum(np.sum(np.square(thrust_n), axis=1) * dt))


def point_to_point(t_s: np.ndarray, ne: np.ndarray, start_ne: tuple[float, float],
                   target_ne: tuple[float, float], thrust_n: np.ndarray) -> dict:
    """Fig. 6/7's numbers for one run: effort, overshoot, settling, time inside 1 m, final error."""
    target = np.asarray(target_ne)
    path = target - np.asarray(start_ne)
    unit = path / np.linalg.norm(path)
    distance = np.hypot(*(ne - target).T)
    beyond = (ne - target) @ unit  # > 0: past the target along the line from the start
    inside = distance <= SETTLE_RADIUS_M
    outside_idx = np.flatnonzero(~inside)
    if not inside.any():
        settling = None
    elif len(outside_idx) == 0:
        settling = float(t_s[0])
    elif outside_idx[-1] == len(t_s) - 1:
        settling = None  # outside at the end: never settled
    else:
        settling = float(t_s[outside_idx[-1] + 1])
    dt = float(np.median(np.diff(t_s)))
    return {
        "thrust_total_variation_n": total_variation_n(thrust_n),
        "thrust_squared_integral_n2s": thrust_squared_integral_n2s(t_s, thrust_n),
        "overshoot_m": float(max(0.0, beyond.max())),
        "settling_time_s": settling,
        "time_within_1m_s": float(inside.sum() * dt),
        "final_error_m": float(distance[-1]),
    }


# ------------------------------------------------------------------ verdicts on the claims

CLAIMS = {
    "fig4": "Fig. 4: the position estimate with acceleration + velocity is far better (≪) than with acceleration only",
    "fig5": "Fig. 5: with the EKF the ellipse is followed more accurately than without",
    "fig7": "Fig. 6/7: with the EKF less control effort, less overshoot, faster settling",
}
FIG4_FACTOR = 2.0  # "≪": (a)'s RMS error at most half of (b)'s, for every seed


def verdict_fig4(rms_a_m: list[float], rms_b_m: list[float]) -> bool:
    return all(a * FIG4_FACTOR <= b for a, b in zip(rms_a_m, rms_b_m, strict=True))


def verdict_fig5(laps_ekf_m: list[float], laps_raw_m: list[float]) -> bool:
    """Laps 2 onwards (lap 1 starts at the centre, off the ellipse): the mean RMS cross-track error."""
    return float(np.mean(laps_ekf_m[1:] or laps_ekf_m)) < float(np.mean(laps_raw_m[1:] or laps_raw_m))


def verdict_fig7(ekf: dict, raw: dict) -> dict[str, bool]:
    def settle(m: dict) -> float:
        return math.inf if m["settling_time_s"] is None else m["settling_time_s"]

    parts = {
        "less effort": ekf["thrust_total_variation_n"] < raw["thrust_total_variation_n"]
        and ekf["thrust_squared_integral_n2s"] < raw["thrust_squared_integral_n2s"],
        "less overshoot": ekf["overshoot_m"] < raw["overshoot_m"],
        "faster settling": settle(ekf) < settle(raw),
    }
    return parts
