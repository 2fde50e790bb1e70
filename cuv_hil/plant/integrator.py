"""Fixed-step integration of pure derivative functions ``f(x, *args) -> dx/dt`` on float tuples.

The inputs ``args`` (generalised force, current) are held over the step: the vehicle
changes them between steps only. Classic fourth-order Runge-Kutta: the global error
falls 16-fold when the step is halved (tests/test_plant_integrator.py).

``rk4_stepper(n, n_inputs)`` is the same RK4 unrolled for states of length n and a
fixed number of inputs (built once per shape): on a 1 ms physics step the loop-and-zip
form, and even ``*args`` passing, cost more than the vehicle model itself.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

from cuv_hil.plant.codegen import compile_function

State = tuple[float, ...]
Derivative = Callable[..., State]
Stepper = Callable[..., State]


def rk4_step(f: Derivative, x: State, h: float, *args: object) -> State:
    """One RK4 step of length ``h`` [s] (reference form, any state length)."""
    h2 = 0.5 * h
    k1 = f(x, *args)
    k2 = f(tuple([a + h2 * b for a, b in zip(x, k1)]), *args)
    k3 = f(tuple([a + h2 * b for a, b in zip(x, k2)]), *args)
    k4 = f(tuple([a + h * b for a, b in zip(x, k3)]), *args)
    h6 = h / 6.0
    return tuple([a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)])


@lru_cache(maxsize=None)
def rk4_stepper(n: int, n_inputs: int = 2) -> Stepper:
    """``step(f, x, h, *inputs)``: the arithmetic of :func:`rk4_step`, unrolled for len(x) == n."""
    idx = range(n)
    inputs = "".join(f", in{i}" for i in range(n_inputs))

    def names(prefix: str) -> str:
        return ", ".join(f"{prefix}{i}" for i in idx) + ("," if n == 1 else "")

    def stage(prefix: str, factor: str) -> str:
        return "(" + ", ".join(f"x{i} + {factor} * {prefix}{i}" for i in idx) + ("," if n == 1 else "") + ")"

    body = [
        f"{names('x')} = x",
        "h2 = 0.5 * h",
        f"{names('a')} = f(x{inputs})",
        f"{names('b')} = f({stage('a', 'h2')}{inputs})",
        f"{names('c')} = f({stage('b', 'h2')}{inputs})",
        f"{names('d')} = f({stage('c', 'h')}{inputs})",
        "h6 = h / 6.0",
        "return (" + ", ".join(f"x{i} + h6 * (a{i} + 2.0 * (b{i} + c{i}) + d{i})" for i in idx) + ("," if n == 1 else "") + ")",
    ]
    return compile_function(f"rk4_step_{n}_{n_inputs}", ["f", "x", "h", *(f"in{i}" for i in range(n_inputs))], body)
