"""The ellipse in a steady 0.1 m/s cross current, with and without the surge PI's integral action.

``configs/scenarios/paper_current.yaml``: noise-free sensors, so the difference is the controller's.
"Without integral action": ``navigation.control.surge.ki = 0`` (a P controller on the along-track
error). The yaw loop is P in both (§4.3). Metric: RMS cross-track error of the true path per lap.
"""

from __future__ import annotations

from pathlib import Path

from cuv_hil.analysis.paper import plotting
from cuv_hil.analysis.paper.tracking import ellipse_run

VARIANTS = {"PI (as configured)": None, "P only (ki = 0)": 0.0}


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map, seed: int = 1) -> dict:
    duration_s = 125.0 if quick else 245.0
    progress("current: " + ", ".join(VARIANTS))
    args = []
    for ki in VARIANTS.values():
        overrides = {"seed": seed, "duration_s": duration_s}
        if ki is not None:
            overrides["autopilot.navigation.control.surge.ki"] = ki
        args.append(("paper_current", overrides))
    runs = dict(zip(VARIANTS, mapper(_one, args)))
    plotting.paths(out_dir / "current_ellipse.png", "ellipse in a 0.1 m/s cross current (east), true paths",
                   {k: r["truth_ne"] for k, r in runs.items()}, reference=next(iter(runs.values()))["curve"])
    pi, p = runs["PI (as configured)"], runs["P only (ki = 0)"]
    return {
        "seed": seed,
        "duration_s": duration_s,
        "rms_cross_track_per_lap_pi_m": pi["rms_cross_track_per_lap_m"],
        "rms_cross_track_per_lap_p_m": p["rms_cross_track_per_lap_m"],
        "figures": ["current_ellipse.png"],
    }


def _one(args: tuple[str, dict]) -> dict:
    return ellipse_run(*args)
