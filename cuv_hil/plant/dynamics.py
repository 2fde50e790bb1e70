"""What a dynamics model offers the vehicle, and the registry that names the models.

A model holds constants only; every method is a pure function of its arguments:

- ``n_states``; ``state_from(eta, nu)`` / ``eta_nu(x)``: its state tuple <-> η, ν (6 each);
  ``nu_of(x)``: the ν part alone; ``ETA_INDEX``, ``NU_INDEX``: the state index of each
  component of η and ν (None: held at 0), for generated code;
- ``force(thrust_n)``: the generalised force it uses from the six thrusts (eq. 21 / τ = B·u),
  the sums of ``force_rows`` (the rows of B it uses), which a generated stepper inlines;
- ``derivative(x, tau, current_ned_mps)``: dx/dt; a model built with ``current=False``
  (still water) leaves the water-relative terms out and ignores the current argument;
- ``spec``: that derivative as straight-line code (``codegen.DerivativeSpec``), which the
  vehicle's integrator inlines; ``zero_state_spec``: None, or (i, spec) with a cheaper
  spec that gives the same step while state component i is exactly 0 (the decoupled
  model's sway in still water);
- ``constrain(x)``: the surface boundary (z >= 0, no upward motion at z = 0);
- ``constrain_rate(x, xdot)``: the same boundary on the rate (for ν̇ while floating).
"""

from __future__ import annotations

from typing import Callable, Protocol

from cuv_hil.errors import UserError
from cuv_hil.plant.codegen import DerivativeSpec
from cuv_hil.plant.decoupled import DecoupledDynamics
from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.sixdof import SixDofDynamics
from cuv_hil.plant.state import Vec6

State = tuple[float, ...]


class Dynamics(Protocol):
    name: str
    n_states: int
    ETA_INDEX: tuple[int | None, ...]
    NU_INDEX: tuple[int | None, ...]
    params: VehicleParams
    current: bool
    spec: DerivativeSpec
    zero_state_spec: tuple[int, DerivativeSpec] | None
    force: Callable[[Vec6], tuple[float, ...]]
    force_rows: tuple[tuple[float, ...], ...]
    derivative: Callable[[State, tuple[float, ...], tuple[float, float, float]], State]

    def state_from(self, eta: Vec6, nu: Vec6) -> State: ...

    def eta_nu(self, x: State) -> tuple[Vec6, Vec6]: ...

    def nu_of(self, x: State) -> Vec6: ...

    def constrain(self, x: State) -> State: ...

    def constrain_rate(self, x: State, xdot: State) -> State: ...


MODELS: dict[str, Callable[..., Dynamics]] = {
    DecoupledDynamics.name: DecoupledDynamics,
    SixDofDynamics.name: SixDofDynamics,
}


def make_dynamics(name: str, params: VehicleParams, *, current: bool = True) -> Dynamics:
    try:
        build = MODELS[name]
    except KeyError:
        raise UserError(f"dynamics model {name!r}: unknown; known: {', '.join(MODELS)}") from None
    return build(params, current=current)
