"""Shared helpers of the plant tests: run a vehicle open loop."""

from __future__ import annotations

import numpy as np

from cuv_hil.plant.environment import Environment, still_water
from cuv_hil.plant.params import EnvironmentParams, VehicleParams, load_vehicle
from cuv_hil.plant.state import Truth
from cuv_hil.plant.vehicle import Vehicle

PARAMS = load_vehicle()
MS = 1_000_000


def run(
    thrust_n,
    seconds: float,
    *,
    model: str = "decoupled",
    params: VehicleParams = PARAMS,
    eta0=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0),
    nu0=(0.0,) * 6,
    environment: Environment | None = None,
    dt_ns: int = MS,
    every_s: float | None = None,
) -> list[Truth]:
    """Truths at every ``every_s`` (and the last one); ``thrust_n`` a 6-tuple or a function of t [s]."""
    vehicle = Vehicle(params, model, environment or still_water(), eta0=eta0, nu0=nu0)
    steps = round(seconds * 1e9 / dt_ns)
    every = max(1, round((every_s or seconds) * 1e9 / dt_ns))
    out = [vehicle.truth()]
    for i in range(1, steps + 1):
        vehicle.step(thrust_n(vehicle.t_ns * 1e-9) if callable(thrust_n) else thrust_n, dt_ns)
        if i % every == 0 or i == steps:
            out.append(vehicle.truth())
    return out


def environment(mean=(0.0, 0.0, 0.0), sigma=(0.0, 0.0, 0.0), tau_s: float = 30.0, seed: int = 1) -> Environment:
    params = EnvironmentParams.model_validate(
        {"current": {"mean_ned_mps": mean, "sigma_ned_mps": sigma, "time_constant_s": tau_s}}
    )
    return Environment(params, np.random.default_rng(seed))
