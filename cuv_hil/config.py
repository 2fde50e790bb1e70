"""The one configuration loader: YAML files -> frozen, validated pydantic models.

Every component declares its parameters as a subclass of :class:`Model` (frozen,
strict types, unknown keys refused, NaN/inf refused) in its own package, e.g.
``cuv_hil.plant.params``. This module only knows how to turn files into such
models and how to say, in one line, what is wrong with a file:

    configs/vehicle/canterbury.yaml: surge.mass_kg = -3.0: must be > 0

A field whose type is a :class:`Model` may be given in YAML as a string: the
path of another YAML file, relative to the including file. That lets a run
config pick a vehicle, a sensor suite and so on by file name.
"""

from __future__ import annotations

import math
import types
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from cuv_hil.errors import ConfigError

__all__ = ["Model", "ConfigError", "load", "from_mapping", "with_overrides", "dump"]

M = TypeVar("M", bound="Model")


class Model(BaseModel):
    """Base of every parameter model: immutable, strict, no unknown keys, finite."""

    model_config = ConfigDict(
        frozen=True,
        strict=True,
        extra="forbid",
        allow_inf_nan=False,
        validate_default=True,
    )


# --------------------------------------------------------------------------- loading


def load(path: str | Path, model: type[M]) -> M:
    """Load ``path`` (YAML) as ``model``; raise :class:`ConfigError` with one line."""
    path = Path(path)
    data = _read_yaml(path)
    return from_mapping(data, model, source=str(path), base_dir=path.parent)


def from_mapping(
    data: Any,
    model: type[M],
    *,
    source: str = "<defaults>",
    base_dir: Path | None = None,
) -> M:
    """Validate an already-parsed mapping (e.g. embedded defaults) as ``model``."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: top level must be a mapping of keys to values, got {_short(data)}")
    data = _resolve_includes(_tuplify(data), model, source, base_dir)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_describe(exc, source, model)) from None


def with_overrides(instance: M, overrides: Mapping[str, Any], *, source: str = "override") -> M:
    """A copy of ``instance`` with dotted keys replaced (``{"surge.x_u": 66.0}``), revalidated."""
    data = instance.model_dump()
    for dotted, value in overrides.items():
        node: Any = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"{source}: {dotted} = {_short(value)}: no such field in {type(instance).__name__}")
            node = node[part]
        if not isinstance(node, dict) or parts[-1] not in node:
            raise ConfigError(f"{source}: {dotted} = {_short(value)}: no such field in {type(instance).__name__}")
        node[parts[-1]] = value
    return from_mapping(data, type(instance), source=source)


def dump(instance: Model) -> str:
    """The model as YAML (for logs and `--print-config`)."""
    return yaml.safe_dump(_listify(instance.model_dump(mode="json")), sort_keys=False)


# --------------------------------------------------------------------------- internals


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, expected a YAML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}:{where}: not valid YAML: {problem}") from None
    if data is None:
        raise ConfigError(f"{path}: the file is empty")
    if _exceeds(data, _MAX_VALUES):
        raise ConfigError(f"{path}: more than {_MAX_VALUES} values (YAML aliases expanding?); not a config")
    return data


# YAML aliases share one node many times: ten levels of ten-fold aliases are 10**10
# values once expanded, which would hang the loader. A config has a few hundred.
_MAX_VALUES = 100_000


def _exceeds(data: Any, budget: int) -> bool:
    """True if ``data`` holds more than ``budget`` values, aliases counted each time (stops early)."""
    stack = [data]
    while stack:
        budget -= 1
        if budget < 0:
            return True
        node = stack.pop()
        if isinstance(node, dict):
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return False


def _tuplify(value: Any) -> Any:
    """YAML lists become tuples: models are frozen and declare sequences as tuples."""
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuplify(v) for k, v in value.items()}
    return value


def _listify(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_listify(v) for v in value]
    if isinstance(value, dict):
        return {k: _listify(v) for k, v in value.items()}
    return value


def _model_type(annotation: Any) -> type[Model] | None:
    """The Model class a field holds, also through ``Optional[...]``."""
    if isinstance(annotation, type) and issubclass(annotation, Model):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        found = [a for a in typing.get_args(annotation) if isinstance(a, type) and issubclass(a, Model)]
        if len(found) == 1:
            return found[0]
    return None


def _resolve_includes(data: dict, model: type[Model], source: str, base_dir: Path | None) -> dict:
    out = dict(data)
    for name, field in model.model_fields.items():
        if name not in out:
            continue
        sub = _model_type(field.annotation)
        if sub is None:
            continue
        value = out[name]
        if isinstance(value, str):
            if base_dir is None:
                raise ConfigError(f"{source}: {name} = {value!r}: a file reference needs a file to be relative to")
            out[name] = load(base_dir / value, sub)
        elif isinstance(value, Mapping):
            out[name] = _resolve_includes(dict(value), sub, source, base_dir)
    return out


_MESSAGES = {
    "missing": "missing; this field is required",
    "finite_number": "must be a finite number",
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "tuple_type": "must be a list",
    "model_type": "must be a mapping (or the name of a YAML file)",
    "dict_type": "must be a mapping",
}


def _describe(exc: ValidationError, source: str, model: type[Model]) -> str:
    """One line for the first error, with a count of the others."""
    errors = exc.errors(include_url=False)
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    kind = first["type"]
    ctx = first.get("ctx") or {}
    if kind == "extra_forbidden":
        allowed = _allowed_keys(model, first["loc"][:-1])
        what = "unknown key" + (f"; allowed: {', '.join(allowed)}" if allowed else "")
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()), "?")
        what = f"must be {op} {bound:g}" if isinstance(bound, (int, float)) else f"must be {op} {bound}"
    elif kind == "literal_error":
        what = f"must be one of {ctx.get('expected', '?')}"
    elif kind in ("too_short", "too_long"):
        what = first["msg"].replace("Tuple should", "must").replace("List should", "must")
    elif kind == "value_error":
        what = str(ctx.get("error", first["msg"]))
    else:
        what = _MESSAGES.get(kind, first["msg"][:1].lower() + first["msg"][1:])
    value = "" if kind == "missing" else f" = {_short(first.get('input'))}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    if kind == "value_error" and not first["loc"]:  # a whole-model check names its own fields
        return f"{source}: {what}{more}"
    return f"{source}: {loc}{value}: {what}{more}"


def _allowed_keys(model: type[Model], loc: tuple) -> list[str]:
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        field = getattr(current, "model_fields", {}).get(part)
        if field is None:
            return []
        nxt = _model_type(field.annotation)
        if nxt is None:
            args = [a for a in typing.get_args(field.annotation) if _model_type(a)]
            nxt = _model_type(args[0]) if args else None
        if nxt is None:
            return []
        current = nxt
    return sorted(getattr(current, "model_fields", {}))


def _short(value: Any) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
