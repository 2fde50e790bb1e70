"""Fast constructors for the frozen slotted dataclasses the control step makes at 250 Hz.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (to get past
its own guard), a type lookup per field: ~2.5 µs for a ten-field ``NavEstimate`` on this
project's host, and the step makes one estimate and three measurements per tick. The slots'
own descriptors set the fields directly; the instance is the same (same class, same frozen
guard afterwards, equal to and hashing like one made by ``cls(...)``).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Callable


def fast_constructor(cls: type) -> Callable[..., object]:
    """``cls(*fields)`` for a frozen slotted dataclass, every field given positionally, at a fraction of the cost."""
    names = [f.name for f in fields(cls)]
    setters = {f"_set_{n}": cls.__dict__[n].__set__ for n in names}
    args = ", ".join(names)
    body = "".join(f"\n    _set_{n}(o, {n})" for n in names)
    source = f"def make({args}):\n    o = _new(_cls){body}\n    return o\n"
    namespace = {"_new": object.__new__, "_cls": cls, **setters}
    exec(compile(source, f"<fast constructor of {cls.__name__}>", "exec"), namespace)  # noqa: S102
    return namespace["make"]
