"""Campaigns: the run plan, a 20-run campaign on the local pool and on a Dask LocalCluster, crashed runs, outputs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from cuv_hil.errors import UserError
from cuv_hil.mission.campaign import load_campaign, plan_runs, run_campaign
from cuv_hil.mission.executors import DaskCluster, LocalPool, make_executor
from cuv_hil.mission.results import summary, write_plots, write_table

ROOT = Path(__file__).resolve().parent.parent

# 2 s of simulated time: upload, arm, AUTO and the first 0.35-0.5 m towards a waypoint 3 m north.
# The criterion is "closer than at the start" (3 m): in still water the vehicle heads north and passes
# (final error measured 2.47-2.65 m over seeds 1-5 and surge masses x0.8, 1, 1.2); seeds and draws make
# every row differ. Against a current faster than the vehicle can swim it must fail (see HEAD_CURRENT).
MISSION = """
name: tiny
duration_s: 2.0
waypoints: [{north_m: 3.0, east_m: 0.0, depth_m: 0.5}]
criteria: {max_final_error_m: 3.0, no_failsafe: true}
"""
# A 1 m/s current towards the south: faster than the vehicle's top speed through the water (0.55 m/s
# at full thrust on both horizontals, Table 2's drag), so it cannot gain any ground to the north:
# it is carried away and ends farther than it started (measured 3.75-3.91 m).
HEAD_CURRENT = "  - {kind: current, speed_mps: [0.0, 1.0], direction_deg: [180.0], sigma_mps: 0.0}\n"


def _campaign(tmp_path: Path, extra: str = "", seeds: int = 10, draws: int = 2) -> Path:
    (tmp_path / "tiny.yaml").write_text(MISSION)
    path = tmp_path / "c.yaml"
    path.write_text(
        f"name: tiny_campaign\nmission: tiny.yaml\nconfig: {ROOT / 'configs/default.yaml'}\nseed: 7\n"
        f"seeds: {{start: 1, count: {seeds}}}\ndraws: {draws}\n"
        "perturbations:\n  - {kind: scale, field: vehicle.hydrodynamics.surge.mass_kg, spread_pct: 20}\n" + extra
    )
    return path


def test_plan_is_deterministic_and_draws_within_the_spread(tmp_path):
    campaign, base = load_campaign(_campaign(tmp_path))
    a, b = plan_runs(campaign, base), plan_runs(campaign, base)
    assert a == b and len(a) == 20
    masses = {r.overrides["vehicle.hydrodynamics.surge.mass_kg"] for r in a}
    assert len(masses) == 2  # one per draw, shared by its seeds
    assert all(0.8 * 150.3 <= m <= 1.2 * 150.3 for m in masses)
    assert [r.seed for r in a[:10]] == list(range(1, 11))


def test_unknown_perturbation_field_is_a_user_error(tmp_path):
    path = _campaign(tmp_path)
    path.write_text(path.read_text().replace("surge.mass_kg", "surge.mass_lb"))
    campaign, base = load_campaign(path)
    with pytest.raises(UserError, match="surge.mass_lb"):
        plan_runs(campaign, base)


def test_own_sessions_puts_each_worker_in_a_session_of_its_own():
    """GIVEN a local pool with own_sessions WHEN its workers report their session THEN none shares ours."""
    import os

    ours = os.getsid(0)
    shared = {sid for _, sid in LocalPool(2).run([(os.getsid, (0,))] * 4)}
    own = {sid for _, sid in LocalPool(2, own_sessions=True).run([(os.getsid, (0,))] * 4)}
    assert shared == {ours}
    assert own and ours not in own


def test_bad_scheduler_address_is_a_user_error():
    with pytest.raises(UserError, match="tcp://HOST:8786"):
        make_executor("localhost:8786", None)


def _table(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_twenty_runs_give_the_same_table_on_the_local_pool_and_on_dask(tmp_path):
    from dask.distributed import LocalCluster

    # GIVEN a 20-run campaign (5 seeds x 2 parameter draws x still water or a head current) of a short
    # mission: the still-water runs pass, the runs in the head current fail
    campaign, base = load_campaign(_campaign(tmp_path, HEAD_CURRENT, seeds=5))
    # WHEN it runs on two local processes and on a Dask cluster of two worker processes on loopback
    local = run_campaign(campaign, base, LocalPool(2), tmp_path / "local")
    with LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        dask = DaskCluster(cluster.scheduler_address)
        try:
            remote = run_campaign(campaign, base, dask, tmp_path / "dask")
        finally:
            dask.close()
    write_table(local, tmp_path / "local")
    write_table(remote, tmp_path / "dask")
    # THEN both tables are the same, row for row, and the runs really differ from each other
    a, b = _table(tmp_path / "local/results.csv"), _table(tmp_path / "dask/results.csv")
    assert len(a) == 20 and a == b
    assert all(not row["error"] for row in a), a
    assert len({row["final_error_m"] for row in a}) == 20
    # AND the verdicts follow the physics: in still water the vehicle gains ground to the north and
    # passes; in the head current it loses ground (its last north is south of the start) and fails
    for row in local:
        in_current = row.labels["current_speed_mps"] > 0.0
        last_north_m = row.track[-1][1]
        assert row.passed is not in_current, (row.labels, row.metrics)
        assert (last_north_m < 0.0) if in_current else (last_north_m > 0.2), (row.labels, row.track[-1])
    # AND the failed runs' logs are kept, the passed ones' are not
    assert sorted(Path(r.log).name for r in local if r.log) == sorted(f"run-{r.index:05d}.mcap" for r in local if not r.passed)
    # AND the outputs: a summary with a pass rate and percentiles, plots of errors and worst tracks
    doc = summary(local)
    assert doc["runs"] == 20 and doc["pass_rate"] == 0.5
    assert doc["percentiles"]["final_error_m"]["p5"] <= doc["percentiles"]["final_error_m"]["p95"]
    assert [Path(p).name for p in write_plots(local, tmp_path / "local")] == ["distributions.png", "worst_tracks.png"]


@pytest.mark.slow
def test_a_crashed_run_is_recorded_and_a_failed_run_keeps_its_log(tmp_path):
    # GIVEN a grid cell whose DVL rate is invalid (its runs cannot even be built) and a mission that must
    # fail (within 1 cm of a waypoint 3 m away after 2 s: the top speed alone would take 5.5 s)
    path = _campaign(tmp_path, "  - {kind: values, field: sensors.dvl.rate_hz, values: [10.0, -1.0]}\n", seeds=1, draws=1)
    (tmp_path / "tiny.yaml").write_text(MISSION.replace("max_final_error_m: 3.0", "max_final_error_m: 0.01"))
    campaign, base = load_campaign(path)
    # WHEN the campaign runs
    rows = run_campaign(campaign, base, LocalPool(2), tmp_path / "out")
    # THEN both runs are rows: one failed its criterion (log kept), one crashed (its error recorded)
    assert [r.index for r in rows] == [0, 1]
    flown, crashed = rows
    assert not flown.passed and flown.error is None and Path(flown.log).exists()
    assert Path(flown.log).parent == tmp_path / "out" / "failed"
    # AND the kept log is a finished flight log (recorded compact, expanded because it was kept)
    from cuv_hil.log.reader import open_log

    kept = open_log(flown.log)
    encodings = {c.message_encoding for c in kept.channels.values()}
    assert encodings == {"json"}, encodings
    assert any(c.topic == "mission/verdict" for c in kept.channels.values())
    assert not crashed.passed and "rate_hz" in crashed.error


def test_open_loop_campaign_on_the_batched_plant_matches_the_closed_form_terminal_speed(tmp_path):
    from cuv_hil.analysis.open_loop import terminal_surge_speed_mps
    from cuv_hil.config import with_overrides

    # GIVEN an open-loop step-response campaign over +-20 % surge drag, still water
    path = tmp_path / "ol.yaml"
    path.write_text(
        "name: ol\nkind: open_loop\nseeds: {start: 1, count: 3}\ndraws: 2\n"
        f"config: {ROOT / 'configs/default.yaml'}\n"
        "open_loop: {duty_pct: 100.0, duration_s: 12.0}\n"
        "perturbations:\n  - {kind: scale, field: vehicle.hydrodynamics.surge.drag_linear_kg_s, spread_pct: 20}\n"
    )
    campaign, base = load_campaign(path)
    # WHEN it runs (one batched fleet per parameter draw)
    rows = run_campaign(campaign, base, LocalPool(1), tmp_path / "out")
    # THEN every vehicle settles at the terminal speed of its own drag, within 1 %
    assert len(rows) == 6 and all(r.passed for r in rows)
    for r in rows:
        spec = plan_runs(campaign, base)[r.index]
        p = with_overrides(base, spec.overrides).vehicle
        from cuv_hil.plant.thrusters import duty_to_thrust_n

        u_inf = terminal_surge_speed_mps(p, 2 * duty_to_thrust_n(100.0, p.thrusters.fit))
        assert r.metrics["final_speed_mps"] == pytest.approx(u_inf, rel=0.01)
    # AND in still water the seeds of one draw fly identically
    assert rows[0].metrics == rows[1].metrics == rows[2].metrics
    assert rows[0].metrics != rows[3].metrics


def test_bench_campaign_options_are_checked_at_parse_time(capsys):
    from cuv_hil.cli import main

    assert main(["bench", "campaign", "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err


def test_cli_campaign_writes_table_summary_and_plots(tmp_path, capsys):
    import json

    from cuv_hil.cli import main

    path = _campaign(tmp_path, seeds=2, draws=1)  # still water: both runs pass
    code = main(["campaign", str(path), "--workers", "1", "--out", str(tmp_path / "out"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["runs"] == 2 and doc["passed"] == 2 and code == 0
    assert doc["executor"] == "local process pool, 1 workers"
    assert len(_table(tmp_path / "out/results.csv")) == 2
    assert json.loads((tmp_path / "out/summary.json").read_text())["runs"] == 2
    assert (tmp_path / "out/distributions.png").stat().st_size > 0
