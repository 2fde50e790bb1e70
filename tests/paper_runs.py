"""The HIL runs the paper tests share, run once per session, all at once in worker processes.

The quick experiments (``cuv-hil paper all --quick``: fewer seeds, shorter runs) and the
noise-free point-to-point run of the closed-loop tests; about 500 s of simulated time.
"""

from __future__ import annotations

import functools
import multiprocessing
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from cuv_hil.analysis.paper.runner import run_experiments

QUICK = ("fig4", "fig5", "fig7")
OUT = Path(tempfile.mkdtemp(prefix="cuv-hil-paper-tests-"))


def point_clean(duration_s: float = 100.0) -> dict:
    """Origin → (−30, −30) at 2 m, EKF, noise-free sensors."""
    from cuv_hil.analysis.paper import fig7
    from cuv_hil.analysis.paper.hil_trace import CONFIGS, run_traced, scenario
    from cuv_hil.config import load
    from cuv_hil.plant.sensor_params import SensorParams
    from cuv_hil.analysis.paper import metrics

    config = scenario("paper_fig7", {"duration_s": duration_s})
    config = config.model_copy(update={"sensors": load(CONFIGS / "sensors" / "perfect.yaml", SensorParams)})
    trace = run_traced(config)
    a = trace.arrays()
    return {"t_s": a["t_s"], "truth": a["truth"], "summary": trace.summary,
            "metrics": metrics.point_to_point(a["t_s"], a["truth"][:, :2], fig7.START_NE, (-30.0, -30.0),
                                              a["thrust_n"][:, :2])}


@functools.lru_cache(maxsize=1)
def results() -> dict:
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as side:
        point = side.submit(point_clean)
        quick = run_experiments(QUICK, OUT, quick=True, jobs=3)
        return {"quick": quick, "point_clean": point.result(), "out": OUT}


def point_clean_result() -> dict:
    return results()["point_clean"]
