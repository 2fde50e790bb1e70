"""For each of the paper's three claims, the verdict docs/paper.md reports, computed afresh.

docs/paper.md's verdict table is ``report.verdict_table`` of docs/paper_figures/metrics.json (the
full experiments, ``cuv-hil paper all``; checked in test_paper.py). Here the experiments run again
in their quick form (fixed seeds, fewer of them, shorter runs, through the HIL loop) and must reach
the same verdicts as the committed full runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import paper_runs

pytestmark = pytest.mark.timeout(600)
COMMITTED = json.loads((Path(__file__).resolve().parents[1] / "docs" / "paper_figures" / "metrics.json").read_text())


def test_fig4_verdict_as_reported():
    fresh = paper_runs.results()["quick"]["fig4"]
    assert fresh["verdict"] == COMMITTED["fig4"]["verdict"]
    assert fresh["verdict_with_bias"] == COMMITTED["fig4"]["verdict_with_bias"]


def test_fig5_verdict_as_reported():
    assert paper_runs.results()["quick"]["fig5"]["verdict"] == COMMITTED["fig5"]["verdict"]


def test_fig7_verdicts_as_reported():
    fresh = paper_runs.results()["quick"]["fig7"]
    assert fresh["verdict_parts"] == COMMITTED["fig7"]["verdict_parts"]
    assert fresh["verdict"] == COMMITTED["fig7"]["verdict"]
