"""`cuv-hil bench ekf`: its rows and its bad-input path (times are measured, never asserted)."""

from __future__ import annotations

import json

from cuv_hil.cli import main


def test_bench_ekf_json_rows(capsys):
    # GIVEN the default navigation config WHEN the EKF benchmark runs THEN it reports both filters
    # and the two targets it judges (whether the machine met them is not a test's business)
    main(["bench", "ekf", "--json", "--min-time", "0.005", "--step-flight-s", "1"])
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["ekf"]}
    assert {"bare filterpy predict", "bare filterpy update (dim_z=4)", "ours: predict"} <= set(rows)
    judged = [r for r in rows.values() if r["ok"] is not None]
    assert len(judged) == 3 and all(r["unit"] == "us" and r["value"] > 0 for r in rows.values())
    assert sum("x bare" in r["note"] for r in judged) == 2
    # AND the autopilot's step over a replayed flight, per part, judged against the 40 us of a 100x replay
    parts = [r for name, r in rows.items() if name.startswith("step part: ")]
    assert len(parts) == 5 and rows["autopilot step per tick (decode .. outputs)"]["target"] == "<= 40 us"


def test_bench_ekf_bad_config_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "nav.yaml"
    bad.write_text("ekf: {initial_state: [0, 0]}\n")
    assert main(["bench", "ekf", "--navigation", str(bad)]) == 2
    error = capsys.readouterr().err.splitlines()[-1]  # after the group's progress line
    assert str(bad) in error and "ekf.initial_state" in error
    assert main(["bench", "ekf", "--navigation", str(tmp_path / "missing.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err.splitlines()[-1]
    assert main(["bench", "ekf", "--min-time", "0"]) == 2
    assert "--min-time 0: must be between 0 and 60 s" in capsys.readouterr().err
    assert main(["bench", "ekf", "--step-flight-s", "-1"]) == 2
    assert "--step-flight-s -1: must be between 0 and 600 s" in capsys.readouterr().err
