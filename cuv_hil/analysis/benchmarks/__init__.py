"""Benchmarks behind the README's performance table.

Each module here is one benchmark group (``cuv-hil bench NAME``) and exposes:

- ``HELP``: one line for ``--help``;
- ``add_arguments(parser)`` (optional): its own options;
- ``run(args, progress) -> list[Row]``: the measurements, every ratio measured in the
  same run (the machine is shared and noisy, so a benchmark compares, it does not
  trust one absolute figure).

``progress(text)`` reports what is being measured (the CLI shows it).
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import asdict, dataclass
from types import ModuleType
from typing import Callable


@dataclass(frozen=True)
class Row:
    name: str  # what was measured
    value: float
    unit: str
    target: str = ""  # e.g. "<= 10 us" or "<= 4x floor"
    ok: bool | None = None  # None when the row has no target
    note: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


Progress = Callable[[str], None]


def groups() -> dict[str, ModuleType]:
    found: dict[str, ModuleType] = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "run"):
            found[info.name] = module
    return dict(sorted(found.items()))


def time_per_call_ns(fn: Callable[[], object], *, min_time_s: float = 0.3, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean time per call of ``fn`` in ns (the best run is the least disturbed)."""
    import time

    n = 1
    while True:  # calibrate a loop length that takes ~min_time_s / repeats
        t0 = time.perf_counter_ns()
        for _ in range(n):
            fn()
        dt = time.perf_counter_ns() - t0
        if dt > min_time_s * 1e9 / repeats or n >= 1 << 24:
            break
        n *= 2
    best = dt / n
    for _ in range(repeats - 1):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter_ns() - t0) / n)
    return best
