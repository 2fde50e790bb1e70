"""Bounded runs of the atheris harnesses in tools/fuzz/ (longer ones: tools/fuzz/run_all.sh),
and every committed crash input (tests/fuzz_corpus/regressions/<target>/) replayed through
its harness: each must pass, i.e. the product code raises nothing undocumented on it.

A run starts from the target's seed corpus (real traffic, tools/fuzz/make_corpus.py) and
mutates it with coverage feedback for a few seconds; new corpus entries and any crash input
go to a temporary directory. libFuzzer exits non-zero on a crash, a timeout (hang) or an
out-of-memory, printing the input and the Python traceback.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris", reason="atheris (the test extra) is not installed: no coverage-guided fuzzing")

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "tests" / "fuzz_corpus"
TARGETS = ("hil_autopilot", "hil_plant", "gcs_server", "dronecan_frames", "config_loader", "mission_loader", "mcap_reader")
FUZZ_SECONDS = 2  # each; the harness's start-up (imports, instrumentation) comes on top
REGRESSIONS = sorted(p for p in (CORPUS / "regressions").glob("*/*") if p.is_file())


def harness(target: str, *args: str, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "fuzz" / f"{target}.py"), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout_s,
    )


@pytest.mark.parametrize("target", TARGETS)
def test_a_bounded_fuzzing_run_finds_no_crash(target, tmp_path):
    if target == "dronecan_frames":
        from firmware_support import build_library

        build_library()  # the harness compares the Python node with the C firmware's
    assert any((CORPUS / target).iterdir()), f"no seed corpus for {target}"
    done = harness(
        target, f"-max_total_time={FUZZ_SECONDS}", "-timeout=20", "-rss_limit_mb=2048",
        f"-artifact_prefix={tmp_path}/", str(tmp_path), str(CORPUS / target),
        timeout_s=300,
    )
    crashes = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("crash-", "timeout-", "oom-")))
    assert done.returncode == 0 and not crashes, f"{target}: {crashes}\n{done.stderr[-4000:]}"
    assert "Done " in done.stderr  # libFuzzer's totals: the loop ran


@pytest.mark.parametrize("path", REGRESSIONS, ids=[f"{p.parent.name}/{p.name}" for p in REGRESSIONS])
def test_a_committed_crash_input_passes_now(path):
    done = harness(path.parent.name, "-timeout=20", str(path), timeout_s=300)
    assert done.returncode == 0, done.stderr[-4000:]
    assert "Executed" in done.stderr  # libFuzzer ran the input (it reads files given as arguments)
