"""White noise drawn from a Generator a block at a time.

One ``Generator.standard_normal`` call costs about as much as a whole IMU sample,
so each sensor draws thousands of normals at once and hands them out as plain
Python floats. The stream is a pure function of the Generator's seed: a block
holds a whole number of draws, so nothing is wasted or reordered at a refill.
"""

from __future__ import annotations

import numpy as np

# Small enough that a refill stays far inside one 4 ms real-time tick: a (1024, 9) block
# took 0.4 ms median and 2-6.6 ms when its ten thousand new floats set off a GC, and the
# sensors' refills fell on the same tick every 102.4 s; (128, 9) takes ~45 us at the same
# cost per draw. The stream is the same for any block size (the draws are row-major).
DRAWS_PER_BLOCK = 128


class NormalBlocks:
    """``take()`` returns ``per_draw`` fresh standard normals (a list of floats; do not keep or change it)."""

    __slots__ = ("_rng", "_per_draw", "_rows", "_next")

    def __init__(self, rng: np.random.Generator, per_draw: int) -> None:
        if per_draw < 1:
            raise ValueError(f"per_draw = {per_draw}: must be >= 1")
        self._rng = rng
        self._per_draw = per_draw
        self._rows: list[list[float]] = []
        self._next = DRAWS_PER_BLOCK  # the first take() draws the first block

    def take(self) -> list[float]:
        i = self._next
        if i >= DRAWS_PER_BLOCK:
            # Row-major: the rows in order are the Generator's plain stream, per_draw at a time.
            self._rows = self._rng.standard_normal((DRAWS_PER_BLOCK, self._per_draw)).tolist()
            i = 0
        self._next = i + 1
        return self._rows[i]
