"""Thrusters: the duty -> thrust fit of §2.8, the layout -> force/moment map of eq. (21), the thrust lag.

Layout convention (body FRD, origin at the CG): thruster j at r_j pushing along the
unit vector d_j contributes the column [d_j; r_j x d_j] to the 6 x 6 configuration
matrix B (τ = B·thrust, §2.7). For the shipped layout this is eq. (21) exactly:
HL at y = -l_L pushing forward gives N = -y·τ = +l_L·τ_HL, HR gives -l_R·τ_HR, i.e. a
stronger port thruster turns the bow to starboard: positive r about the downward z
axis. Positive vertical thrust pushes the vehicle down (+w), eq. (21)'s F_w.
"""

from __future__ import annotations

import math

from cuv_hil.plant.params import ThrusterFit, ThrusterMount

DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")


def duty_to_thrust_n(duty_pct: float, fit: ThrusterFit) -> float:
    """Static map: τ = sign(D)·max(0, slope·|D| - offset), D saturated at ±max_duty (PAPER_NOTES)."""
    magnitude = min(abs(duty_pct), fit.max_duty_pct)
    thrust = fit.slope_n_per_pct * magnitude - fit.offset_n
    if thrust <= 0.0:
        return 0.0
    return thrust if duty_pct > 0 else -thrust


def max_thrust_n(fit: ThrusterFit) -> float:
    return duty_to_thrust_n(fit.max_duty_pct, fit)


def configuration_matrix(layout: tuple[ThrusterMount, ...]) -> tuple[tuple[float, ...], ...]:
    """B (6 x n, rows surge..yaw): column j = [d_j; r_j x d_j]."""
    columns = []
    for mount in layout:
        (x, y, z), (dx, dy, dz) = mount.position_m, mount.direction
        moment = (y * dz - z * dy + 0.0, z * dx - x * dz + 0.0, x * dy - y * dx + 0.0)  # + 0.0: no -0.0 in reports
        columns.append((dx, dy, dz, *moment))
    return tuple(tuple(col[i] for col in columns) for i in range(6))


def dofs_driven(layout: tuple[ThrusterMount, ...], tol: float = 1e-12) -> dict[str, tuple[str, ...]]:
    """Which DOF each thruster drives (non-zero entries of its column of B)."""
    b = configuration_matrix(layout)
    return {
        mount.name: tuple(DOF_NAMES[i] for i in range(6) if abs(b[i][j]) > tol) for j, mount in enumerate(layout)
    }


def lag_factors(time_constant_s: float, h_s: float) -> tuple[float, float]:
    """First-order lag over a step h with the demand held: (decay, mean weight).

    thrust(t+h) = demand + (thrust - demand)·decay, and the mean thrust over the step is
    demand + (thrust - demand)·weight. Holding the mean over an RK4 step gives the right
    impulse for any lag, so the lag needs no state of its own in the integrator.
    """
    if time_constant_s == 0.0:
        return 0.0, 0.0
    decay = math.exp(-h_s / time_constant_s)
    return decay, (1.0 - decay) * time_constant_s / h_s
