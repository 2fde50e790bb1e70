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


def names() -> list[str]:
    """The benchmark groups, found without importing them (their imports are heavy)."""
    return sorted(info.name for info in pkgutil.iter_modules(__path__) if not info.name.startswith("_"))


def help_line(name: str) -> str:
    """A group's ``HELP`` string, read from its source so ``--help`` stays fast."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(__file__).with_name(f"{name}.py")).read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "HELP" for t in node.targets):
            if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                return node.value.value
    return ast.get_docstring(tree) or name


def load(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")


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
