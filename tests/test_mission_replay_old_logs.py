"""Replaying a log older than a parameter: the parameters it predates take today's defaults, and
are named (``Flight.defaults_filled``, the CLI's note); a current log gets nothing filled.

The speed-limit work (867473b) added ``autopilot.navigation.control.speed_limit`` (required) and
``autopilot.navigation.guidance.speed_limit_mps`` (with a default in the model): logs recorded
before it lack both, as ``runs/20261217-183351.mcap`` on the build host did.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cuv_hil.config import with_overrides
from cuv_hil.errors import ConfigError
from cuv_hil.mission.replay import Flight, replay_config
from cuv_hil.system import RunConfig, load_run_config

pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parent.parent
SPEED_LIMIT_FIELDS = ["autopilot.navigation.guidance.speed_limit_mps", "autopilot.navigation.control.speed_limit"]


def _without(config: dict, dotted: list[str]) -> dict:
    old = json.loads(json.dumps(config))
    for name in dotted:
        *parents, leaf = name.split(".")
        node = old
        for part in parents:
            node = node[part]
        del node[leaf]
    return old


def test_a_log_from_before_the_speed_limit_names_both_fields_and_replays_todays_defaults():
    # GIVEN the config a pre-speed-limit build logged (both fields absent)
    today = load_run_config().model_dump(mode="json")
    flight = Flight(config=_without(today, SPEED_LIMIT_FIELDS))
    # WHEN its replay config is built THEN both are today's defaults, and both are named
    assert replay_config(flight).model_dump(mode="json") == today
    assert sorted(flight.defaults_filled) == sorted(SPEED_LIMIT_FIELDS)


def test_a_field_the_model_would_default_silently_is_named_too():
    # GIVEN a log lacking only guidance.speed_limit_mps, which the model itself defaults (0: no limit)
    today = load_run_config().model_dump(mode="json")
    flight = Flight(config=_without(today, SPEED_LIMIT_FIELDS[:1]))
    # WHEN replayed THEN the filled field is still named, not taken without a word
    assert replay_config(flight).model_dump(mode="json") == today
    assert flight.defaults_filled == SPEED_LIMIT_FIELDS[:1]


def test_a_section_that_may_be_absent_is_still_filled_field_by_field():
    # GIVEN a log whose GCS section (a model or None) predates its newest field
    today = load_run_config().model_dump(mode="json")
    newest = list(today["autopilot"]["gcs"])[-1]
    flight = Flight(config=_without(today, [f"autopilot.gcs.{newest}"]))
    # WHEN replayed THEN that field is today's default, and named
    assert replay_config(flight).model_dump(mode="json") == today
    assert flight.defaults_filled == [f"autopilot.gcs.{newest}"]


# every shipped run config (paper_decoder.yaml is a part the others include as autopilot.decoder)
SHIPPED = ["default", "demo", *sorted(p.stem for p in (ROOT / "configs/scenarios").glob("*.yaml") if p.stem != "paper_decoder")]


def _shipped(name: str) -> RunConfig:
    from cuv_hil.system import load_demo_config

    if name == "default":
        return load_run_config()
    if name == "demo":
        return load_demo_config()
    return load_run_config(ROOT / "configs/scenarios" / f"{name}.yaml")


@pytest.mark.parametrize("name", SHIPPED)
def test_a_current_log_gets_nothing_filled(name):
    # GIVEN the config a log of today's build carries, for every shipped run config (some with a
    # point or waypoint reference: a union, whose keys are the log's own, not missing ones)
    logged = _shipped(name).model_dump(mode="json")
    flight = Flight(config=logged)
    # WHEN replayed THEN it is the logged config, nothing filled or merged into it
    assert replay_config(flight).model_dump(mode="json") == logged
    assert flight.defaults_filled == []


def test_an_old_log_that_is_also_wrong_reports_its_own_error():
    # GIVEN an old log (speed limit absent) whose surge gains are garbage
    old = _without(load_run_config().model_dump(mode="json"), SPEED_LIMIT_FIELDS)
    old["autopilot"]["navigation"]["control"]["surge"] = "fast"
    # WHEN replayed THEN the error names the wrong field, not one of the filled ones
    with pytest.raises(ConfigError, match="surge"):
        replay_config(Flight(config=old))


def test_cli_replay_of_a_pre_speed_limit_log_says_which_defaults_it_used(tmp_path, capsys, monkeypatch):
    import cuv_hil.log.recorder as recorder
    from cuv_hil.cli import main
    from cuv_hil.launch import run_single_process

    # GIVEN a 2 s flight logged as a build before the speed limit logged it (its config lacks both fields)
    real = recorder.run_metadata

    def old_metadata(**kwargs):
        meta = real(**kwargs)
        meta["config"] = _without(meta["config"], SPEED_LIMIT_FIELDS)
        return meta

    monkeypatch.setattr(recorder, "run_metadata", old_metadata)
    log = tmp_path / "old.mcap"
    result = run_single_process(with_overrides(load_run_config(), {"duration_s": 2.0}), should_stop=lambda: False,
                                log_path=str(log))
    assert result["ok"]
    monkeypatch.setattr(recorder, "run_metadata", real)
    # WHEN it is replayed from the command line
    assert main(["replay", str(log)]) == 0
    out = capsys.readouterr().out
    # THEN the replay is identical (no limit commanded: the defaults change nothing here) and the note names both
    assert "IDENTICAL" in out
    note = next(line for line in out.splitlines() if line.startswith("note: the log predates"))
    assert all(name in note for name in SPEED_LIMIT_FIELDS)
    # AND --json carries them
    assert main(["replay", str(log), "--json"]) == 0
    assert sorted(json.loads(capsys.readouterr().out)["defaults_filled"]) == sorted(SPEED_LIMIT_FIELDS)
