"""Fast constructors for the frozen slotted dataclasses the control step makes at 250 Hz.

A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` (to get past
its own guard), a type lookup per field: ~2.5 µs for a ten-field ``NavEstimate`` on this
project's host, and the step makes an estimate per tick. Here the fields are set without the
guard (``fast_constructor``); the instance is the same (same class, same frozen guard
afterwards, equal to and hashing like one made by ``cls(...)``).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Callable


def fast_constructor(cls: type) -> Callable[..., object]:
    """``cls(*fields)`` for a frozen slotted dataclass, every field given positionally, at a fraction of the cost.

    The fields are stored into an instance of a twin class with the same slots and no frozen
    guard (plain attribute stores, the cheapest there are), which then becomes a ``cls``
    (``__class__`` assignment between classes of the same layout): half the cost of calling
    each slot's descriptor. A class of another shape gets the descriptors' way.
    """
    names = [f.name for f in fields(cls)]
    args = ", ".join(names)
    if cls.__bases__ == (object,) and tuple(getattr(cls, "__slots__", ())) == tuple(names):
        twin = type(f"_{cls.__name__}Fields", (), {"__slots__": tuple(names)})
        body = "".join(f"\n    o.{n} = {n}" for n in names)
        source = f"def make({args}):\n    o = _new(_twin){body}\n    o.__class__ = _cls\n    return o\n"
        namespace = {"_new": object.__new__, "_twin": twin, "_cls": cls}
    else:
        setters = {f"_set_{n}": cls.__dict__[n].__set__ for n in names}
        body = "".join(f"\n    _set_{n}(o, {n})" for n in names)
        source = f"def make({args}):\n    o = _new(_cls){body}\n    return o\n"
        namespace = {"_new": object.__new__, "_cls": cls, **setters}
    exec(compile(source, f"<fast constructor of {cls.__name__}>", "exec"), namespace)  # noqa: S102
    return namespace["make"]
