"""The vehicle config: Table 2 loads as written; physically impossible values are refused in one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cuv_hil.config import ConfigError, load, with_overrides
from cuv_hil.plant.params import CONFIG_DIR, DEFAULT_VEHICLE, EnvironmentParams, VehicleParams, load_environment, load_vehicle


def test_default_vehicle_holds_table_2():
    p = load_vehicle()
    h = p.hydrodynamics
    assert (h.surge.mass_kg, h.surge.drag_linear_kg_s, h.surge.drag_quadratic_kg_m) == (150.3, 60.0, 173.4)
    assert (h.yaw.inertia_kgm2, h.yaw.drag_linear_nms, h.yaw.drag_quadratic_nms2) == (98.04, 40.2, 187.1)
    hl, hr = p.thrusters.layout[0], p.thrusters.layout[1]
    assert (hl.position_m[1], hr.position_m[1]) == (-0.4, 0.4)  # l_L = l_R = 0.4 m
    assert 0 < p.rigid_body.net_buoyancy_n < 20  # slightly positive: a few newtons
    assert p.integrator.dt_s == 0.001


def test_configs_found_relative_to_the_package():
    assert DEFAULT_VEHICLE.is_file() and DEFAULT_VEHICLE.parent.parent == CONFIG_DIR
    assert load_environment().current.mean_ned_mps == (0.0, 0.0, 0.0)
    for path in sorted((CONFIG_DIR / "environment").glob("*.yaml")):
        load(path, EnvironmentParams)


def test_every_number_in_the_vehicle_file_names_its_source():
    """Each line with a number carries a comment with a source (Table 2, eq., §, or *assumed*) or continues one."""
    text = DEFAULT_VEHICLE.read_text().splitlines()
    for i, line in enumerate(text):
        body = line.split("#")[0]
        if not any(ch.isdigit() for ch in body) or body.strip().startswith("name"):
            continue
        window = " ".join(text[max(0, i - 12) : i + 1])
        assert "#" in line or "*assumed*" in window, f"line {i + 1} has no source: {line}"


def _bad(tmp_path: Path, dotted: str, value) -> str:
    data = yaml.safe_load(DEFAULT_VEHICLE.read_text())
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    node[parts[-1]] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load(path, VehicleParams)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    return message


@pytest.mark.parametrize(
    "dotted, value, expected",
    [
        ("rigid_body.mass_kg", -3.0, "must be > 0"),
        ("hydrodynamics.surge.drag_linear_kg_s", -60.0, "must be >= 0"),
        ("hydrodynamics.surge.mass_kg", 100.0, "added mass cannot be negative"),
        ("hydrodynamics.yaw.inertia_kgm2", 10.0, "added inertia cannot be negative"),
        ("integrator.dt_s", 0.0, "must be > 0"),
        ("thrusters.time_constant_s", -0.1, "must be >= 0"),
        ("thrusters.layout.0.direction", [1.0, 1.0, 0.0], "unit vector"),
        ("thrusters.layout.0.name", "HR", "ESC order"),
        ("sixdof.drag.x_w_kg_s", 500.0, "cannot create energy"),
        ("sixdof.added_mass.x_wdot_kg", -500.0, "positive definite"),
        ("rigid_body.inertia_kgm2", [8.2, 0.0, 15.0], "must be > 0"),
    ],
)
def test_impossible_values_are_refused_in_one_line(tmp_path, dotted, value, expected):
    assert expected in _bad(tmp_path, dotted, value)


def test_missing_file_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_vehicle(tmp_path / "nope.yaml")


def test_overrides_switch_the_sixdof_terms():
    p = with_overrides(load_vehicle(), {"sixdof.coriolis": False, "sixdof.off_diagonal": False})
    assert not p.sixdof.coriolis and not p.sixdof.off_diagonal


def test_whole_model_checks_name_their_fields_not_the_whole_file(tmp_path):
    message = _bad(tmp_path, "hydrodynamics.surge.mass_kg", 100.0)
    assert message.endswith("hydrodynamics.surge.mass_kg = 100 < rigid_body.mass_kg = 110: added mass cannot be negative")
    assert "{" not in message
