"""The paper experiments' pure parts: metrics, the Fig. 3 drive, the CLI's refusals, the doc's tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.analysis.paper import consistency, metrics, report
from cuv_hil.analysis.paper.fig4 import fig3_thrust_profile
from cuv_hil.analysis.paper.hil_trace import scenario
from cuv_hil.analysis.paper.surfacing import surfacing_schedule
from cuv_hil.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "paper.md"
METRICS = ROOT / "docs" / "paper_figures" / "metrics.json"  # cuv-hil paper all
QUICK_METRICS = ROOT / "docs" / "paper_figures" / "quick" / "metrics.json"  # fig4, fig5, fig7 --quick


def test_cross_track_error_is_the_distance_to_the_ellipse():
    curve = metrics.ellipse_points((0.0, 0.0), (8.0, 5.0))
    points = np.array([[0.0, 0.0], [9.0, 0.0], [0.0, -5.0], [0.0, 3.0]])
    assert metrics.cross_track_error_m(points, curve) == pytest.approx([5.0, 1.0, 0.0, 2.0], abs=0.02)


def test_point_to_point_numbers_of_a_known_path():
    # GIVEN a path along the line to a target 30 m away: 2 m past it, back, 1.5 m short, then 0.5 m short
    t = np.arange(10.0)
    along_m = np.array([0, 10, 20, 32, 30, 28.5, 29.5, 29.5, 29.5, 29.5])
    unit = np.array([-1.0, -1.0]) / np.sqrt(2.0)
    thrust = np.column_stack((np.arange(10.0), np.zeros(10)))
    m = metrics.point_to_point(t, along_m[:, None] * unit, (0.0, 0.0), tuple(30.0 * unit), thrust)
    assert m["overshoot_m"] == pytest.approx(2.0)
    assert m["settling_time_s"] == 6.0
    assert m["time_within_1m_s"] == 5.0  # t = 4, 6, 7, 8, 9
    assert m["thrust_total_variation_n"] == 9.0
    assert m["thrust_squared_integral_n2s"] == pytest.approx(285.0)
    assert m["final_error_m"] == pytest.approx(0.5)


def test_a_path_that_leaves_the_band_at_the_end_never_settled():
    t = np.arange(4.0)
    ne = np.array([[0.0, 0.0], [0.5, 0.0], [0.2, 0.0], [3.0, 0.0]])
    m = metrics.point_to_point(t, ne, (-10.0, 0.0), (0.0, 0.0), np.zeros((4, 2)))
    assert m["settling_time_s"] is None


def test_verdicts_follow_their_definitions():
    assert metrics.verdict_fig4([1.0, 2.0], [2.0, 4.0]) and not metrics.verdict_fig4([1.0, 2.1], [2.0, 4.0])
    assert metrics.verdict_fig5([3.0, 0.1, 0.1], [0.5, 0.2, 0.3]) and not metrics.verdict_fig5([0.1, 0.4], [9.0, 0.3])
    base = {"thrust_total_variation_n": 1.0, "thrust_squared_integral_n2s": 1.0, "overshoot_m": 1.0, "settling_time_s": None}
    better = dict(base, thrust_total_variation_n=0.5, thrust_squared_integral_n2s=0.5, overshoot_m=0.5, settling_time_s=50.0)
    assert metrics.verdict_fig7(better, base) == {"less effort": True, "less overshoot": True, "faster settling": True}
    assert metrics.verdict_fig7(base, better) == {"less effort": False, "less overshoot": False, "faster settling": False}


def test_the_fig4_scenario_flies_the_profile_the_code_derives():
    config = scenario("paper_fig4")
    derived = fig3_thrust_profile(config.vehicle.hydrodynamics.surge)
    shipped = [{"start_s": s.start_s, "thrust_n": list(s.thrust_n)} for s in config.autopilot.manual.profile]
    assert shipped == derived
    # and the force along it is what Fig. 3's acceleration needs from rest: 2 × 35.2 N ≈ 150.3 kg × 0.47 m/s² + drag
    assert 2 * derived[0]["thrust_n"][0] == pytest.approx(70.4, abs=0.1)


def test_surfacing_schedule_alternates_and_ends_in_auto():
    s = surfacing_schedule(120.0, 20.0, 600.0)
    assert [(e["at_s"], e["mode"]) for e in s[:3]] == [(0.1, "AUTO"), (120.0, "SURFACE"), (140.0, "AUTO")]
    assert len(s) == 9 and s[-1]["mode"] == "AUTO"
    scenario("paper_surfacing", {"autopilot.mode_schedule": s})  # a valid run config


def test_every_scenario_is_a_valid_run_config():
    for name in ("paper_fig4", "paper_fig5", "paper_fig7", "paper_surfacing", "paper_current"):
        assert scenario(name).timing == "lockstep"


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_bad_out_is_one_line_and_exit_2(tmp_path, capsys, where):
    afile = tmp_path / "metrics.json"
    afile.write_text("{}")
    bad = afile if where == "a file" else afile / "out"
    code = main(["paper", "fig4", "--out", str(bad)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("cuv-hil: error: --out") and "\n" not in err
    assert afile.read_text() == "{}"  # nothing written


def test_bad_jobs_and_missing_doc_are_refused(tmp_path, capsys):
    assert main(["paper", "fig4", "--out", str(tmp_path), "--jobs", "0"]) == 2
    assert main(["paper", "fig4", "--out", str(tmp_path), "--update-doc", str(tmp_path / "nope.md")]) == 2
    assert capsys.readouterr().err.count("\n") == 2


@pytest.mark.parametrize(("block", "path"), [("verdicts", METRICS), ("verdicts-quick", QUICK_METRICS)])
def test_the_docs_verdict_tables_are_the_ones_the_metrics_code_makes(block, path):
    committed = json.loads(path.read_text())
    assert report.doc_verdict_block(DOC.read_text(), block) == report.verdict_table(committed)
    assert set(report.doc_verdicts(DOC.read_text(), block)) == {claim for claim, _, _ in report.verdict_rows(committed)}
    if block == "verdicts-quick":  # the tests judge all three claims
        assert set(report.doc_verdicts(DOC.read_text(), block)) == {metrics.CLAIMS[k] for k in ("fig4", "fig5", "fig7")}


def test_the_nees_band_is_the_chi2_quantile():
    from scipy.stats import chi2

    for seeds, dof in ((50, 6), (50, 1), (10, 6), (5, 6)):
        lo, hi = consistency.bounds_95(seeds, dof)
        assert (lo, hi) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], seeds * dof) / seeds), rel=2e-3)
    assert consistency.bounds_95(50, 6) == pytest.approx((5.08, 7.00), abs=0.005)


def test_a_drawn_start_is_as_far_off_as_p0_says_and_the_fixed_one_is_not():
    nav = consistency.navigation("eq. (28) Q")
    nees = consistency.nees_one_seed(3, 1.0, [nav, nav], [True, False])
    # x and y are never measured and P₀ has no cross terms: after the first tick their errors are the start's,
    # z·1 m for the drawn start, none for the fixed one (the truth starts at the origin)
    z = np.random.default_rng([3, consistency._START_STREAM]).standard_normal(6)
    assert nees[0, 3:5, 0] == pytest.approx(z[2:4] ** 2)
    assert nees[1, 3:5, 0] == pytest.approx([0.0, 0.0], abs=1e-12)
    # the heading is measured at 250 Hz: the drawn start's heading error is gone within the second
    assert nees[0, 1, -1] < 10.0 and nees[1, 1, -1] < 10.0
