"""cuv-hil replay: a logged flight's HIL input through a fresh autopilot, compared with the log."""

from __future__ import annotations

import json
import shutil

import pytest

from cuv_hil.cli import main
from cuv_hil.config import with_overrides
from cuv_hil.errors import UserError
from cuv_hil.launch import run_single_process
from cuv_hil.log import open_log
from cuv_hil.mission.replay import replay
from cuv_hil.system import load_run_config

pytestmark = pytest.mark.timeout(120)
HEADING_SIGMA = "autopilot.navigation.ekf.channels.heading.sigma"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    log = tmp_path_factory.mktemp("replay") / "flight.mcap"
    config = with_overrides(load_run_config(), {"duration_s": 2.0})
    result = run_single_process(config, should_stop=lambda: False, log_path=str(log))
    assert result["ok"]
    return log


def test_same_code_and_parameters_give_identical_outputs(flight):
    # WHEN the flight is replayed with its own config
    result = replay(str(flight))
    # THEN every answer is byte-identical, and so is every estimate
    assert result["identical"] and result["outputs"]["identical"] and result["estimate"]["identical"]
    assert result["outputs"]["logged"] == result["outputs"]["replayed"] == result["datagrams"] > 400
    assert result["effort_n2s"]["logged"] == result["effort_n2s"]["replayed"]
    assert result["damaged"] is None


def test_a_changed_ekf_noise_changes_the_estimate_and_the_comparison_says_so(flight, tmp_path):
    # GIVEN a much larger heading noise than the logged config's
    sigma = load_run_config().autopilot.navigation.ekf.channels.heading.sigma
    out = tmp_path / "replayed.mcap"
    # WHEN replayed with it
    result = replay(str(flight), overrides={HEADING_SIGMA: sigma * 20}, out=str(out))
    # THEN the estimate differs, its error against the logged truth is reported for both
    assert not result["identical"] and not result["estimate"]["identical"]
    logged, replayed = result["estimate"]["logged"], result["estimate"]["replayed"]
    assert logged["samples"] == replayed["samples"] > 400
    assert logged["heading_rms_deg"] != replayed["heading_rms_deg"]
    # AND the new log holds the replayed autopilot's estimates, one per step
    counts = {t.topic: t.count for t in open_log(out).summary().topics}
    assert counts["/autopilot/estimate"] == replayed["samples"]


def test_cli_replay_json_and_bad_param(flight, tmp_path, capsys):
    assert main(["replay", str(flight), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["identical"] is True
    assert main(["replay", str(flight), "--param", "autopilot.no_such=1", "--out", str(tmp_path / "x.mcap")]) == 2
    assert "no_such" in capsys.readouterr().err
    assert main(["replay", str(flight), "--param", "novalue"]) == 2
    assert main(["replay", str(flight), "--speed", "0"]) == 2


def test_truncated_log_replays_what_is_readable_and_says_so(flight, tmp_path):
    # GIVEN the log cut in the middle (a killed run)
    cut = tmp_path / "cut.mcap"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    # WHEN replayed
    result = replay(str(cut))
    # THEN the readable part replays identically and the damage is named
    assert result["damaged"] and "damaged at byte" in result["damaged"]
    assert 0 < result["datagrams"] < replay(str(flight))["datagrams"]
    assert result["outputs"]["identical"] and result["estimate"]["identical"]


def test_garbage_and_foreign_files_are_one_line_errors(tmp_path, capsys):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    with pytest.raises(UserError):
        replay(str(garbage))
    assert main(["replay", str(garbage)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err
    # a valid log without the autopilot's HIL bytes
    from cuv_hil.clock import SimClock
    from cuv_hil.log import Recorder

    other = tmp_path / "other.mcap"
    with Recorder(other, metadata={"segment": "x"}, clock=SimClock()) as rec:
        rec.write("/plant/truth", 0, {"eta": [0.0] * 6})
    with pytest.raises(UserError, match="nothing to replay"):
        replay(str(other))


def test_missing_file(tmp_path):
    with pytest.raises(UserError):
        replay(str(tmp_path / "missing.mcap"))
    shutil.rmtree(tmp_path, ignore_errors=True)
