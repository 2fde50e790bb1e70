"""Fuzz the flight-log reader: bytes as an MCAP file through ``cuv_hil.log.reader.open_log``
(``scan``), its summary, every message decoded (``messages(allow_damaged=True)``), and
``cuv_hil.log.recover.recover`` into a fresh file.

Property: results, or the documented UserErrors (LogFormatError, DamagedLogError,
ForeignLogError), nothing else, no hang.

    .venv/bin/python tools/fuzz/mcap_reader.py -atheris_runs=20000
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=["cuv_hil", "mcap"]):
    from cuv_hil.errors import UserError
    from cuv_hil.log.reader import open_log
    from cuv_hil.log.recover import recover

_DIR = tempfile.TemporaryDirectory()
PATH = Path(_DIR.name) / "flight.mcap"
OUT = Path(_DIR.name) / "recovered.mcap"


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    try:
        log = open_log(PATH)
        log.summary()
        for _ in log.messages(allow_damaged=True):
            pass
    except UserError:
        pass
    OUT.unlink(missing_ok=True)
    try:
        recover(PATH, OUT)
    except UserError:
        pass


if __name__ == "__main__":
    harness.main("mcap_reader", test_one_input)
