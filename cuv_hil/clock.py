"""Clocks, injected into every loop so lockstep and real time run the same code.

Time inside the project is integer nanoseconds (``t_ns``). No library code reads
the wall clock directly: it is handed one of these.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int: ...


class SimClock:
    """Simulated time for lockstep: it moves only when the owner advances it."""

    def __init__(self, start_ns: int = 0) -> None:
        if start_ns < 0:
            raise ValueError("simulated time starts at or after 0 ns")
        self._t_ns = int(start_ns)

    def now_ns(self) -> int:
        return self._t_ns

    def advance(self, dt_ns: int) -> int:
        if dt_ns < 0:
            raise ValueError("simulated time never runs backwards")
        self._t_ns += int(dt_ns)
        return self._t_ns

    def set(self, t_ns: int) -> None:
        if t_ns < self._t_ns:
            raise ValueError(f"simulated time never runs backwards ({t_ns} < {self._t_ns})")
        self._t_ns = int(t_ns)


class MonotonicClock:
    """Real time from the OS monotonic clock, optionally scaled (``speed`` x real time).

    ``now_ns`` starts at 0 when the clock is made, so real-time runs carry
    simulated-looking timestamps too.
    """

    def __init__(self, speed: float = 1.0) -> None:
        if not speed > 0:
            raise ValueError("speed must be > 0")
        self.speed = float(speed)
        self._t0 = time.monotonic_ns()

    def now_ns(self) -> int:
        return int((time.monotonic_ns() - self._t0) * self.speed)

    def sleep_until_ns(self, t_ns: int) -> None:
        """Sleep until simulated ``t_ns``; coarse sleep, then a short spin for precision."""
        while True:
            remaining_ns = (t_ns - self.now_ns()) / self.speed
            if remaining_ns <= 0:
                return
            if remaining_ns > 1_500_000:
                time.sleep((remaining_ns - 1_000_000) / 1e9)
            elif remaining_ns > 200_000:
                time.sleep(0)


def wall_time_ns() -> int:
    """Wall-clock time, for log metadata and file names only, never for control."""
    return time.time_ns()
