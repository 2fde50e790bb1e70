"""Fixed-step integration of pure derivative functions ``f(x, *inputs) -> dx/dt`` on float tuples.

The inputs (generalised force, current) are held over the step: the vehicle changes
them between steps only. Classic fourth-order Runge-Kutta: the global error falls
16-fold when the step is halved (tests/test_plant_integrator.py).

``rk4_step`` is the scheme as written in textbooks, for any derivative function.
``rk4_fused(spec)`` is the same arithmetic built once per model from the derivative's
straight-line code (``codegen.DerivativeSpec``): the four evaluations are inlined, the
input unpacking is hoisted, and the stage values of states the derivative never reads
(positions) are not formed. On a 1 ms physics step that halves the cost: function calls,
tuple packing and zip loops cost more in CPython than the vehicle model's arithmetic.
"""

from __future__ import annotations

from typing import Callable, Sequence

from cuv_hil.plant.codegen import DerivativeSpec, compile_function, force_lines, tuple_of

State = tuple[float, ...]
Derivative = Callable[..., State]
Stepper = Callable[..., State]


def rk4_step(f: Derivative, x: State, h: float, *inputs: object) -> State:
    """One RK4 step of length ``h`` [s]."""
    h2 = 0.5 * h
    k1 = f(x, *inputs)
    k2 = f(tuple([a + h2 * b for a, b in zip(x, k1)]), *inputs)
    k3 = f(tuple([a + h2 * b for a, b in zip(x, k2)]), *inputs)
    k4 = f(tuple([a + h * b for a, b in zip(x, k3)]), *inputs)
    h6 = h / 6.0
    return tuple([a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)])


def rk4_fused(spec: DerivativeSpec) -> Stepper:
    """``step(x, h, *inputs)``: :func:`rk4_step` of ``compile_derivative(spec)``, inlined."""
    return compile_function(f"rk4_{spec.name}", ["x", "h", *spec.inputs], _rk4_lines(spec, spec.head()), spec.namespace)


def rk4_lagged(spec: DerivativeSpec, force_rows: Sequence[Sequence[float]]) -> Stepper:
    """``step(x, h, demand, thrust, weight, *other_inputs)``: one RK4 step with the force held at
    τ = force_rows · (demand + (thrust - demand)·weight), formed inside.

    That is the thrust lag's mean over the step (``thrusters.lag_factors``) mapped to the
    model's generalised force, exactly as ``Vehicle`` would form the mean thrusts, call the
    force map and then :func:`rk4_fused`'s stepper (bit for bit, test): one call per RK4
    step instead of three, and no thrust or τ tuple.
    """
    if not spec.force:
        raise ValueError(f"{spec.name}: rk4_lagged needs the spec's force names")
    n = len(force_rows[0])
    d, t, m = ([f"_rk_{c}{j}" for j in range(n)] for c in "dtm")
    one = "," if n == 1 else ""
    head = [f"{', '.join(d)}{one} = demand", f"{', '.join(t)}{one} = thrust",
            *(f"{m[j]} = {d[j]} + ({t[j]} - {d[j]}) * weight" for j in range(n)),
            *force_lines(spec, force_rows, m), *spec.prologue]
    return compile_function(f"rk4_lagged_{spec.name}", ["x", "h", "demand", "thrust", "weight", *spec.inputs[1:]],
                            _rk4_lines(spec, head), spec.namespace)


def _rk4_lines(spec: DerivativeSpec, head: list[str]) -> list[str]:
    n = len(spec.states)
    x = [f"_rk_x{i}" for i in range(n)]  # the integrator's names cannot collide with a model's
    k = [[f"_rk_k{s}_{i}" for i in range(n)] for s in range(4)]
    read = [i for i, name in enumerate(spec.states) if not name.startswith("_")]
    lines = [*head, f"{', '.join(x)}{',' if n == 1 else ''} = x", "_rk_h2 = 0.5 * h"]
    for stage, factor in enumerate((None, "_rk_h2", "_rk_h2", "h")):
        # one assignment per name: a k-tuple built and unpacked again costs more than the stores
        # (no value below reads a name assigned beside it, so the order does not matter)
        for i in read:
            lines.append(f"{spec.states[i]} = {x[i] if factor is None else f'{x[i]} + {factor} * {k[stage - 1][i]}'}")
        lines += spec.body
        lines += [f"{k[stage][i]} = {expr}" for i, expr in enumerate(spec.result)]
    lines.append("_rk_h6 = h / 6.0")
    lines.append(
        "return " + tuple_of([f"{x[i]} + _rk_h6 * ({k[0][i]} + 2.0 * ({k[1][i]} + {k[2][i]}) + {k[3][i]})" for i in range(n)])
    )
    return lines
