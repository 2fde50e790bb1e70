"""Real-time tick accounting (period jitter, missed deadlines) and the loop's quiet heap.

:class:`TickTiming` keeps its statistics in fixed memory: a histogram of the period
jitter (0.1 us bins below 2 ms, 100 us bins up to 2 s, longer ones in the last bin; the
maximum is exact), so a soak of hours does not grow the process (a list of every period
grew ~40 bytes a tick, 18 MB in 30 minutes at 250 Hz).

:func:`frozen_heap` keeps Python's cyclic garbage collector from stopping the loop: a
full (generation 2) collection walks every object the process made at start-up (pydantic
models, numpy, pymavlink's dialect: hundreds of thousands) and took 85 ms in a real-time
plant, 21 missed deadlines at 250 Hz (``tools/soak_stalls.py`` found it). Collected once
and frozen before the loop, those objects are never walked again; the young generations
the loop itself fills are still collected as usual (under 1.5 ms each).
"""

from __future__ import annotations

import gc
from array import array
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

_FINE_NS = 100  # bin width below _FINE_LIMIT_NS
_FINE_LIMIT_NS = 2_000_000
_COARSE_NS = 100_000  # bin width from _FINE_LIMIT_NS to _COARSE_LIMIT_NS
_COARSE_LIMIT_NS = 2_000_000_000
_FINE_BINS = _FINE_LIMIT_NS // _FINE_NS
_BINS = _FINE_BINS + (_COARSE_LIMIT_NS - _FINE_LIMIT_NS) // _COARSE_NS + 1  # + the overflow bin
_MISSES_KEPT = 32  # the simulated times of the first missed deadlines, for the summary


def _bin(jitter_ns: int) -> int:
    if jitter_ns < _FINE_LIMIT_NS:
        return jitter_ns // _FINE_NS
    return min(_FINE_BINS + (jitter_ns - _FINE_LIMIT_NS) // _COARSE_NS, _BINS - 1)


def _bin_centres_us() -> np.ndarray:
    fine = (np.arange(_FINE_BINS) + 0.5) * _FINE_NS
    coarse = _FINE_LIMIT_NS + (np.arange(_BINS - _FINE_BINS) + 0.5) * _COARSE_NS
    return np.concatenate([fine, coarse]) / 1e3


@dataclass
class TickTiming:
    """Fed one (start, end) wall time per tick by the real-time loop; owns the statistics."""

    tick_ns: int
    missed: int = 0
    periods: int = 0
    max_jitter_ns: int = 0
    missed_at_ns: list[int] = field(default_factory=list)  # deadlines of the first misses
    _period_sum_ns: int = 0
    _last_start_ns: int | None = None
    # every bin touched now (a zeroed bytes object is copied in), so the histogram never grows the process
    _counts: array = field(default_factory=lambda: array("q", bytes(8 * _BINS)))

    def record(self, start_ns: int, end_ns: int, deadline_ns: int) -> None:
        if self._last_start_ns is not None:
            period_ns = start_ns - self._last_start_ns
            jitter_ns = abs(period_ns - self.tick_ns)
            self._counts[_bin(jitter_ns)] += 1
            self._period_sum_ns += period_ns
            self.periods += 1
            if jitter_ns > self.max_jitter_ns:
                self.max_jitter_ns = jitter_ns
        self._last_start_ns = start_ns
        if end_ns > deadline_ns + self.tick_ns:  # the work ran into the next tick's slot
            self.missed += 1
            if len(self.missed_at_ns) < _MISSES_KEPT:
                self.missed_at_ns.append(deadline_ns)

    def percentile_us(self, q: float) -> float:
        """The ``q``-th percentile of the jitter (nearest rank, to the bin's centre)."""
        counts = np.frombuffer(self._counts, dtype=np.int64)
        rank = max(1, int(np.ceil(q / 100.0 * self.periods)))
        index = int(np.searchsorted(np.cumsum(counts), rank))
        return min(float(_bin_centres_us()[index]), self.max_jitter_ns / 1e3)

    def summary(self) -> dict:
        if not self.periods:
            return {"ticks": 0, "missed_deadlines": self.missed}
        return {
            "ticks": self.periods + 1,
            "period_mean_us": self._period_sum_ns / self.periods / 1e3,
            "jitter_p50_us": self.percentile_us(50),
            "jitter_p99_us": self.percentile_us(99),
            "jitter_max_us": self.max_jitter_ns / 1e3,
            "missed_deadlines": self.missed,
            "missed_at_s": [t / 1e9 for t in self.missed_at_ns],
        }


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Collect once, then keep every object alive now out of the collector's walks.

    For the time of a real-time loop, after its start-up (the objects made later are
    collected as usual). Undone on exit, so a caller that builds more afterwards is not
    left with a frozen heap.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
