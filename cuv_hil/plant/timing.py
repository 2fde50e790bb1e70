"""Real-time tick accounting: period jitter and missed deadlines, summarised at the end."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TickTiming:
    """Fed one (start, end) wall time per tick by the real-time loop; owns the statistics."""

    tick_ns: int
    periods_ns: list[int] = field(default_factory=list)
    missed: int = 0
    _last_start_ns: int | None = None

    def record(self, start_ns: int, end_ns: int, deadline_ns: int) -> None:
        if self._last_start_ns is not None:
            self.periods_ns.append(start_ns - self._last_start_ns)
        self._last_start_ns = start_ns
        if end_ns > deadline_ns + self.tick_ns:  # the work ran into the next tick's slot
            self.missed += 1

    def summary(self) -> dict[str, float | int]:
        if not self.periods_ns:
            return {"ticks": 0, "missed_deadlines": self.missed}
        jitter_us = np.abs(np.asarray(self.periods_ns, dtype=np.float64) - self.tick_ns) / 1e3
        return {
            "ticks": len(self.periods_ns) + 1,
            "period_mean_us": float(np.mean(self.periods_ns)) / 1e3,
            "jitter_p50_us": float(np.percentile(jitter_us, 50)),
            "jitter_p99_us": float(np.percentile(jitter_us, 99)),
            "jitter_max_us": float(np.max(jitter_us)),
            "missed_deadlines": self.missed,
        }
