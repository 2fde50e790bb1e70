"""The command line: fast help, one-line errors with exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cuv_hil.cli import main


def test_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for command in ("run", "bench", "model", "log", "esc"):
        assert command in out


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["no-such-command"], "invalid choice"),
        (["bench", "no-such-group"], "unknown group 'no-such-group'"),
        (["bench", "sensors", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_mistakes_get_one_line_and_exit_2(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err and "Traceback" not in err


def test_building_the_parser_does_not_import_the_estimator():
    """`cuv-hil --help` must not pay filterpy/scipy's seconds-long import."""
    code = "import sys, cuv_hil.cli as c; c.build_parser(); print('filterpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"


def test_demo_config_flies_a_waypoint_mission_in_auto():
    from cuv_hil.autopilot.modes import Mode
    from cuv_hil.system import load_demo_config

    config = load_demo_config()
    assert config.autopilot.reference.kind == "waypoints" and len(config.autopilot.reference.waypoints) == 4
    assert config.autopilot.mode_schedule[0].mode == Mode.AUTO.name and config.autopilot.manual.profile == ()
