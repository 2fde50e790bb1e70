"""For each of the paper's three claims, the verdict docs/paper.md reports, computed afresh.

docs/paper.md has two generated verdict tables: the full experiments' (``cuv-hil paper all``) and
the quick ones' (``--quick``: fixed seeds, fewer of them, shorter runs, through the HIL loop).
Here the quick experiments run again and each claim's verdict must be the one the page's quick
table writes; where the page says the full run reaches the same verdict, it must be the full
table's too (and where they differ, the page must say so in the full table's row — checked in
test_paper.py against the metrics files).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import paper_runs
from cuv_hil.analysis.paper import report
from cuv_hil.analysis.paper.metrics import CLAIMS

pytestmark = pytest.mark.timeout(1800)  # the quick runs, once, in the first test: ~2 min quiet, ~20 min on a saturated host
ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "paper.md").read_text()
FULL = json.loads((ROOT / "docs" / "paper_figures" / "metrics.json").read_text())
# the claims whose quick verdict the page reports to be the full run's too (docs/paper.md, "Verdicts");
# where the full run has other seeds besides, with their own verdicts, seed 1's is the one compared
SAME_IN_FULL = ("fig4", "fig5", "fig7")


def _fresh_verdicts() -> dict[str, str]:
    return {claim: verdict for claim, _, verdict in report.verdict_rows(paper_runs.results()["quick"])}


@pytest.mark.parametrize("name", ["fig4", "fig5", "fig7"])
def test_the_quick_verdict_is_the_one_the_page_reports(name):
    claim = CLAIMS[name]
    assert _fresh_verdicts()[claim] == report.doc_verdicts(DOC, "verdicts-quick")[claim]


@pytest.mark.parametrize("name", SAME_IN_FULL)
def test_where_the_page_says_quick_and_full_agree_they_do(name):
    claim = CLAIMS[name]
    fresh, full = _fresh_verdicts()[claim], report.doc_verdicts(DOC, "verdicts")[claim]
    assert full == fresh or full.startswith(f"{fresh} on seed 1; "), (fresh, full)


def test_the_quick_fig7_runs_are_the_full_runs():
    # the page's full Fig. 6/7 numbers were made by an earlier full run: the same two runs (seed, 180 s)
    # must give them again, or the page is out of date (lockstep runs are bit-identical per seed)
    fresh = paper_runs.results()["quick"]["fig7"]
    assert fresh["duration_s"] == FULL["fig7"]["duration_s"] == 180.0
    for name, numbers in fresh["runs"].items():
        committed = FULL["fig7"]["runs"][name]
        assert numbers.keys() == committed.keys()
        for key, value in committed.items():  # None: never settled
            assert numbers[key] == (None if value is None else pytest.approx(value, rel=1e-9)), (name, key)
