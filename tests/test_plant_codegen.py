"""Generated straight-line code: the sparse products are the matrix products, zero terms absent."""

from __future__ import annotations

import numpy as np
import pytest

import dataclasses

from cuv_hil.plant.codegen import (compile_derivative_of_thrust, compile_function, compile_truth_parts, const,
                                  frozen_constructor, linear_map, live_lines, magnitude, sparse_sum)
from cuv_hil.plant.decoupled import DecoupledDynamics
from cuv_hil.plant.params import load_vehicle
from cuv_hil.plant.sixdof import SixDofDynamics
from cuv_hil.plant.samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from cuv_hil.plant.state import Truth


def test_sparse_sum_writes_only_non_zero_terms():
    assert sparse_sum([(0.0, "a"), (0.0, "b")]) == "0.0"
    assert sparse_sum([(1.0, "a"), (-1.0, "b"), (0.0, "c")]) == "a - b"
    assert sparse_sum([(-2.5, "a"), (0.1, "b")]) == "-2.5 * a + 0.1 * b"
    assert sparse_sum([(-1.0, "a")]) == "-a"


def test_constants_round_trip_exactly():
    for value in (0.1, 1 / 3, -2.05e-17, 150.3):
        assert float(const(value)) == value


@pytest.mark.parametrize("shape", [(6, 6), (4, 6), (1, 3), (3, 1)])
def test_linear_map_equals_the_matrix_product(shape):
    rng = np.random.default_rng(5)
    m = rng.normal(size=shape)
    m[rng.random(shape) < 0.4] = 0.0
    m[0, 0] = 1.0
    f = linear_map(m.tolist())
    x = rng.normal(size=shape[1])
    assert np.allclose(f(tuple(x)), m @ x, rtol=1e-14, atol=1e-14)
    assert len(f(tuple(x))) == shape[0]


def test_compiled_function_keeps_its_source():
    f = compile_function("twice", ["x"], ["return 2.0 * x"])
    assert f(3.0) == 6.0 and "def twice(x):" in f.source


def test_magnitude_is_abs_bit_for_bit():
    f = compile_function("mag", ["x"], [f"return {magnitude('x')}"])
    for x in (0.0, -0.0, 1.5, -1.5, 1e-310, -1e-310, float("inf"), -float("inf")):
        assert repr(f(x)) == repr(abs(x))
    assert f(float("nan")) != f(float("nan"))
    with pytest.raises(ValueError, match="plain name"):
        magnitude("a + b")


@pytest.mark.parametrize("cls", [Truth, ImuSample, MagSample, PressureSample, DvlSample, GpsSample])
def test_frozen_constructor_builds_the_same_frozen_object(cls):
    values = [i + 0.5 if f.type in ("float",) else (float(i),) * (6 if "Vec6" in str(f.type) else 3)
              for i, f in enumerate(dataclasses.fields(cls))]
    values[0] = 7  # t_ns
    made, built = frozen_constructor(cls)(*values), cls(*values)
    assert made == built and type(made) is cls and repr(made) == repr(built)
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.t_ns = 8


def test_frozen_constructor_refuses_what_it_cannot_build():
    @dataclasses.dataclass(slots=True)
    class Mutable:
        a: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class WithDefault:
        a: int = 0

    for cls in (Mutable, WithDefault):
        with pytest.raises(TypeError):
            frozen_constructor(cls)


def test_live_lines_drop_what_nothing_reads():
    lines = ["a = x * 2", "b = y; c = a + 1", "d, e = c, b", "f = 3"]
    assert live_lines(lines, "return d") == ["a = x * 2", "b = y; c = a + 1", "d, e = c, b"]  # d, e read c and b
    assert live_lines(lines, "return b") == ["b = y"]
    assert live_lines(lines, "return f + c") == ["a = x * 2", "c = a + 1", "f = 3"]
    assert live_lines(lines, "return 0") == []


@pytest.mark.parametrize("model", [DecoupledDynamics, SixDofDynamics])
@pytest.mark.parametrize("current", [True, False])
def test_truth_parts_are_eta_nu_and_the_rate_of_nu(model, current):
    dyn = model(load_vehicle(), current=current)
    specs = [dyn.spec] + ([dyn.zero_state_spec[1]] if dyn.zero_state_spec else [])
    nu0 = (0.3, 0.0 if dyn.zero_state_spec else 0.02, 0.05, 0.01, -0.02, 0.1)
    x = dyn.state_from((1.0, -2.0, 3.0, 0.05, -0.03, 0.2), nu0)
    thrust, water = (42.55, -10.0, 5.0, 4.0, -6.0, 5.0), ((0.1, -0.05, 0.01) if current else (0.0, 0.0, 0.0))
    for spec in specs:
        parts = compile_truth_parts(spec, dyn.force_rows, dyn.ETA_INDEX, dyn.NU_INDEX, "parts")
        xdot = compile_derivative_of_thrust(dyn.spec, dyn.force_rows, "f")(x, thrust, water)
        assert parts(x, thrust, water) == (*dyn.eta_nu(x), dyn.nu_of(xdot))
