"""Open-loop runs of the plant: the full-thrust step response and the decoupled-vs-6-DOF comparison."""

from __future__ import annotations

import math

import numpy as np

from cuv_hil.config import with_overrides
from cuv_hil.plant.environment import still_water
from cuv_hil.plant.params import VehicleParams
from cuv_hil.plant.thrusters import duty_to_thrust_n
from cuv_hil.plant.vehicle import Vehicle

_MS = 1_000_000


def terminal_surge_speed_mps(params: VehicleParams, force_n: float) -> float:
    """u with X_u·u + X_u|u|·|u|·u = F (the positive root, mirrored for F < 0)."""
    s = params.hydrodynamics.surge
    a, b = s.drag_linear_kg_s, s.drag_quadratic_kg_m
    f = abs(force_n)
    u = f / a if b == 0 else (-a + math.sqrt(a * a + 4 * b * f)) / (2 * b)
    return math.copysign(u, force_n)


def rise_time_no_lag_s(params: VehicleParams, force_n: float, fraction: float) -> float:
    """Closed form time from rest to ``fraction`` of the terminal speed, thrust applied instantly (eq. 22).

    m·u̇ = b·(u∞ - u)·(u + u₂) with u₂ = u∞ + a/b, so t = m/(b·(u∞ + u₂))·ln(u∞·(u₂ + u)/(u₂·(u∞ - u))).
    """
    s = params.hydrodynamics.surge
    m, a, b = s.mass_kg, s.drag_linear_kg_s, s.drag_quadratic_kg_m
    u_inf = abs(terminal_surge_speed_mps(params, force_n))
    if u_inf == 0.0:
        return math.nan
    u = fraction * u_inf
    if b == 0:
        return -m / a * math.log(1.0 - fraction)
    u2 = u_inf + a / b
    return m / (b * (u_inf + u2)) * math.log(u_inf * (u2 + u) / (u2 * (u_inf - u)))


def _surge_run(params: VehicleParams, thrust_n: float, duration_s: float, model: str) -> tuple[np.ndarray, np.ndarray]:
    vehicle = Vehicle(params, model, still_water(), eta0=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0))
    # the verticals hold the depth: each carries a quarter of the net buoyancy
    hold = params.rigid_body.net_buoyancy_n / 4.0
    demand = (thrust_n, thrust_n, hold, hold, hold, hold)
    steps = round(duration_s * 1000)
    t = np.empty(steps + 1)
    u = np.empty(steps + 1)
    t[0], u[0] = 0.0, 0.0
    for i in range(1, steps + 1):
        vehicle.step(demand, _MS)
        t[i], u[i] = i * 1e-3, vehicle.truth().nu[0]
    return t, u


def _first_crossing_s(t: np.ndarray, u: np.ndarray, level: float) -> float | None:
    above = np.nonzero(np.abs(u) >= level)[0]
    if level == 0.0 or len(above) == 0:
        return None
    i = int(above[0])
    if i == 0:
        return 0.0
    u0, u1 = abs(u[i - 1]), abs(u[i])
    return float(t[i - 1] + (level - u0) / (u1 - u0) * (t[i] - t[i - 1]))


def step_response(params: VehicleParams, duty_pct: float, duration_s: float, model: str = "decoupled") -> dict:
    """Both horizontal thrusters at ``duty_pct`` from rest: terminal speed and the time to 99 % of it."""
    thrust_n = duty_to_thrust_n(duty_pct, params.thrusters.fit)
    force_n = 2.0 * thrust_n
    u_inf = terminal_surge_speed_mps(params, force_n)
    level = 0.99 * abs(u_inf)
    t, u = _surge_run(params, thrust_n, duration_s, model)
    no_lag = with_overrides(params, {"thrusters.time_constant_s": 0.0})
    t0, u0 = _surge_run(no_lag, thrust_n, duration_s, model)
    samples = [(float(t[i]), float(u[i])) for i in range(0, len(t), 500)]
    return {
        "vehicle": params.name,
        "model": model,
        "duty_pct": duty_pct,
        "thrust_per_thruster_n": thrust_n,
        "surge_force_n": force_n,
        "duration_s": duration_s,
        "terminal_speed_mps": u_inf,
        "final_speed_mps": float(u[-1]),
        "thrust_time_constant_s": params.thrusters.time_constant_s,
        "t99_s": _first_crossing_s(t, u, level),
        "t99_no_lag_s": _first_crossing_s(t0, u0, level),
        "t99_no_lag_closed_form_s": None if u_inf == 0 else rise_time_no_lag_s(params, force_n, 0.99),
        "note": "t99 = first time |u| >= 0.99·|terminal|, None if not reached within the duration; the paper's "
        "'about four seconds' is of full thrust with its (unstated) thruster response",
        "samples_t_s_u_mps": samples,
    }


def turning_demand(t_s: float, hold_n: float) -> tuple[float, float, float, float, float, float]:
    """The comparison manoeuvre: 10 s full ahead, 25 s turning to starboard, 25 s to port; depth held."""
    hl, hr = (42.55, 42.55) if t_s < 10 else (42.55, 15.0) if t_s < 35 else (20.0, 42.55)
    return (hl, hr, hold_n, hold_n, hold_n, hold_n)


def compare_models(params: VehicleParams, duration_s: float = 60.0, every_s: float = 5.0) -> dict:
    """Fly the turning manoeuvre with both models; how far apart their tracks end up (the decoupling's cost)."""
    hold = params.rigid_body.net_buoyancy_n / 4.0
    vehicles = {m: Vehicle(params, m, still_water(), eta0=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0)) for m in ("decoupled", "sixdof")}
    every = round(every_s * 1000)
    rows = []
    worst = {"horizontal_m": 0.0, "depth_m": 0.0, "heading_rad": 0.0, "speed_mps": 0.0, "roll_rad": 0.0, "pitch_rad": 0.0}
    for i in range(1, round(duration_s * 1000) + 1):
        demand = turning_demand((i - 1) * 1e-3, hold)
        for v in vehicles.values():
            v.step(demand, _MS)
        a, b = vehicles["decoupled"].truth(), vehicles["sixdof"].truth()
        gap = {
            "horizontal_m": math.hypot(a.eta[0] - b.eta[0], a.eta[1] - b.eta[1]),
            "depth_m": abs(a.eta[2] - b.eta[2]),
            "heading_rad": abs(math.remainder(a.eta[5] - b.eta[5], math.tau)),
            "speed_mps": abs(math.hypot(a.nu[0], a.nu[1]) - math.hypot(b.nu[0], b.nu[1])),
            "roll_rad": abs(b.eta[3]),
            "pitch_rad": abs(b.eta[4]),
        }
        for key, value in gap.items():
            worst[key] = max(worst[key], value)
        if i % every == 0:
            rows.append({"t_s": i * 1e-3, **gap})
    a, b = vehicles["decoupled"].truth(), vehicles["sixdof"].truth()
    return {
        "vehicle": params.name,
        "manoeuvre": "10 s full ahead, 25 s HL 42.55 N / HR 15 N, 25 s HL 20 N / HR 42.55 N; verticals hold depth",
        "duration_s": duration_s,
        "sixdof_terms": {"coriolis": params.sixdof.coriolis, "off_diagonal": params.sixdof.off_diagonal},
        "final": {"decoupled_eta": list(a.eta), "sixdof_eta": list(b.eta)},
        "max_gap": worst,
        "gap_over_time": rows,
    }
