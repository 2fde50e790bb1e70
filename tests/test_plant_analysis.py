"""`cuv-hil model ...`: the paper's numbers computed from the config, and bad arguments refused in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cuv_hil.analysis.open_loop import rise_time_no_lag_s, step_response, terminal_surge_speed_mps
from cuv_hil.analysis.stability import report, solve_lyapunov
from cuv_hil.cli import main
from cuv_hil.config import with_overrides
from cuv_hil.plant.params import DEFAULT_VEHICLE, load_vehicle

PARAMS = load_vehicle()


def test_stability_numbers_match_the_paper():
    out = report(PARAMS)
    f, p = np.array(out["eq31_F"]), np.array(out["lyapunov_P"])
    assert np.diag(f) == pytest.approx([-0.399, -0.410], abs=0.0005)
    assert np.diag(p) == pytest.approx([1.253, 1.219], abs=0.0005)
    assert abs(p[0, 1]) < 1e-12 and abs(p[1, 0]) < 1e-12
    c33 = out["eq33_coefficients"]
    assert c33 == pytest.approx([2.890, 4.654], abs=0.0005)  # exact values
    assert c33 == pytest.approx([2.892, 4.652], abs=0.003)  # the paper's rounding
    assert out["eq34_abs_state_coefficients"] == pytest.approx([2.308, 3.816], abs=0.0015)
    assert out["lyapunov_P_positive_definite"] and out["eq34_always_stable"]


def test_stability_follows_the_config_not_typed_in_numbers():
    changed = with_overrides(PARAMS, {"hydrodynamics.surge.drag_linear_kg_s": 120.0})
    assert report(changed)["eq31_F"][0][0] == pytest.approx(-120.0 / 150.3)


def test_lyapunov_solver_on_a_coupled_matrix():
    f = np.array([[-1.0, 2.0], [-0.5, -3.0]])
    q = np.array([[2.0, 0.3], [0.3, 1.0]])
    p = solve_lyapunov(f, q)
    assert np.abs(f.T @ p + p @ f + q).max() < 1e-12


def test_step_response_terminal_speed_and_rise_time():
    """GIVEN 100 % on HL and HR WHEN run 10 s THEN 0.549 m/s, 99 % after ~3.05 s without lag, a little later with it."""
    out = step_response(PARAMS, 100.0, 10.0)
    assert out["terminal_speed_mps"] == pytest.approx(0.549, abs=0.002)
    assert out["final_speed_mps"] == pytest.approx(out["terminal_speed_mps"], abs=1e-4)
    assert out["t99_no_lag_s"] == pytest.approx(3.05, abs=0.01)
    assert out["t99_no_lag_closed_form_s"] == pytest.approx(out["t99_no_lag_s"], abs=2e-3)
    tau = PARAMS.thrusters.time_constant_s
    assert out["t99_no_lag_s"] < out["t99_s"] < out["t99_no_lag_s"] + 2 * tau


def test_reverse_and_deadband_duty():
    assert terminal_surge_speed_mps(PARAMS, -85.1) == pytest.approx(-0.549, abs=0.002)
    out = step_response(PARAMS, 3.0, 1.0)  # below the fit's 4.6 % zero: no thrust
    assert out["terminal_speed_mps"] == 0.0 and out["t99_s"] is None
    assert rise_time_no_lag_s(PARAMS, 0.0, 0.99) != rise_time_no_lag_s(PARAMS, 0.0, 0.99)  # nan


def test_cli_stability_json(capsys):
    assert main(["model", "stability", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["eq33_coefficients"][0] == pytest.approx(2.890, abs=0.0005)


def test_cli_step_json_and_table(capsys):
    assert main(["model", "step", "--duty", "100", "--duration", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["terminal_speed_mps"] == pytest.approx(0.549, abs=0.002)
    assert main(["model", "step", "--duration", "1"]) == 0
    assert "terminal surge speed" in capsys.readouterr().out


def test_cli_step_with_another_config(tmp_path, capsys):
    text = DEFAULT_VEHICLE.read_text().replace("drag_linear_kg_s: 60.0", "drag_linear_kg_s: 120.0")
    path = tmp_path / "draggy.yaml"
    path.write_text(text)
    assert main(["model", "step", "--duration", "1", "--json", "--config", str(path)]) == 0
    assert json.loads(capsys.readouterr().out)["terminal_speed_mps"] < 0.5


@pytest.mark.parametrize(
    "argv, message",
    [
        (["model", "step", "--duty", "101"], "--duty 101: must be between -100 and 100"),
        (["model", "step", "--duty", "-150"], "--duty -150"),
        (["model", "step", "--duty", "nan"], "--duty nan"),
        (["model", "step", "--duration", "0"], "--duration 0: must be > 0"),
        (["model", "step", "--duration", "-3"], "--duration -3"),
        (["model", "step", "--config", "/nonexistent/vehicle.yaml"], "no such file"),
        (["model", "step", "--duty", "abc"], "invalid float value"),
        (["model", "compare", "--duration", "inf"], "--duration inf"),
        (["model"], "choose one of stability, step, thrusters, compare"),
        (["bench", "plant", "--k", "0"], "--k 0: must be between 1 and 1000000"),
        (["bench", "plant", "--min-time", "nan"], "--min-time nan: must be > 0"),
    ],
)
def test_cli_bad_arguments_are_one_line_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_cli_bad_config_value_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(DEFAULT_VEHICLE.read_text().replace("mass_kg: 110.0", "mass_kg: -110.0"))
    assert main(["model", "stability", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "rigid_body.mass_kg = -110.0: must be > 0" in err and err.count("\n") == 1


def test_cli_compare_json(capsys):
    assert main(["model", "compare", "--duration", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["max_gap"]["horizontal_m"] > 0.0 and len(out["gap_over_time"]) == 4


def test_cli_thrusters_json(capsys):
    assert main(["model", "thrusters", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    hl = out["thrusters"][0]
    assert hl["name"] == "HL" and hl["drives"] == ["surge", "yaw"] and hl["column"]["yaw"] == pytest.approx(0.4)
    assert out["max_thrust_n"] == pytest.approx(42.55)
    assert main(["model", "thrusters"]) == 0
    assert "VBR" in capsys.readouterr().out
