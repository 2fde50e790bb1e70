"""Run several experiments at once: each in a thread, their HIL runs in one pool of worker processes."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from cuv_hil.analysis.paper.report import experiment

ProgressFactory = Callable[[str], Callable[[str], None]]  # experiment name → its progress callback


def run_experiments(names: tuple[str, ...], out: Path, *, quick: bool, jobs: int,
                    progress: ProgressFactory = lambda name: (lambda text: None),
                    done: Callable[[str, dict], None] = lambda name, result: None) -> dict[str, dict]:
    """{name: metrics}; ``done(name, metrics)`` as each finishes (the caller saves it at once)."""
    results: dict[str, dict] = {}
    # spawn, not fork: the pool's workers start from the experiments' threads, and a fork while
    # another thread holds a lock (import, logging, allocator) can leave the child waiting forever
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        def one(name: str) -> None:
            result = experiment(name).run(out, quick=quick, progress=progress(name), mapper=pool.map)
            results[name] = result
            done(name, result)

        with ThreadPoolExecutor(max_workers=len(names)) as threads:
            for future in [threads.submit(one, n) for n in names]:
                future.result()
    return results
