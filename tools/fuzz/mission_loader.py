"""Fuzz the mission loaders: bytes as a mission file in each of its three forms — the YAML
mission (``cuv_hil.mission.mission_file.load_mission``), a QGroundControl ``.plan``
(``qgc_plan.load_plan``) and a MAVLink ``.waypoints`` list (``wpl.load_wpl``); the first
byte picks the form.

Property: a Mission or a UserError/ConfigError of one line, nothing else, no hang.

    .venv/bin/python tools/fuzz/mission_loader.py -atheris_runs=20000
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

with atheris.instrument_imports(include=harness.INSTRUMENTED):
    from cuv_hil.errors import UserError
    from cuv_hil.geo import GeoOrigin
    from cuv_hil.mission.mission_file import load_mission
    from cuv_hil.mission.qgc_plan import load_plan
    from cuv_hil.mission.wpl import load_wpl

_DIR = tempfile.TemporaryDirectory()
ORIGIN = GeoOrigin(-43.615, 172.730)
FORMS = (
    (Path(_DIR.name) / "mission.yaml", load_mission),
    (Path(_DIR.name) / "mission.plan", lambda p: load_plan(p, ORIGIN)),
    (Path(_DIR.name) / "mission.waypoints", lambda p: load_wpl(p, ORIGIN)),
)


def test_one_input(data: bytes) -> None:
    """Input: the form (first byte mod 3), then the file's bytes."""
    if not data:
        return
    path, load = FORMS[data[0] % len(FORMS)]
    path.write_bytes(data[1:])
    try:
        load(path)
    except UserError as exc:  # ConfigError is one
        if "\n" in str(exc):
            raise AssertionError(f"a mission error of more than one line: {exc!r}") from None


if __name__ == "__main__":
    harness.main("mission_loader", test_one_input)
