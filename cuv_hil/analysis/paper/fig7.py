"""Fig. 6/7: origin → (−30, −30) and hold, with the EKF (eq. 28's Q and the tuned Q) and without.

``configs/scenarios/paper_fig7.yaml``. Numbers on the TRUE path: control effort (total variation
of HL/HR and ∫(HL² + HR²)dt), overshoot past the target along the line from the start, settling
time into 1 m (staying), time spent within 1 m, final error. The paper's claim is judged on the
paper's filter (eq. 28's Q); the tuned Q is shown beside it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import metrics, plotting
from cuv_hil.analysis.paper.hil_trace import TUNED_Q, run_traced, scenario, with_navigation

VARIANTS = {"with EKF": ("ekf", False), "without EKF (raw)": ("raw", False), "with EKF, tuned Q": ("ekf", True)}
START_NE = (0.0, 0.0)
DURATION_S = 180.0  # s; *assumed*: the ~42 m run at ≤ 0.55 m/s (~80 s) and the settling after it
OTHER_SEEDS = (2, 3)  # full runs only: the claim is judged on seed 1, and checked on these with and without the EKF


def point_run(estimator: str, tuned_q: bool, duration_s: float, seed: int) -> dict:
    config = scenario("paper_fig7", {"autopilot.estimator": estimator, "duration_s": duration_s, "seed": seed})
    if tuned_q:
        config = with_navigation(config, TUNED_Q)
    trace = run_traced(config)
    arr = trace.arrays()
    ref = config.autopilot.reference
    numbers = metrics.point_to_point(arr["t_s"], arr["truth"][:, :2], START_NE, (ref.north_m, ref.east_m),
                                     arr["thrust_n"][:, :2])
    return {"t_s": arr["t_s"], "truth_ne": arr["truth"][:, :2], "thrust_n": arr["thrust_n"][:, :2],
            "target_ne": (ref.north_m, ref.east_m), "metrics": numbers}


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map, seed: int = 1) -> dict:
    # quick drops the tuned-Q run only: the claim's "faster settling" needs the whole approach (at
    # 90 s neither run had settled, at 180 s the EKF's has), so the tests judge what the full run does
    duration_s = DURATION_S
    variants = {k: v for k, v in VARIANTS.items() if not (quick and v[1])}
    pairs = {"with EKF": VARIANTS["with EKF"], "without EKF (raw)": VARIANTS["without EKF (raw)"]}
    others = [(s, k) for s in (() if quick else OTHER_SEEDS) for k in pairs]
    progress("fig7: " + ", ".join(variants) + (f"; seeds {', '.join(map(str, OTHER_SEEDS))} too" if others else ""))
    jobs = [(*v, duration_s, seed) for v in variants.values()] + [(*pairs[k], duration_s, s) for s, k in others]
    done = list(mapper(_one, jobs))  # one map: every run in the pool at once
    runs = dict(zip(variants, done[:len(variants)]))
    other_runs: dict[int, dict] = {}
    for (s, k), r in zip(others, done[len(variants):]):
        other_runs.setdefault(s, {})[k] = r["metrics"]
    target = runs["with EKF"]["target_ne"]
    plotting.paths(out_dir / "fig7_paths.png", "Fig. 7: origin → (−30, −30), true paths",
                   {k: r["truth_ne"] for k, r in runs.items()}, target=target)
    plotting.thrusters(out_dir / "fig6_thrusters.png", {k: (r["t_s"], r["thrust_n"]) for k, r in runs.items()})
    plotting.series(out_dir / "fig7_distance.png", "distance to the target (true)", "m",
                    {k: (r["t_s"], np.hypot(*(r["truth_ne"] - np.asarray(target)).T)) for k, r in runs.items()},
                    hline=metrics.SETTLE_RADIUS_M)
    parts = metrics.verdict_fig7(runs["with EKF"]["metrics"], runs["without EKF (raw)"]["metrics"])
    out = {
        "seed": seed,
        "duration_s": duration_s,
        "runs": {k: r["metrics"] for k, r in runs.items()},
        "verdict_parts": parts,
        "verdict": all(parts.values()),
        "figures": ["fig7_paths.png", "fig6_thrusters.png", "fig7_distance.png"],
    }
    if other_runs:
        out["other_seeds"] = {}
        for s, by_name in other_runs.items():
            p = metrics.verdict_fig7(by_name["with EKF"], by_name["without EKF (raw)"])
            out["other_seeds"][str(s)] = {"runs": by_name, "verdict_parts": p, "verdict": all(p.values())}
    return out


def _one(args: tuple[str, bool, float, int]) -> dict:
    return point_run(*args)
