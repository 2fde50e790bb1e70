"""`cuv-hil bench plant` runs and reports every figure (no wall-clock assertion: the machine is shared)."""

from __future__ import annotations

import argparse
import math

import numpy as np

from cuv_hil.analysis.benchmarks import plant
from cuv_hil.analysis.benchmarks._fossen_remus100 import Remus100


def test_bench_plant_reports_every_row():
    seen: list[str] = []
    rows = plant.run(argparse.Namespace(k=200, min_time_s=0.01), seen.append)
    names = [r.name for r in rows]
    assert any(n.startswith("decoupled: 1 ms step + truth + sensors") for n in names)
    assert any(n.startswith("6-DOF") for n in names)
    assert any("K = 200" in n for n in names)
    assert all(r.value > 0 for r in rows)
    assert {r.unit for r in rows} == {"us", "ns", "x"}
    assert [r.target for r in rows if r.target] == ["<= 10 us", "<= 30 us", "<= 0.118 (10/85)", "<= 0.353 (30/85)",
                                                    "<= 60 ns"]
    by_name = {r.name: r for r in rows}
    remus = by_name["reference: Fossen's PVS REMUS 100 dynamics() step, this run"].value
    assert remus > 0 and by_name["6-DOF step / REMUS 100 step, CPU time"].value > 0
    assert "decoupled + sensors / REMUS 100 step, CPU time" in by_name
    assert seen  # progress was reported


def test_remus_reference_is_the_published_vehicle():
    """Fossen's REMUS 100 reaches its documented 2.5 m/s at 1525 rpm and turns to starboard with positive rudder."""
    remus = Remus100()
    eta, nu, actual = np.zeros(6), np.zeros(6), np.zeros(3)
    for _ in range(round(60 / 0.02)):
        eta, nu, actual = remus.step(eta, nu, actual, np.array([0.0, 0.0, 1525.0]), 0.02)
    assert 2.4 < nu[0] < 2.65 and abs(nu[1]) < 0.01 and abs(eta[5]) < 0.01
    assert abs(actual[2] - 1525.0) < 1e-6  # the propeller lag (1 s) has settled
    for _ in range(round(20 / 0.02)):
        eta, nu, actual = remus.step(eta, nu, actual, np.array([math.radians(5.0), 0.0, 1525.0]), 0.02)
    assert nu[5] > 0.02 and eta[5] > 0.3 and np.isfinite(eta).all()
