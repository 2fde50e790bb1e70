"""`cuv-hil bench sensors` runs and reports every figure (no wall-clock assertion: the machine is shared)."""

from __future__ import annotations

import argparse

import pytest

from cuv_hil.analysis.benchmarks import sensors
from cuv_hil.config import ConfigError


def test_bench_sensors_reports_every_row():
    seen: list[str] = []
    rows = sensors.run(argparse.Namespace(sensors=str(sensors.DEFAULT_CONFIG), steps=200), seen.append)
    names = [r.name for r in rows]
    assert names == [
        "sample(), nothing due",
        *(f"{n} sample (due every call)" for n in ("imu", "mag", "pressure", "dvl", "gps")),
        "sensors per 1 ms step (amortised)",
    ]
    assert all(r.value > 0 for r in rows)
    assert [r.unit for r in rows] == ["ns"] + ["us"] * 6
    assert [r.target for r in rows if r.target] == ["<= 3x floor", "<= 40x floor"]
    assert seen


def test_bench_sensors_bad_options_are_one_line_errors(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="cuv-hil bench sensors")
    sensors.add_arguments(parser)
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(["--steps", "0"])
    assert exit_info.value.code == 2
    assert "--steps 0: must be between 1 and 1000000" in capsys.readouterr().err
    bad = tmp_path / "s.yaml"
    bad.write_text("gravity_mps2: -1\n")
    with pytest.raises(ConfigError, match=r"s\.yaml: gravity_mps2 = -1: must be > 0"):
        sensors.run(parser.parse_args(["--sensors", str(bad)]), lambda text: None)
