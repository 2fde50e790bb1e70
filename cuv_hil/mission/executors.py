"""Where a campaign's runs execute: a local process pool (default) or an existing Dask cluster.

Both take picklable jobs (a top-level function and its arguments) and yield results as they
complete; the campaign sorts them by run index, so the results table does not depend on the
executor or on completion order. A job that raises, or whose worker dies, comes back as the
exception, for the campaign to record as a failed run. With Dask the workers must reach the
output folder (failed runs' flight logs are written there): same host, or a shared file system.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Iterator, Sequence

from cuv_hil.errors import UserError

Job = tuple[Callable[..., Any], tuple]


def _own_session() -> None:  # a pool worker's initializer
    """Its own session, hence its own scheduling group under Linux's autogroup, and gone with its parent."""
    import ctypes
    import signal

    os.setsid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class LocalPool:
    """``workers`` processes (default: all cores), started fresh (spawn: no forked sockets or threads).

    With Linux's autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``), every
    process of a terminal session shares one fair share of the CPU: on a host loaded by other
    sessions, a second worker then adds no CPU at all (measured: 2 workers at 11 % busy each,
    1 worker at 21 %). ``own_sessions=True`` puts each worker in a session of its own, so
    that each competes as the other sessions' jobs do; it makes no difference on an idle host.
    """

    def __init__(self, workers: int | None = None, *, own_sessions: bool = False) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.own_sessions = own_sessions
        self.description = f"local process pool, {self.workers} workers" + (", own sessions" if own_sessions else "")

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[int, Any]]:
        """(job index, result or the exception it raised), in completion order."""
        with ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_own_session if self.own_sessions else None) as pool:
            futures = {pool.submit(fn, *args): i for i, (fn, args) in enumerate(jobs)}
            for future in as_completed(futures):
                exc = future.exception()
                yield futures[future], exc if exc is not None else future.result()

    def close(self) -> None:
        pass


class DaskCluster:
    """An existing ``dask.distributed`` scheduler (``tcp://HOST:8786``)."""

    def __init__(self, address: str, connect_timeout_s: float = 10.0) -> None:
        from dask.distributed import Client

        try:
            self.client = Client(address, timeout=connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"--scheduler {address}: cannot reach a Dask scheduler there ({exc})") from None
        workers = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"Dask cluster {address}, {workers} workers"

    def run(self, jobs: Sequence[Job]) -> Iterator[tuple[int, Any]]:
        from dask.distributed import as_completed as dask_completed

        futures = {self.client.submit(fn, *args, pure=False): i for i, (fn, args) in enumerate(jobs)}
        for future in dask_completed(futures):
            exc = future.exception()
            yield futures[future], exc if exc is not None else future.result()

    def close(self) -> None:
        self.client.close()


def make_executor(scheduler: str | None, workers: int | None):
    if scheduler is not None:
        if not scheduler.startswith(("tcp://", "tls://", "inproc://")):
            raise UserError(f"--scheduler {scheduler!r}: expected a Dask address such as tcp://HOST:8786")
        return DaskCluster(scheduler)
    if workers is not None and workers < 1:
        raise UserError(f"--workers {workers}: must be >= 1")
    return LocalPool(workers)
