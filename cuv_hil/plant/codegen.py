"""Straight-line float code built from coefficient tables, for the single-vehicle paths.

A physics step in pure Python costs ~40 ns per float operation and ~1 µs per numpy
call, so the per-step functions are plain float arithmetic with the constants written
in. Which terms exist (a coupling switched off, a thruster that drives no roll) is
known when a model is built, so the code is assembled then, with the zero terms left
out, instead of multiplying by zero on every step. The source stays readable
(``source`` attribute of every compiled function) for review and debugging.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Sequence


def const(value: float) -> str:
    """A float literal that round-trips exactly."""
    return repr(float(value))


def magnitude(name: str) -> str:
    """|name| as an expression, bit for bit ``abs(name)`` (0.0 - x also maps -0.0 to 0.0), without a call.

    A builtin call costs CPython about as much as three float operations; the drag
    terms take a magnitude per DOF per RK4 stage. ``name`` must be a plain name (read twice).
    """
    if not name.isidentifier():
        raise ValueError(f"magnitude({name!r}): needs a plain name, it is read twice")
    return f"({name} if {name} > 0.0 else 0.0 - {name})"


def sparse_sum(terms: Sequence[tuple[float, str]]) -> str:
    """``c1*x1 + c2*x2 ...`` over the non-zero coefficients ("0.0" when none); unit factors written bare."""
    parts: list[str] = []
    for coeff, name in terms:
        if coeff == 0.0:
            continue
        if coeff == 1.0:
            text = f"+ {name}"
        elif coeff == -1.0:
            text = f"- {name}"
        elif coeff < 0:
            text = f"- {const(-coeff)} * {name}"
        else:
            text = f"+ {const(coeff)} * {name}"
        parts.append(text)
    if not parts:
        return "0.0"
    head = parts[0]
    head = head[2:] if head.startswith("+ ") else "-" + head[2:]
    return " ".join([head, *parts[1:]])


def compile_function(name: str, args: Sequence[str], body: Sequence[str], namespace: dict | None = None) -> Callable:
    """Compile ``def name(args): body`` (body lines without indentation); ``namespace`` gives globals (e.g. math).

    The functions are pure, so one compiled function serves every model built from the
    same parameters (a campaign builds thousands of vehicles; compiling costs ~1 ms).
    """
    return _compiled(name, tuple(args), tuple(body), tuple(sorted((namespace or {}).items())))


@lru_cache(maxsize=512)
def _compiled(name: str, args: tuple[str, ...], body: tuple[str, ...], namespace: tuple) -> Callable:
    source = f"def {name}({', '.join(args)}):\n" + "".join(f"    {line}\n" for line in body)
    scope: dict = dict(namespace)
    exec(compile(source, f"<cuv_hil generated {name}>", "exec"), scope)  # noqa: S102 - our own generated source
    fn = scope[name]
    fn.source = source
    return fn


def linear_map(rows: Sequence[Sequence[float]], name: str = "linear_map") -> Callable[[Sequence[float]], tuple]:
    """``f(x) -> tuple(rows @ x)`` with the zero entries skipped."""
    n_in = len(rows[0]) if rows else 0
    names = [f"x{j}" for j in range(n_in)]
    body = [f"{', '.join(names)}{',' if n_in == 1 else ''} = x"] if n_in else []
    exprs = [sparse_sum(list(zip(row, names))) for row in rows]
    body.append(f"return ({', '.join(exprs)}{',' if len(exprs) == 1 else ''})")
    return compile_function(name, ["x"], body)


@dataclass(frozen=True)
class DerivativeSpec:
    """A derivative ``f(x, *inputs) -> dx/dt`` as straight-line code, for ``compile_derivative``
    and for integrators that inline it (``integrator.rk4_fused``).

    ``states``: the local names x unpacks to; a name starting with "_" is not read by the
    body (positions, say), so an integrator need not form its stage values. ``prologue``:
    lines that read only the inputs (unpacking them), hoisted out of the stages. ``body``:
    lines computing temporaries. ``result``: one expression per state. ``force``: if given,
    the names the first input (the generalised force) unpacks to, before the prologue; a
    caller that forms the force itself (``force_lines``) assigns these names instead.
    """

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    prologue: tuple[str, ...]
    body: tuple[str, ...]
    result: tuple[str, ...]
    namespace: dict = field(default_factory=dict)
    force: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.result) != len(self.states):
            raise ValueError(f"{self.name}: {len(self.result)} results for {len(self.states)} states")
        if self.force and not self.inputs:
            raise ValueError(f"{self.name}: force names {self.force} but no input to unpack them from")

    def head(self) -> list[str]:
        """The lines that unpack the inputs (the force first, if named)."""
        return ([f"{', '.join(self.force)}{',' if len(self.force) == 1 else ''} = {self.inputs[0]}"] if self.force else []) \
            + list(self.prologue)


def tuple_of(items: Sequence[str]) -> str:
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def compile_derivative(spec: DerivativeSpec) -> Callable:
    body = [f"{', '.join(spec.states)}{',' if len(spec.states) == 1 else ''} = x", *spec.head(), *spec.body,
            f"return {tuple_of(spec.result)}"]
    return compile_function(spec.name, ["x", *spec.inputs], body, spec.namespace)


def force_lines(spec: DerivativeSpec, rows: Sequence[Sequence[float]], thrust: Sequence[str]) -> list[str]:
    """Lines assigning ``spec.force`` = rows · thrust (the names of the thrust expressions), zero terms left out.

    The same sums as ``linear_map(rows)``, so a function that inlines them computes
    bit for bit what calling the map and then the derivative computes.
    """
    if len(rows) != len(spec.force):
        raise ValueError(f"{spec.name}: {len(rows)} force rows for the {len(spec.force)} force names {spec.force}")
    return [f"{name} = {sparse_sum(list(zip(row, thrust)))}" for name, row in zip(spec.force, rows)]


def compile_derivative_of_thrust(spec: DerivativeSpec, rows: Sequence[Sequence[float]], name: str) -> Callable:
    """``f(x, thrust, *other_inputs)``: the derivative with the force rows · thrust formed inside (one call, no τ tuple)."""
    if not spec.force:
        raise ValueError(f"{spec.name}: no force names to assign")
    n = len(rows[0])
    thrust = [f"_th{j}" for j in range(n)]
    body = [f"{', '.join(spec.states)}{',' if len(spec.states) == 1 else ''} = x",
            f"{', '.join(thrust)}{',' if n == 1 else ''} = thrust", *force_lines(spec, rows, thrust), *spec.prologue,
            *spec.body, f"return {tuple_of(spec.result)}"]
    return compile_function(name, ["x", "thrust", *spec.inputs[1:]], body, spec.namespace)


def compile_truth_parts(spec: DerivativeSpec, rows: Sequence[Sequence[float]], eta_index: Sequence[int | None],
                        nu_index: Sequence[int | None], name: str) -> Callable:
    """``f(x, thrust, *other_inputs) -> (eta, nu, nu_dot)``: the state as η and ν and the rate of ν, in one call.

    ``eta_index`` / ``nu_index``: for each of the six components, the state index it is, or
    None for a component the model holds at 0.0. The same values as ``eta_nu(x)`` and the
    ν part of ``compile_derivative_of_thrust(spec, rows)(x, thrust, ...)`` (test).
    """
    if not spec.force:
        raise ValueError(f"{spec.name}: no force names to assign")
    n = len(rows[0])
    thrust = [f"_th{j}" for j in range(n)]
    states = [f"_s{i}" for i in range(len(spec.states))]
    body = [f"{', '.join(states)}{',' if len(states) == 1 else ''} = x",
            *(f"{name_} = {s_}" for name_, s_ in zip(spec.states, states) if not name_.startswith("_")),
            f"{', '.join(thrust)}{',' if n == 1 else ''} = thrust", *force_lines(spec, rows, thrust), *spec.prologue,
            *spec.body, *(f"_d{i} = {spec.result[i]}" for i in nu_index if i is not None)]

    def pick(prefix: str, index: Sequence[int | None]) -> str:
        return tuple_of(["0.0" if i is None else f"{prefix}{i}" for i in index])

    result = f"return {pick('_s', eta_index)}, {pick('_s', nu_index)}, {pick('_d', nu_index)}"
    return compile_function(name, ["x", "thrust", *spec.inputs[1:]], [*live_lines(body, result), result], spec.namespace)


_NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")


def live_lines(lines: Sequence[str], *uses: str) -> list[str]:
    """``lines`` (assignments ``a, b = expr``, several per line with "; ") without the
    assignments no later line nor ``uses`` reads: the rates of the positions, say, which a
    truth snapshot does not report, and the trigonometry only they need."""
    needed = set(_NAME.findall(" ".join(uses)))
    kept: list[str] = []
    for line in reversed(lines):
        statements = []
        for statement in reversed(line.split("; ")):
            target, _, value = statement.partition(" = ")
            names = [t.strip() for t in target.split(",") if t.strip()]
            if not value or any(t in needed for t in names):
                statements.append(statement)
                needed.update(_NAME.findall(value or statement))
        if statements:
            kept.append("; ".join(reversed(statements)))
    return kept[::-1]


def frozen_constructor(cls: type) -> Callable:
    """``make(*values)``: an instance of the frozen, slotted dataclass ``cls``, fields in order, without ``__init__``.

    A frozen dataclass's generated ``__init__`` stores each field through
    ``object.__setattr__`` (looked up per field), which for the six fields of a truth
    snapshot costs more than the RK4 step's arithmetic. This stores through the slots'
    own descriptors: the same object (``==``, frozen against assignment, test), for the
    per-step snapshots and samples. No defaults or ``__post_init__`` (refused).
    """
    import dataclasses

    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__}: frozen_constructor needs a frozen dataclass with slots")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: has __post_init__, which this constructor would skip")
    names = [f.name for f in dataclasses.fields(cls)]
    if any(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
           for f in dataclasses.fields(cls)):
        raise TypeError(f"{cls.__name__}: fields with defaults are not supported")
    namespace = {"_new": object.__new__, "_cls": cls, **{f"_set_{n}": getattr(cls, n).__set__ for n in names}}
    body = ["o = _new(_cls)", *(f"_set_{n}(o, {n})" for n in names), "return o"]
    source = f"def make_{cls.__name__}({', '.join(names)}):\n" + "".join(f"    {line}\n" for line in body)
    exec(compile(source, f"<cuv_hil generated make_{cls.__name__}>", "exec"), namespace)  # noqa: S102 - our own source
    make = namespace[f"make_{cls.__name__}"]
    make.source = source
    return make
