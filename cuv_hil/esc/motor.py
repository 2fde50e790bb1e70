"""The *assumed* electrical model behind an ESC's telemetry: voltage, current, temperature, rpm.

The paper gives only the duty → thrust map (the plant's, handed in); what a thruster
draws and how fast it spins is assumed from a comparable thruster, the Blue Robotics
T200 (about 17 A at 12 V and 24 A at 16 V at full throttle, so ~21 A on a 14.8 V 4S pack;
~3500 rpm is an order-of-magnitude assumption, not read off its charts):

- current ∝ |thrust|^1.5 (momentum theory: shaft power ∝ T^1.5 at a fixed voltage),
  plus the ESC's idle draw;
- rpm ∝ sqrt(|thrust|) (propeller law T ∝ n²), signed like the duty (reverse spins backwards);
- the pack: open-circuit voltage minus internal resistance × the six ESCs' total current;
- the winding: a first-order thermal lag towards ambient + R_th · I² · R_winding.

Pure functions; the ESC bank keeps the thermal state.
"""

from __future__ import annotations

import math

from cuv_hil.esc.params import MotorParams


def current_a(thrust_n: float, full_thrust_n: float, params: MotorParams) -> float:
    """Current drawn while making ``thrust_n`` (either sign)."""
    load = min(abs(thrust_n) / full_thrust_n, 1.0)
    return params.idle_current_a + params.full_thrust_current_a * load**1.5


def rpm(thrust_n: float, duty_raw: int, full_thrust_n: float, params: MotorParams) -> int:
    """Shaft speed, negative when the duty is reverse."""
    if duty_raw == 0:
        return 0
    magnitude = params.full_thrust_rpm * math.sqrt(min(abs(thrust_n) / full_thrust_n, 1.0))
    return round(magnitude) if duty_raw > 0 else -round(magnitude)


def pack_voltage_v(total_current_a: float, params: MotorParams) -> float:
    """Battery voltage under the total load of all ESCs."""
    return params.battery_voltage_v - params.battery_resistance_ohm * total_current_a


def winding_temperature_k(temperature_k: float, current: float, dt_s: float, params: MotorParams) -> float:
    """The winding temperature after ``dt_s`` at ``current`` (exact step of the first-order lag)."""
    steady_k = params.ambient_temperature_k + params.thermal_resistance_k_per_w * current**2 * params.winding_resistance_ohm
    return steady_k + (temperature_k - steady_k) * math.exp(-dt_s / params.thermal_time_constant_s)


def winding_temperatures_k(temperatures_k: list[float], currents: tuple[float, ...], dt_s: float,
                           params: MotorParams) -> list[float]:
    """:func:`winding_temperature_k` of each motor over the same ``dt_s``, bit for bit: the same
    expressions, the lag's factor computed once for all."""
    decay = math.exp(-dt_s / params.thermal_time_constant_s)
    ambient_k, r_th, r_w = params.ambient_temperature_k, params.thermal_resistance_k_per_w, params.winding_resistance_ohm
    out = []
    for temperature_k, current in zip(temperatures_k, currents):
        steady_k = ambient_k + r_th * current**2 * r_w
        out.append(steady_k + (temperature_k - steady_k) * decay)
    return out
