"""Test-only plant: the paper's decoupled surge/yaw equations (eq. 29, Table 2), written here.

Independent of ``cuv_hil.plant`` on purpose: the navigation tests check the autopilot
against the paper's own model; the real plant meets it through the HIL loop.
Thrust demands go through the autopilot's PWM mapping and back through the paper's fit
(as the ESCs would), then a 0.1 s first-order lag (the vehicle config's thruster lag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cuv_hil.autopilot.allocation import thrusts_to_pwm_us
from cuv_hil.autopilot.measurements import HeadingMeasurement, ImuMeasurement, VelocityMeasurement
from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.modes import Mode
from cuv_hil.autopilot.params import AllocationParams

# Table 2
M_SURGE = 150.3  # kg, m - X_u̇
X_U = 60.0  # kg/s
X_UU = 173.4  # kg/m
I_YAW = 98.04  # kg·m²/rad, I_z - N_ṙ
N_R = 40.2  # kg·m²/(rad·s)
N_RR = 187.1  # kg·m²/rad²
L_LEVER = 0.4  # m, l_L = l_R
THRUST_LAG_S = 0.1


def fit_thrust_n(duty_pct: float) -> float:
    """§2.8 with the dead band: τ = sign(D)·max(0, 0.446·|D| − 2.05)."""
    return math.copysign(max(0.0, 0.446 * min(abs(duty_pct), 100.0) - 2.05), duty_pct)


@dataclass
class SurgeYawPlant:
    north_m: float = 0.0
    east_m: float = 0.0
    heading_rad: float = 0.0
    u: float = 0.0
    r: float = 0.0
    u_dot: float = 0.0
    hl_n: float = 0.0
    hr_n: float = 0.0

    def step(self, hl_demand_n: float, hr_demand_n: float, dt_s: float) -> None:
        a = dt_s / (THRUST_LAG_S + dt_s)
        self.hl_n += a * (hl_demand_n - self.hl_n)
        self.hr_n += a * (hr_demand_n - self.hr_n)
        x_force = self.hl_n + self.hr_n
        n_moment = L_LEVER * self.hl_n - L_LEVER * self.hr_n
        self.u_dot = (-X_U * self.u - X_UU * abs(self.u) * self.u + x_force) / M_SURGE
        r_dot = (-N_R * self.r - N_RR * abs(self.r) * self.r + n_moment) / I_YAW
        self.u += self.u_dot * dt_s
        self.r += r_dot * dt_s
        self.heading_rad = math.remainder(self.heading_rad + self.r * dt_s, math.tau)
        self.north_m += self.u * math.cos(self.heading_rad) * dt_s
        self.east_m += self.u * math.sin(self.heading_rad) * dt_s


@dataclass(frozen=True)
class Noise:
    heading_rad: float = 0.0
    gyro_rads: float = 0.0
    accel_mps2: float = 0.0
    dvl_mps: float = 0.0


PAPER_NOISE = Noise(0.0489, 0.0401, 0.1, 1.0)  # eq. (27)


@dataclass
class Flight:
    t_s: list[float] = field(default_factory=list)
    north_m: list[float] = field(default_factory=list)
    east_m: list[float] = field(default_factory=list)
    thrust_hl_n: list[float] = field(default_factory=list)
    thrust_hr_n: list[float] = field(default_factory=list)
    snapshots: list[dict] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.t_s), np.array(self.north_m), np.array(self.east_m)


def fly(
    nav: Navigator,
    plant: SurgeYawPlant,
    duration_s: float,
    *,
    noise: Noise = Noise(),
    seed: int = 0,
    mode: Mode = Mode.AUTO,
    alloc: AllocationParams,
    imu_hz: int = 250,
    control_every: int = 5,
    dvl_every: int = 25,
) -> Flight:
    """Lockstep: sensors at ``imu_hz`` (DVL every ``dvl_every``), control every ``control_every`` samples."""
    rng = np.random.default_rng(seed)
    dt_ns = 1_000_000_000 // imu_hz
    dt_s = dt_ns * 1e-9
    flight = Flight()
    hl = hr = 0.0
    for k in range(int(duration_s * imu_hz)):
        t_ns = k * dt_ns
        nav.on_measurement(ImuMeasurement(t_ns, (plant.u_dot + rng.normal(0, noise.accel_mps2), 0.0, -9.81),
                                          (0.0, 0.0, plant.r + rng.normal(0, noise.gyro_rads))))
        nav.on_measurement(HeadingMeasurement(t_ns, math.remainder(
            plant.heading_rad + rng.normal(0, noise.heading_rad), math.tau)))
        if k % dvl_every == 0:
            nav.on_measurement(VelocityMeasurement(t_ns, (plant.u + rng.normal(0, noise.dvl_mps), 0.0, 0.0)))
        if k % control_every == 0:
            thrust, snap = nav.command(t_ns, mode)
            pwm = thrusts_to_pwm_us(thrust, alloc)
            hl, hr = (fit_thrust_n((p - 1500) / 4.0) for p in pwm[:2])
            flight.t_s.append(t_ns * 1e-9)
            flight.north_m.append(plant.north_m)
            flight.east_m.append(plant.east_m)
            flight.thrust_hl_n.append(thrust[0])
            flight.thrust_hr_n.append(thrust[1])
            flight.snapshots.append(snap)
        plant.step(hl, hr, dt_s)
    return flight
