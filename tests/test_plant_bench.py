"""`cuv-hil bench plant` runs and reports every figure (no wall-clock assertion: the machine is shared)."""

from __future__ import annotations

import argparse

from cuv_hil.analysis.benchmarks import plant


def test_bench_plant_reports_every_row():
    seen: list[str] = []
    rows = plant.run(argparse.Namespace(k=200, min_time_s=0.01), seen.append)
    names = [r.name for r in rows]
    assert any(n.startswith("decoupled: 1 ms step + truth + sensors") for n in names)
    assert any(n.startswith("6-DOF") for n in names)
    assert any("K = 200" in n for n in names)
    assert all(r.value > 0 for r in rows)
    assert {r.unit for r in rows} == {"us", "ns"}
    assert [r.target for r in rows if r.target] == ["<= 10 us", "<= 30 us", "<= 60 ns"]
    assert seen  # progress was reported
