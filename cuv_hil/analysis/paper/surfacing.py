"""Surfacing for GPS: a 10-minute ellipse mission at 2 m, surfacing every N s; the position error curve.

The mission option is ``surfacing_schedule``: ``autopilot.mode_schedule`` entries asking for SURFACE
every ``every_s`` for ``dwell_s`` (the verticals push up, GPS fixes arrive above 0.3 m), then AUTO
again (back down to the reference's 2 m). The autopilot's EKF (eq. 28's Q) folds the fixes in
through its χ² gate. Compared with the same mission never surfacing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import metrics, plotting
from cuv_hil.analysis.paper.tracking import ellipse_run

EVERY_S = 120.0  # s; the brief's interval
DWELL_S = 20.0  # s; *assumed*: ~5 s to rise 2 m on 45 N, then ~15 s (75 fixes at 5 Hz) at the surface
TARGET_RMS_M = 3.0


def surfacing_schedule(every_s: float, dwell_s: float, duration_s: float, start_s: float = 0.1) -> list[dict]:
    """AUTO at ``start_s``; SURFACE at every multiple of ``every_s``; AUTO ``dwell_s`` later."""
    out = [{"at_s": start_s, "mode": "AUTO"}]
    t = every_s
    while t < duration_s:
        out += [{"at_s": t, "mode": "SURFACE"}, {"at_s": t + dwell_s, "mode": "AUTO"}]
        t += every_s
    return out


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map, seed: int = 1,
        every_s: float = EVERY_S) -> dict:
    duration_s = 150.0 if quick else 600.0
    every = 60.0 if quick else every_s
    cases = {
        f"surfacing every {every:g} s": surfacing_schedule(every, DWELL_S, duration_s),
        "never surfacing": surfacing_schedule(duration_s, DWELL_S, duration_s),
    }
    progress("surfacing: " + ", ".join(cases))
    args = [("paper_surfacing", {"seed": seed, "duration_s": duration_s, "autopilot.mode_schedule": s})
            for s in cases.values()]
    runs = dict(zip(cases, mapper(_one, args)))
    plotting.series(out_dir / "surfacing_error.png", "position estimate error, 10-minute ellipse mission", "m",
                    {k: (r["t_s"], r["estimate_error_m"]) for k, r in runs.items()}, hline=TARGET_RMS_M, step=1)
    with_s, never = (runs[k] for k in cases)
    return {
        "seed": seed,
        "duration_s": duration_s,
        "every_s": every,
        "dwell_s": DWELL_S,
        "rms_position_error_surfacing_m": with_s["rms_estimate_error_m"],
        "max_position_error_surfacing_m": float(np.nanmax(with_s["estimate_error_m"])),
        "rms_position_error_never_m": never["rms_estimate_error_m"],
        "max_position_error_never_m": float(np.nanmax(never["estimate_error_m"])),
        "target_rms_m": TARGET_RMS_M,
        "meets_target": with_s["rms_estimate_error_m"] < TARGET_RMS_M,
        "rms_cross_track_per_lap_surfacing_m": with_s["rms_cross_track_per_lap_m"],
        "figures": ["surfacing_error.png"],
    }


def _one(args: tuple[str, dict]) -> dict:
    return ellipse_run(*args)
