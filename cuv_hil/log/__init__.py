"""cuv_hil.log: flight logs in MCAP (see docs/logging.md).

Record with :class:`Recorder` (one segment per process, ``segment_path``), look with
:func:`open_log`, combine with :func:`merge` at the end of a run, repair with :func:`recover`.
This package imports nothing of plant, autopilot, esc, mission or analysis: everyone logs.
"""

from cuv_hil.log.merge import MergeReport, merge, segment_path
from cuv_hil.log.reader import FlightLog, LogMessage, LogSummary, open_log
from cuv_hil.log.recorder import Recorder, RecorderStats, run_metadata
from cuv_hil.log.recover import RecoverReport, recover

__all__ = [
    "FlightLog",
    "LogMessage",
    "LogSummary",
    "MergeReport",
    "Recorder",
    "RecorderStats",
    "RecoverReport",
    "merge",
    "open_log",
    "recover",
    "run_metadata",
    "segment_path",
]
