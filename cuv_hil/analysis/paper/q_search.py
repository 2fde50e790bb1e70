"""The search for a Q that makes the EKF consistent on the consistency study's run (docs/paper.md).

Every candidate is a diagonal Q (per 4 ms step, as eq. 28) run on the same streams as
``consistency`` (Fig. 3's open-loop run, seeds 1..N, the start drawn from P₀), judged as there:
the average NEES against its 95 % band and each state's mean eᵢ²/Pᵢᵢ against its own band
(below: too cautious in that state, above: over-confident). ``CANDIDATES`` is the search as it
was run, in order; its outcome is ``configs/autopilot/ekf_nees_q.yaml``, checked over 50 seeds by
``consistency``. (The run whose numbers docs/paper.md gives drew each candidate's start apart;
this code draws one start per seed for all of them, so its numbers differ within the seeds' scatter.)

    python -m cuv_hil.analysis.paper.q_search [--seeds N] [--duration S] [--jobs J]
"""

from __future__ import annotations

import argparse
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from cuv_hil.analysis.paper import consistency
from cuv_hil.autopilot.params import NavigationParams

Six = tuple[float, float, float, float, float, float]
PAPER_Q: Six = (1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-5)  # eq. (28), ekf_paper.yaml
TUNED_Q: Six = (1e-6, 1e-5, 1e-6, 1e-6, 1e-7, 1e-4)  # ekf_tuned_q.yaml

CANDIDATES: dict[str, Six] = {
    # stage 1: eq. (28)'s Q scaled as a whole, and ekf_tuned_q.yaml
    **{f"eq. (28) × {s:g}": tuple(v * s for v in PAPER_Q) for s in (1.0, 1e-2, 1e-4, 1e-6)},
    "tuned_q.yaml": TUNED_Q,
    # stage 2: per state (ψ, ψ̇, x, y, u, u̇): ψ and ψ̇ far down (stage 1: ≈ 0.5 at any scale), u̇ kept able to
    # follow Fig. 3's start (stage 1: at 1e-9 it cannot), u and the positions small
    "c1": (0.0, 0.0, 1e-9, 1e-9, 1e-9, 1e-4),
    "c2": (1e-12, 1e-14, 1e-9, 1e-9, 1e-9, 1e-4),
    "c3": (1e-11, 1e-13, 1e-9, 1e-9, 1e-9, 1e-5),
    "c4": (1e-12, 1e-14, 1e-9, 1e-9, 1e-8, 1e-5),
    "c5": (1e-12, 1e-14, 1e-9, 1e-9, 1e-9, 1e-6),
    "c6": (1e-12, 1e-14, 0.0, 0.0, 1e-9, 1e-4),
    # the outcome: ekf_tuned_q.yaml with only ψ and ψ̇ changed, to c2's (ekf_nees_q.yaml)
    "nees_q.yaml": (1e-12, 1e-14, *TUNED_Q[2:]),
}


def with_q(nav: NavigationParams, q: Six) -> NavigationParams:
    return nav.model_copy(update={"ekf": nav.ekf.model_copy(update={"process_noise_diag": tuple(q)})})


def evaluate(candidates: dict[str, Six], seeds: list[int], duration_s: float, mapper=map) -> dict[str, dict]:
    """{candidate: consistency.summarise numbers} with the start drawn from P₀."""
    names = list(candidates)
    nees = np.stack(list(mapper(_one, [(s, duration_s, [candidates[n] for n in names]) for s in seeds])))
    t_s = np.arange(nees.shape[-1]) * consistency.SAMPLE_EVERY * 0.004
    band = consistency.bounds_95(len(seeds), len(consistency.STATES))
    return {name: consistency.summarise(nees[:, i], t_s, band) for i, name in enumerate(names)}


def _one(args: tuple[int, float, list[Six]]) -> np.ndarray:
    seed, duration_s, qs = args
    nav = consistency.navigation("eq. (28) Q")
    return consistency.nees_one_seed(seed, duration_s, [with_q(nav, q) for q in qs], [True] * len(qs))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--duration", type=float, default=30.0, metavar="S")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    seeds = list(range(1, args.seeds + 1))
    with ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = evaluate(CANDIDATES, seeds, args.duration, pool.map)
    lo, hi = consistency.bounds_95(len(seeds), len(consistency.STATES))
    slo, shi = consistency.bounds_95(len(seeds), 1)
    print(f"{len(seeds)} seeds × {args.duration:g} s, start drawn from P₀; ANEES band {lo:.2f}–{hi:.2f}, "
          f"per state {slo:.2f}–{shi:.2f}")
    for name, r in results.items():
        states = " ".join(f"{s} {v:.2f}" for s, v in r["mean_normalised_error_per_state"].items())
        print(f"{name:44s} ANEES {r['mean_anees']:6.2f}  inside {100 * r['fraction_inside_bounds']:3.0f} %  {states}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
