"""A rich progress bar for long steps (reading, replaying, plotting), on an interactive stderr only."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Callable, Iterator

Progress = Callable[[str, int, int], None]


@contextmanager
def progress_bar(enabled: bool = True) -> Iterator[Progress | None]:
    """Yields ``progress(step, done, total)`` (one bar per step), or None when not wanted."""
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    from rich.console import Console
    from rich.progress import Progress as Bar

    tasks: dict[str, int] = {}
    with Bar(console=Console(stderr=True), transient=True) as bar:

        def progress(step: str, done: int, total: int) -> None:
            if step not in tasks:
                tasks[step] = bar.add_task(step, total=total)
            bar.update(tasks[step], completed=done, total=total)

        yield progress
