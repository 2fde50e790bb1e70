"""Mission files: the YAML model, QGC .plan and WPL 110 import/export, one-line errors for bad files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cuv_hil.cli import main
from cuv_hil.errors import ConfigError, UserError
from cuv_hil.geo import GeoOrigin
from cuv_hil.mission.mission_file import Mission, Waypoint, load_mission
from cuv_hil.mission.qgc_plan import export_plan, load_plan
from cuv_hil.mission.runner import load_any
from cuv_hil.mission.wpl import export_wpl, load_wpl
from cuv_hil.system import load_run_config

ROOT = Path(__file__).resolve().parent.parent
ORIGIN = GeoOrigin(-43.615, 172.730)
SHIPPED = sorted((ROOT / "configs" / "missions").glob("*.yaml"))


def _mission() -> Mission:
    return Mission(
        name="rt",
        duration_s=120,
        waypoints=(
            Waypoint(lat_deg=-43.6149, lon_deg=172.7301, depth_m=2.5, speed_mps=0.4),
            Waypoint(lat_deg=-43.6148, lon_deg=172.7303, depth_m=3.0, hold_s=4.0, accept_radius_m=1.5),
            Waypoint(lat_deg=-43.6150, lon_deg=172.7300, depth_m=0.0, hold_s=10.0),  # surfacing point
        ),
    )


def test_every_shipped_mission_loads():
    assert {p.stem for p in SHIPPED} >= {"ellipse", "point", "thruster_loss", "dvl_dropout", "gcs_loss"}
    for path in SHIPPED:
        mission = load_mission(path)
        assert mission.waypoints and mission.duration_s > 0


@pytest.mark.parametrize("fmt", ["plan", "wpl"])
def test_round_trip_keeps_every_waypoint_field(tmp_path, fmt):
    # GIVEN a mission with speeds, holds, an acceptance radius and a surfacing point
    mission = _mission()
    export, load = (export_plan, load_plan) if fmt == "plan" else (export_wpl, load_wpl)
    # WHEN it is written and read back, twice
    text = export(mission, ORIGIN)
    (tmp_path / f"m.{fmt}").write_text(text)
    back = load(tmp_path / f"m.{fmt}", ORIGIN)
    # THEN the waypoints are the same, and so is the file written from them
    assert back.waypoints == mission.waypoints
    assert export(back, ORIGIN) == text


def test_plan_is_a_qgroundcontrol_plan_of_a_submarine():
    doc = json.loads(export_plan(_mission(), ORIGIN))
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["mission"]["vehicleType"] == 12 and doc["mission"]["plannedHomePosition"][:2] == [-43.615, 172.73]
    items = doc["mission"]["items"]
    assert [i["command"] for i in items] == [178, 16, 16, 16]
    wp = items[1]
    assert wp["type"] == "SimpleItem" and wp["frame"] == 3
    assert wp["params"][3] is None and wp["params"][4:] == [-43.6149, 172.7301, -2.5]  # yaw NaN -> null; z = -depth


def test_local_metres_are_placed_about_the_run_origin():
    mission = Mission(name="m", duration_s=10, waypoints=(Waypoint(north_m=100.0, east_m=-50.0, depth_m=1.0),))
    text = export_wpl(mission, ORIGIN)
    lat, lon = (float(v) for v in text.splitlines()[1].split("\t")[8:10])
    assert lat > ORIGIN.lat_deg and lon < ORIGIN.lon_deg
    back = load_wpl_text(text)
    (n, e, d), = back.ned_waypoints(ORIGIN)
    assert math.isclose(n, 100.0, abs_tol=0.02) and math.isclose(e, -50.0, abs_tol=0.02) and d == 1.0


def load_wpl_text(text: str) -> Mission:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.txt"
        path.write_text(text)
        return load_wpl(path, ORIGIN)


def test_wpl_home_line_from_qgc_is_skipped():
    text = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-43.615\t172.73\t0\t1\n"
            "1\t0\t3\t16\t0\t0\t0\t0\t-43.6149\t172.7301\t-2\t1\n")
    assert load_wpl_text(text).waypoints == (Waypoint(lat_deg=-43.6149, lon_deg=172.7301, depth_m=2.0),)


BAD_PLANS = {
    "not json": ("{ nope", "not JSON"),
    "wrong type": (json.dumps({"fileType": "Fence", "version": 1}), "fileType = 'Fence'"),
    "unsupported command": (
        json.dumps({"fileType": "Plan", "version": 1, "mission": {"items": [
            {"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, -43.6, 172.7, -1]}]}}),
        "item 0: command = 22: unsupported",
    ),
    "lat out of range": (
        json.dumps({"fileType": "Plan", "version": 1, "mission": {"items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, None, 95.0, 172.7, -1]}]}}),
        "item 0: lat = 95.0: must be within [-90, 90]",
    ),
    "complex item": (
        json.dumps({"fileType": "Plan", "version": 1, "mission": {"items": [{"type": "ComplexItem"}]}}),
        "mission.items[0].type = 'ComplexItem'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANS))
def test_bad_plan_is_one_line_naming_file_item_field_value(tmp_path, case):
    text, expected = BAD_PLANS[case]
    path = tmp_path / "bad.plan"
    path.write_text(text)
    with pytest.raises(UserError) as err:
        load_plan(path, ORIGIN)
    message = str(err.value)
    assert "\n" not in message and str(path) in message and expected in message


@pytest.mark.parametrize(
    "text, expected",
    [
        ("QGC WPL 100\n", "line 1 = 'QGC WPL 100'"),
        ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t-43.6\t172.7\n", "line 2: 10 tab-separated fields"),
        ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\tx\t172.7\t-1\t1\n", "line 2: lat = 'x': not a number"),
        ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t-43.6\t190.0\t-1\t1\n", "item 0: lon = 190.0"),
        ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t-43.6\t172.7\t5\t1\n", "item 0: alt = 5.0"),
        ("QGC WPL 110\n0\t0\t3\t21\t0\t0\t0\t0\t-43.6\t172.7\t-1\t1\n", "item 0: command = 21: unsupported"),
    ],
)
def test_bad_wpl_is_one_line(tmp_path, text, expected):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(UserError) as err:
        load_wpl(path, ORIGIN)
    assert "\n" not in str(err.value) and expected in str(err.value)


@pytest.mark.parametrize(
    "yaml_text, expected",
    [
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1}]\n", "a position needs both"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1, lat_deg: 1, lon_deg: 1}]\n", "not both"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1, depth_m: -2}]\n", "waypoints.0.depth_m = -2"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1}]\nevents: [{at_s: 1, kind: meteor}]\n", "events.0"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1}]\n"
         "events: [{at_s: 5, kind: gcs_loss}, {at_s: 1, kind: dvl_dropout}]\n", "must be in increasing order"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1}]\n"
         "events: [{at_s: 1, kind: thruster_fail, thruster: XX}]\n", "thruster"),
        ("name: m\nduration_s: 10\nwaypoints: [{north_m: 1, east_m: 1}]\nevents: [{at_s: 12, kind: gcs_loss}]\n",
         "after the end of the run"),
    ],
)
def test_bad_mission_yaml_is_one_line(tmp_path, yaml_text, expected):
    path = tmp_path / "m.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ConfigError) as err:
        load_mission(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value) and expected in str(err.value)


def test_cli_bad_file_exits_2_with_one_line(tmp_path, capsys):
    path = tmp_path / "bad.plan"
    path.write_text("not json at all")
    assert main(["mission", "run", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.plan" in err and "not JSON" in err


def test_cli_export_then_check_round_trips_a_shipped_mission(tmp_path, capsys):
    out = tmp_path / "ellipse.plan"
    assert main(["mission", "export", str(ROOT / "configs/missions/ellipse.yaml"), "--format", "plan", "-o", str(out)]) == 0
    assert main(["mission", "check", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    original = load_mission(ROOT / "configs/missions/ellipse.yaml").ned_waypoints(ORIGIN)
    assert len(doc["waypoints"]) == len(original)
    for (n, e, d), (n0, e0, d0) in zip(doc["waypoints"], original):  # 1e-7 deg is ~1 cm
        assert abs(n - n0) < 0.02 and abs(e - e0) < 0.02 and d == d0


def test_load_any_takes_criteria_from_a_file(tmp_path):
    plan = tmp_path / "p.plan"
    plan.write_text(export_plan(_mission(), ORIGIN))
    crit = tmp_path / "c.yaml"
    crit.write_text("max_final_error_m: 0.5\nno_failsafe: false\n")
    mission = load_any(plan, load_run_config(), crit)
    assert mission.criteria.max_final_error_m == 0.5 and not mission.criteria.no_failsafe
