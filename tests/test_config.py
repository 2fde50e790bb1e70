"""The one config loader: good files load, every kind of bad file gets one clear line."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import Field

from cuv_hil.config import ConfigError, Model, from_mapping, load, with_overrides


class Inner(Model):
    mass_kg: float = Field(gt=0)
    dt_s: float = Field(default=0.001, gt=0)
    names: tuple[str, ...] = ("a",)


class Outer(Model):
    inner: Inner
    seed: int = 0


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_file_loads_frozen(tmp_path):
    cfg = load(write(tmp_path, "a.yaml", "inner: {mass_kg: 3, names: [x, y]}\nseed: 4\n"), Outer)
    assert cfg.inner.mass_kg == 3.0 and cfg.inner.names == ("x", "y") and cfg.seed == 4
    with pytest.raises(Exception):
        cfg.seed = 5  # type: ignore[misc]


def test_include_by_file_name_is_relative_to_including_file(tmp_path):
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", "inner.yaml", "mass_kg: 7.5\n")
    cfg = load(write(tmp_path, "run.yaml", "inner: sub/inner.yaml\n"), Outer)
    assert cfg.inner.mass_kg == 7.5


def test_include_errors_name_the_included_file(tmp_path):
    write(tmp_path, "inner.yaml", "mass_kg: -1\n")
    with pytest.raises(ConfigError, match=r"inner\.yaml: mass_kg = -1: must be > 0"):
        load(write(tmp_path, "run.yaml", "inner: inner.yaml\n"), Outer)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("inner: {mass_kg: -3}\n", r"a\.yaml: inner\.mass_kg = -3: must be > 0$"),
        ("inner: {mass_kg: 1, dt_s: 0}\n", r"inner\.dt_s = 0: must be > 0$"),
        ("inner: {mass_kg: .nan}\n", r"inner\.mass_kg = nan: must be a finite number$"),
        ("inner: {mass_kg: .inf}\n", r"inner\.mass_kg = inf: must be a finite number$"),
        ("inner: {mass_kg: '3'}\n", r"inner\.mass_kg = '3': must be a number$"),
        ("inner: {mass_kg: 1}\nseed: 1.5\n", r"seed = 1\.5: must be an integer$"),
        ("inner: {mass_kg: 1, colour: red}\n", r"inner\.colour = 'red': unknown key; allowed: dt_s, mass_kg, names$"),
        ("inner: {dt_s: 1}\n", r"inner\.mass_kg: missing; this field is required$"),
        ("inner: [1, 2]\n", r"inner = \(1, 2\): must be a mapping"),
    ],
)
def test_bad_values_get_one_line_naming_file_field_value_and_rule(tmp_path, text, expected):
    with pytest.raises(ConfigError, match=expected) as info:
        load(write(tmp_path, "a.yaml", text), Outer)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("inner: {mass_kg: [\n", r"a\.yaml: line \d+, column \d+: not valid YAML"),
        ("", r"a\.yaml: the file is empty"),
        ("- 1\n- 2\n", r"a\.yaml: top level must be a mapping"),
    ],
)
def test_unparseable_files(tmp_path, text, expected):
    with pytest.raises(ConfigError, match=expected):
        load(write(tmp_path, "a.yaml", text), Outer)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.yaml: no such file"):
        load(tmp_path / "nope.yaml", Outer)


def test_overrides_are_revalidated():
    cfg = from_mapping({"inner": {"mass_kg": 2.0}}, Outer)
    assert with_overrides(cfg, {"inner.mass_kg": 4.0}).inner.mass_kg == 4.0
    assert cfg.inner.mass_kg == 2.0  # the original is untouched
    with pytest.raises(ConfigError, match=r"inner\.mass_kg = -4\.0: must be > 0"):
        with_overrides(cfg, {"inner.mass_kg": -4.0})
    with pytest.raises(ConfigError, match=r"inner\.nothing = 1: no such field"):
        with_overrides(cfg, {"inner.nothing": 1})
