"""Repair a damaged segment (a process killed mid-flight, a truncated copy) into a clean file.

The damaged file is indexed by the damage-tolerant scan; everything readable -- chunks up
to the damage and any intact chunk after a corrupted one, metadata, attachments -- is
written to a new, indexed file. The input is never modified.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from cuv_hil.log.merge import write_combined
from cuv_hil.log.reader import open_log
from cuv_hil.log.scan import Damage, Progress


@dataclass(frozen=True)
class RecoverReport:
    in_path: str
    out_path: str
    messages_saved: int
    per_topic: dict[str, int]
    damage: tuple[Damage, ...]  # empty: the input was already clean

    @property
    def damage_offset(self) -> int | None:
        """Byte of the input where the damage began (None if there was none)."""
        return self.damage[0].offset if self.damage else None


def recover(
    in_path: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    progress: Progress | None = None,
    overwrite: bool = False,
) -> RecoverReport:
    log = open_log(in_path)
    report = write_combined(
        [log], out_path, progress=progress, overwrite=overwrite, note=("cuv-hil.recover", {"recovered_from": str(Path(in_path))})
    )
    return RecoverReport(str(in_path), str(out_path), report.messages, report.per_topic, log.damage)
