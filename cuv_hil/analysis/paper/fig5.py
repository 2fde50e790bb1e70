"""Fig. 5: the ellipse followed five times from its centre, with and without the EKF.

``configs/scenarios/paper_fig5.yaml``: AUTO on the ellipse of ``autopilot/guidance.yaml`` at
2 m depth, the paper's sensor noise. "Without EKF" is ``RawEstimator`` (docs/navigation.md).
Metric: RMS cross-track error of the TRUE path (distance to the ellipse) per lap.
"""

from __future__ import annotations

from pathlib import Path

from cuv_hil.analysis.paper import metrics, plotting
from cuv_hil.analysis.paper.tracking import ellipse_run

VARIANTS = {"with EKF": "ekf", "without EKF (raw)": "raw"}


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map, seed: int = 1) -> dict:
    duration_s = 110.0 if quick else 605.0  # quick: most of lap 1
    progress("fig5: " + ", ".join(VARIANTS))
    runs = dict(zip(VARIANTS, mapper(_one, [(est, duration_s, seed) for est in VARIANTS.values()])))
    plotting.paths(out_dir / "fig5_ellipse.png", "Fig. 5: ellipse, true paths",
                   {k: r["truth_ne"] for k, r in runs.items()}, reference=runs["with EKF"]["curve"])
    ekf, raw = runs["with EKF"], runs["without EKF (raw)"]
    return {
        "seed": seed,
        "duration_s": duration_s,
        "rms_cross_track_per_lap_ekf_m": ekf["rms_cross_track_per_lap_m"],
        "rms_cross_track_per_lap_raw_m": raw["rms_cross_track_per_lap_m"],
        "rms_estimate_error_ekf_m": ekf["rms_estimate_error_m"],
        "rms_estimate_error_raw_m": raw["rms_estimate_error_m"],
        "verdict": metrics.verdict_fig5(ekf["rms_cross_track_per_lap_m"], raw["rms_cross_track_per_lap_m"]),
        "figures": ["fig5_ellipse.png"],
    }


def _one(args: tuple[str, float, int]) -> dict:
    estimator, duration_s, seed = args
    return ellipse_run("paper_fig5", {"autopilot.estimator": estimator, "duration_s": duration_s, "seed": seed})
