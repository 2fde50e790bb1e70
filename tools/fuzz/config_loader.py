"""Fuzz the config loader: YAML bytes as a run config file (``cuv_hil.config.load`` with
``cuv_hil.system.RunConfig``, the shipped model), in a directory that also holds the
shipped part files (``vehicle/canterbury.yaml``, ...), so includes resolve as they do
for ``configs/default.yaml``.

Property: a valid model or ConfigError/UserError (one line), nothing else, no hang.

    .venv/bin/python tools/fuzz/config_loader.py -atheris_runs=20000
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=["cuv_hil"]):
    from cuv_hil.config import load
    from cuv_hil.errors import UserError
    from cuv_hil.system import RunConfig

_DIR = tempfile.TemporaryDirectory()
DIR = Path(_DIR.name)
for part in (harness.ROOT / "configs").iterdir():
    if part.is_dir():
        (DIR / part.name).symlink_to(part)
PATH = DIR / "run.yaml"


def test_one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    try:
        load(PATH, RunConfig)
    except UserError as exc:  # ConfigError is one
        if "\n" in str(exc):
            raise AssertionError(f"a config error of more than one line: {exc!r}") from None


if __name__ == "__main__":
    harness.main("config_loader", test_one_input)
