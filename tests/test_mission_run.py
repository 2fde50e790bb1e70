"""Flying missions: the shipped missions and fault scenarios give the verdicts their criteria predict;
the CLI's exit codes and outputs; events at their tick; real time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cuv_hil.cli import main
from cuv_hil.errors import UserError
from cuv_hil.mission.events import PlantTargets, PlantTimeline
from cuv_hil.mission.mission_file import DvlDropout, load_mission
from cuv_hil.mission.runner import mission_config, run_mission
from cuv_hil.system import build_plant, close_all, load_run_config

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "configs" / "missions"
# 1.5 s towards a point 3 m north: "closer than at the start" (3.0 m) passes on the physics (it gains
# 0.23-0.28 m over seeds 1-5; a 2.8 m limit passed by 3-8 cm only); 1 cm fails (the top speed of 0.55 m/s
# alone would take 5.5 s)
TINY = "name: tiny\nduration_s: 1.5\nwaypoints: [{north_m: 3.0, east_m: 0.0, depth_m: 0.5}]\ncriteria: {max_final_error_m: %s}\n"


def _fly(name: str):
    mission = load_mission(MISSIONS / f"{name}.yaml")
    return mission, run_mission(mission, load_run_config())


@pytest.mark.slow
@pytest.mark.parametrize("name", ["short_leg", "thruster_loss", "dvl_dropout", "gcs_loss", "cross_current"])
def test_scenario_gives_the_verdict_its_criteria_predict(name):
    # GIVEN a shipped mission (a fault scenario says which verdict it expects)
    # WHEN it is flown in lockstep, uploaded over the GCS link by the ground station
    mission, result = _fly(name)
    # THEN the verdict is the predicted one, and the run itself did not crash
    assert result.error is None
    assert result.passed == (mission.criteria.expect == "pass"), result.verdicts
    texts = [what for _, what in result.events]
    assert "GCS: Mode AUTO" in texts  # the mission was started through the GCS link
    if name == "thruster_loss":
        assert "thruster HL failed" in texts and result.metrics["final_error_m"] > mission.criteria.max_final_error_m
    if name == "gcs_loss":
        assert result.metrics["failsafe"] == "autopilot left AUTO for SURFACE"
    if name == "dvl_dropout":
        assert ("DVL dropped out" in texts) and ("DVL back" in texts)
    if name == "cross_current":  # set to the east, where the current goes
        assert result.track[-1][2] > 1.0 and result.metrics["failsafe"] is None


@pytest.mark.slow
@pytest.mark.parametrize("name", ["point", "ellipse"])
def test_paper_missions_pass(name):
    mission, result = _fly(name)
    assert result.error is None and result.passed, result.verdicts
    assert result.metrics["reached"] == len(mission.waypoints)


def test_cli_exit_code_is_the_verdict_and_outputs_are_written(tmp_path, capsys):
    for limit, code in (("3.0", 0), ("0.01", 1)):
        path = tmp_path / f"tiny-{code}.yaml"
        path.write_text(TINY % limit)
        out = tmp_path / f"out-{code}"
        assert main(["mission", "run", str(path), "--json", "--out", str(out), "--seed", "3"]) == code
        doc = json.loads(capsys.readouterr().out)
        assert doc["passed"] is (code == 0) and doc["seed"] == 3
        assert Path(doc["log"]).stat().st_size > 0 and (out / "tiny-seed3.json").exists()
        final = next(v for v in doc["verdicts"] if v["criterion"] == "final error (m)")
        assert final["ok"] is (code == 0) and 0.0 < final["value"] < 3.0  # it started moving towards the point
        assert Path(doc["report"]).name == "index.html" and Path(doc["report"]).exists()


def test_same_seed_same_flight_other_seed_differs(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY % "2.8")
    mission, base = load_mission(path), load_run_config()
    a, b, c = (run_mission(mission, base, seed=s) for s in (5, 5, 6))
    assert a.summary["plant"]["truth_sha256"] == b.summary["plant"]["truth_sha256"]
    assert a.summary["plant"]["truth_sha256"] != c.summary["plant"]["truth_sha256"]
    assert a.metrics == b.metrics


def test_realtime_run_flies_the_same_protocol(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY % "2.8")
    result = run_mission(load_mission(path), load_run_config(), realtime=True)
    assert result.error is None and "timing" in result.summary["plant"]
    assert "GCS: Mode AUTO" in [what for _, what in result.events]


def test_plant_events_apply_at_their_tick_boundary():
    # GIVEN the real plant objects and a DVL dropout from 1 s to 1.5 s
    config = load_run_config()
    bridge, closers = build_plant(config)
    try:
        timeline = PlantTimeline(
            (DvlDropout(at_s=1.0, kind="dvl_dropout", duration_s=0.5),),
            PlantTargets(bridge.escs, bridge.sensors, bridge.vehicle.environment),
        )
        # WHEN the timeline is called at tick boundaries
        timeline(996_000_000)
        before = dict(bridge.sensors.faults())
        timeline(1_000_000_000)
        during = dict(bridge.sensors.faults())
        timeline(1_500_000_000)
        after = dict(bridge.sensors.faults())
    finally:
        close_all(closers)
    # THEN the DVL is off exactly from its tick on, and back at the end
    assert before == {} and during["dvl"].kind == "off" and after == {}
    assert timeline.applied == [(1_000_000_000, "DVL dropped out"), (1_500_000_000, "DVL back")]


def test_current_event_in_still_water_is_refused_before_the_run(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("name: c\nduration_s: 5\nwaypoints: [{north_m: 1, east_m: 0}]\n"
                    "events: [{at_s: 1, kind: current, mean_ned_mps: [0.2, 0, 0]}]\n")
    with pytest.raises(UserError, match="events.0.kind = 'current'"):
        run_mission(load_mission(path), load_run_config())


def test_mission_overrides_reach_the_run_config(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("name: c\nduration_s: 5\nwaypoints: [{north_m: 1, east_m: 0}]\n"
                    "config: {environment.current.mean_ned_mps: [0.1, 0.0, 0.0]}\n")
    config = mission_config(load_mission(path), load_run_config(), seed=9)
    assert config.environment.current.mean_ned_mps == (0.1, 0.0, 0.0) and config.seed == 9
    assert config.autopilot.initial_mode == "DISARMED" and config.duration_s == 5
