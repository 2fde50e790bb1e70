"""Where the shipped configs are: the ``configs/`` folder next to this package (an editable
install or a checkout). Kept free of imports so a command line can name its defaults
without loading the config models (pydantic, numpy)."""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_VEHICLE = CONFIG_DIR / "vehicle" / "canterbury.yaml"
DEFAULT_ESC = CONFIG_DIR / "esc" / "default.yaml"
