"""Packed telemetry records: a JSON message's values in one ``struct`` record, expanded later.

A component's per-tick telemetry (truth, sensor samples, the estimate, ...) used to be built
as a dict and serialised with orjson on the tick. On a *packed* channel the tick packs the
values with one precompiled ``struct.Struct`` instead, in the order of a :class:`Layout`
fixed when the channel is declared; :mod:`cuv_hil.log.expand` rebuilds the very dict (same
keys in the same order, same JSON types) and writes it as JSON after the flight, so the
finished log holds the same JSON channel, schema and content as before.

A layout is a list of fields ``(path, kind, size)`` in the message's key order:

- ``path``: the key, dotted for a nested object (``"pose.position.x"``);
- ``kind``: ``"d"`` float (NaN and None both become JSON ``null``, as orjson writes them),
  ``"q"`` integer, ``"?"`` bool, ``"s"`` a string (UTF-8, at most ``size - 1`` bytes),
  ``"c"`` a constant (``size`` is the value itself, nothing is packed);
- ``size`` for ``d``/``q``/``?``: 0 for a scalar, ``n`` for a list of n, ``[r, c]`` for an
  r x c list of lists (row-major).

A channel may have several layouts (a message with an optional key: the estimate with its
full covariance at 25 Hz only); they must differ in packed size, which is how the expansion
tells them apart. Byte order is little-endian, standard sizes, no padding: a record may be
packed in parts (a numpy float64 array's ``tobytes()`` on a little-endian host is the same
bytes as its values packed as ``d``).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from typing import Any

import orjson

from cuv_hil.log.errors import LogSchemaError

Field = tuple[str, str, Any]
_KINDS = frozenset("dq?sc")
_NAN = float("nan")


def _count(size: Any) -> int:
    if isinstance(size, (list, tuple)):
        rows, cols = size
        return int(rows) * int(cols)
    return int(size) if size else 1


class Layout:
    """One record shape: fields in key order, one ``Struct`` for all their values."""

    def __init__(self, fields: Sequence[Field]) -> None:
        self.fields: tuple[Field, ...] = tuple((str(p), str(k), s) for p, k, s in fields)
        fmt = ["<"]
        for path, kind, size in self.fields:
            if kind not in _KINDS:
                raise LogSchemaError(f"layout field {path!r}: kind {kind!r} is not one of d q ? s c")
            if kind == "s":
                if not isinstance(size, int) or not 2 <= size <= 256:
                    raise LogSchemaError(f"layout field {path!r}: a string needs a size of 2..256 bytes")
                fmt.append(f"{size}p")
            elif kind != "c":
                fmt.append(f"{_count(size)}{kind}")
        self.struct = struct.Struct("".join(fmt))
        self.size = self.struct.size
        self._plan = self._compile()

    def as_json(self) -> list:
        return [list(f) for f in self.fields]

    def _compile(self) -> tuple:
        """(key path, kind, size, index of the first value) per field, for :meth:`message`."""
        plan, i = [], 0
        for path, kind, size in self.fields:
            plan.append((tuple(path.split(".")), kind, size, i))
            if kind != "c":
                i += 1 if kind == "s" else _count(size)
        return tuple(plan)

    def message(self, data: bytes) -> dict:
        """The dict whose values ``data`` holds (the message the tick used to build)."""
        values = self.struct.unpack(data)
        out: dict = {}
        for keys, kind, size, i in self._plan:
            if kind == "c":
                value = size
            elif kind == "s":
                value = values[i].decode("utf-8", "replace")
            elif not size:
                value = values[i]
            elif isinstance(size, list):
                rows, cols = size
                value = [list(values[i + r * cols : i + (r + 1) * cols]) for r in range(rows)]
            else:
                value = list(values[i : i + size])
            target = out
            for key in keys[:-1]:
                target = target.setdefault(key, {})
            target[keys[-1]] = value
        return out


class PackedFormat:
    """The layouts of one packed channel (told apart by their packed size)."""

    def __init__(self, layouts: Sequence[Layout]) -> None:
        if not layouts:
            raise LogSchemaError("a packed channel needs at least one layout")
        self.layouts = tuple(layouts)
        self._by_size = {layout.size: layout for layout in self.layouts}
        if len(self._by_size) != len(self.layouts):
            raise LogSchemaError("the layouts of a packed channel must differ in packed size")

    def metadata(self) -> str:
        """The channel metadata value that carries the layouts (JSON)."""
        return orjson.dumps([layout.as_json() for layout in self.layouts]).decode()

    @classmethod
    def from_metadata(cls, text: str) -> PackedFormat:
        try:
            layouts = orjson.loads(text)
            return cls([Layout([tuple(f) for f in fields]) for fields in layouts])
        except (orjson.JSONDecodeError, TypeError, ValueError) as exc:
            raise ValueError(f"packed channel layouts do not read: {exc}") from exc

    def message(self, data: bytes) -> dict:
        layout = self._by_size.get(len(data))
        if layout is None:
            raise ValueError(f"a packed record of {len(data)} bytes matches none of the channel's layouts")
        return layout.message(data)

    def json(self, data: bytes) -> bytes:
        return orjson.dumps(self.message(data))


def layout_of(message: Mapping[str, Any], *, prefix: str = "", strings: int = 32) -> list[Field]:
    """The layout of a message like ``message`` (its first instance): floats ``d``, ints ``q``,
    bools ``?``, strings ``s`` of ``strings`` bytes, tuples/lists of one number type as lists
    (of lists), dicts as nested keys. A ``TypeError`` for anything else (None, mixed lists):
    such a message stays a JSON ``write``."""
    fields: list[Field] = []
    for key, value in message.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            fields += layout_of(value, prefix=path + ".", strings=strings)
        elif isinstance(value, str):
            fields.append((path, "s", strings))
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
            kind = _number_kind(value[0][0]) if value[0] else None
            if kind is None or any(len(row) != len(value[0]) for row in value):
                raise TypeError(f"{path}: not a rectangular list of numbers")
            fields.append((path, kind, [len(value), len(value[0])]))
        elif isinstance(value, (list, tuple)):
            kinds = {_number_kind(v) for v in value}
            if len(kinds) != 1 or None in kinds:
                raise TypeError(f"{path}: not a non-empty list of one number type")
            fields.append((path, kinds.pop(), len(value)))
        else:
            kind = _number_kind(value)
            if kind is None:
                raise TypeError(f"{path}: {type(value).__name__} does not pack")
            fields.append((path, kind, 0))
    return fields


def _number_kind(value: Any) -> str | None:
    if isinstance(value, bool):
        return "?"
    if isinstance(value, int):
        return "q"
    if isinstance(value, float):
        return "d"
    return None


def flat_values(message: Mapping[str, Any]) -> list:
    """The values of ``message`` in layout order, flattened (what the layout's Struct packs;
    strings encoded). Slow and generic: for first messages and tests, not the tick."""
    out: list = []
    for value in message.values():
        if isinstance(value, Mapping):
            out += flat_values(value)
        elif isinstance(value, str):
            out.append(value.encode())
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
            for row in value:
                out.extend(row)
        elif isinstance(value, (list, tuple)):
            out.extend(value)
        else:
            out.append(_NAN if value is None else value)
    return out


def declare_packed(recorder: Any, topic: str, message: Mapping[str, Any], data: bytes, *, schema_name: str | None = None) -> int:
    """Declare ``topic`` as a packed channel from its first ``message`` and check that ``data``,
    what the caller's own packer made of the same values, is what the layout packs (a packer
    that drifted from the message it replaces fails here, on the first record, not in a log
    that expands to wrong values). The channel id for ``recorder.append``."""
    channel_id, layout = recorder.packed_channel_like(topic, message, schema_name=schema_name)
    check_packer(topic, layout, message, data)
    return channel_id


def check_packer(topic: str, layout: Layout, message: Mapping[str, Any], data: bytes) -> None:
    """A :class:`LogSchemaError` unless ``data`` is what ``layout`` packs of ``message``'s values."""
    try:
        expected = layout.struct.pack(*flat_values(message))
    except struct.error as exc:
        raise LogSchemaError(f"message on {topic!r} does not pack in its layout: {exc}") from exc
    if data != expected:
        raise LogSchemaError(f"the packer of {topic!r} does not pack the values of its first message as its layout does")
