"""Flight-log parameters (the ``log:`` part of a run config; defaults in ``configs/log.yaml``)."""

from __future__ import annotations

from pydantic import Field

from cuv_hil.config import Model


class LogParams(Model):
    flush_period_s: float = Field(default=1.0, gt=0, le=60)  # durability window of a killed process
    chunk_size_bytes: int = Field(default=1 << 20, ge=4096)  # a chunk also closes at this many pending bytes

    def recorder_options(self) -> dict[str, int]:
        """Keyword arguments for :class:`cuv_hil.log.recorder.Recorder`."""
        return {"flush_period_ns": round(self.flush_period_s * 1e9), "chunk_size": self.chunk_size_bytes}
