"""Ellipse tracking runs (Fig. 5 and the experiments built on it): one traced HIL run → its numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cuv_hil.analysis.paper import metrics
from cuv_hil.analysis.paper.hil_trace import TUNED_Q, run_traced, scenario, with_navigation

DECIMATE = 25  # keep 10 Hz of the 250 Hz trace for plots and curves


def ellipse_run(name: str, overrides: dict[str, Any], *, tuned_q: bool = False) -> dict:
    """One run of scenario ``name``; cross-track error of the TRUE path per lap, and the estimate's error."""
    config = scenario(name, overrides)
    if tuned_q:
        config = with_navigation(config, TUNED_Q)
    trace = run_traced(config)
    arr = trace.arrays()
    e = config.autopilot.navigation.guidance.ellipse
    ref = config.autopilot.reference
    curve = metrics.ellipse_points((e.centre_north_m, e.centre_east_m), (e.semi_axis_north_m, e.semi_axis_east_m))
    t_s, truth_ne = arr["t_s"], arr["truth"][:, :2]
    xte = metrics.cross_track_error_m(truth_ne[::5], curve)  # 50 Hz is plenty for an RMS
    laps = min(e.laps, math.ceil((config.duration_s - ref.start_s) / e.period_s))  # the last may be partial
    per_lap = metrics.per_lap_rms(t_s[::5], xte, ref.start_s, e.period_s, laps)
    est_err = metrics.position_error_m(truth_ne, arr["estimate"][:, :2])
    return {
        "t_s": t_s[::DECIMATE],
        "truth_ne": truth_ne[::DECIMATE],
        "estimate_error_m": est_err[::DECIMATE],
        "curve": curve[::16],
        "rms_cross_track_per_lap_m": per_lap,
        "rms_estimate_error_m": metrics.rms(est_err[np.isfinite(est_err)]),
        "real_time_factor": trace.summary["plant"]["real_time_factor"],
    }
