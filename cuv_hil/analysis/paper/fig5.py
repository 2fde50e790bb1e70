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
OTHER_SEEDS = (2, 3)  # full runs only: the claim is judged on seed 1, and checked on these


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map, seed: int = 1) -> dict:
    duration_s = 110.0 if quick else 605.0  # quick: most of lap 1
    progress("fig5: " + ", ".join(VARIANTS))
    others = [(s, k) for s in (() if quick else OTHER_SEEDS) for k in VARIANTS]
    done = list(mapper(_one, [(est, duration_s, seed) for est in VARIANTS.values()]
                       + [(VARIANTS[k], duration_s, s) for s, k in others]))  # one map: every run in the pool at once
    runs = dict(zip(VARIANTS, done[:len(VARIANTS)]))
    plotting.paths(out_dir / "fig5_ellipse.png", "Fig. 5: ellipse, true paths",
                   {k: r["truth_ne"] for k, r in runs.items()}, reference=runs["with EKF"]["curve"])
    ekf, raw = runs["with EKF"], runs["without EKF (raw)"]
    out = {
        "seed": seed,
        "duration_s": duration_s,
        "rms_cross_track_per_lap_ekf_m": ekf["rms_cross_track_per_lap_m"],
        "rms_cross_track_per_lap_raw_m": raw["rms_cross_track_per_lap_m"],
        "rms_estimate_error_ekf_m": ekf["rms_estimate_error_m"],
        "rms_estimate_error_raw_m": raw["rms_estimate_error_m"],
        "verdict": metrics.verdict_fig5(ekf["rms_cross_track_per_lap_m"], raw["rms_cross_track_per_lap_m"]),
        "figures": ["fig5_ellipse.png"],
    }
    if others:
        out["other_seeds"] = other_seeds_metrics(others, done[len(VARIANTS):])
    return out


def other_seeds_metrics(others: list[tuple[int, str]], results: list[dict]) -> dict[str, dict]:
    """{seed: per-lap RMS cross-track with and without the EKF, and that seed's verdict}."""
    by_seed: dict[int, dict] = {}
    for (s, k), r in zip(others, results):
        by_seed.setdefault(s, {})[k] = r
    out = {}
    for s, r in by_seed.items():
        e, w = r["with EKF"], r["without EKF (raw)"]
        out[str(s)] = {"rms_cross_track_per_lap_ekf_m": e["rms_cross_track_per_lap_m"],
                       "rms_cross_track_per_lap_raw_m": w["rms_cross_track_per_lap_m"],
                       "rms_estimate_error_ekf_m": e["rms_estimate_error_m"],
                       "rms_estimate_error_raw_m": w["rms_estimate_error_m"],
                       "verdict": metrics.verdict_fig5(e["rms_cross_track_per_lap_m"], w["rms_cross_track_per_lap_m"])}
    return out


def _one(args: tuple[str, float, int]) -> dict:
    estimator, duration_s, seed = args
    return ellipse_run("paper_fig5", {"autopilot.estimator": estimator, "duration_s": duration_s, "seed": seed})
