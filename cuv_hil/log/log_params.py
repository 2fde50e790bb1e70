"""Flight-log parameters (the ``log:`` part of a run config; defaults in ``configs/log.yaml``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from cuv_hil.config import Model


class LogParams(Model):
    flush_period_s: float = Field(default=1.0, gt=0, le=60)  # durability window of a killed process
    chunk_size_bytes: int = Field(default=1 << 20, ge=4096)  # a chunk also closes at this many pending bytes
    # a process's segment while it flies; the flight log it is finished into is always zstd.
    # auto: none in lockstep (the loop is CPU-bound: zstd was a third of the log's instructions
    # a tick), zstd in real time (a tick has CPU to spare; hours of flight stay small on disk)
    segment_compression: Literal["auto", "zstd", "none"] = "auto"

    def recorder_options(self, timing: str = "lockstep") -> dict[str, int | None]:
        """Keyword arguments for :class:`cuv_hil.log.recorder.Recorder` in a run of ``timing``."""
        options: dict[str, int | None] = {"flush_period_ns": round(self.flush_period_s * 1e9), "chunk_size": self.chunk_size_bytes}
        if self.segment_compression == "none" or (self.segment_compression == "auto" and timing == "lockstep"):
            options["zstd_level"] = None  # the recorder's own level otherwise
        return options
