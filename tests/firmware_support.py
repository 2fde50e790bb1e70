"""Shared by the firmware tests: the C library built from the current sources."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from cuv_hil.esc.firmware import FIRMWARE_DIR, LIBRARY_PATH


def build_library() -> None:
    """Run make for the shared library (a no-op when it is up to date); fail the test if that fails."""
    if shutil.which("make") is None:
        pytest.fail("make is not installed: the firmware tests need make and a C compiler")
    done = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE_DIR), str(LIBRARY_PATH.relative_to(FIRMWARE_DIR))],
        capture_output=True, text=True, timeout=300, check=False,
    )
    if done.returncode != 0:
        pytest.fail(f"building the firmware library failed:\n{done.stdout}{done.stderr}")
