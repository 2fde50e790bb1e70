"""The assumed motor model (T200-like): current ∝ |T|^1.5, rpm ∝ sqrt|T|, pack sag, thermal lag."""

from __future__ import annotations

import math

import pytest

from cuv_hil.esc import motor
from cuv_hil.esc.params import MotorParams

P = MotorParams()
FULL_N = 42.55  # the paper's map at 100 % duty: 0.446·100 − 2.05


def test_current_at_full_and_half_thrust() -> None:
    # GIVEN full thrust THEN the full-thrust current plus idle; half thrust draws 2^-1.5 of it
    assert motor.current_a(FULL_N, FULL_N, P) == pytest.approx(21.1)
    assert motor.current_a(-FULL_N / 2, FULL_N, P) == pytest.approx(0.1 + 21.0 / 2**1.5)
    assert motor.current_a(0.0, FULL_N, P) == pytest.approx(0.1)
    assert motor.current_a(2 * FULL_N, FULL_N, P) == pytest.approx(21.1)  # never beyond full load


def test_rpm_follows_the_propeller_law_and_the_duty_sign() -> None:
    assert motor.rpm(FULL_N, 8191, FULL_N, P) == 3500
    assert motor.rpm(FULL_N / 4, -2000, FULL_N, P) == -1750  # T ∝ n²: a quarter of the thrust, half the speed
    assert motor.rpm(0.0, 0, FULL_N, P) == 0


def test_pack_voltage_sags_with_total_current() -> None:
    assert motor.pack_voltage_v(0.0, P) == 14.8
    assert motor.pack_voltage_v(6 * 21.1, P) == pytest.approx(14.8 - 0.02 * 126.6)


def test_winding_temperature_is_a_first_order_lag() -> None:
    # GIVEN a cold motor at full current WHEN one time constant passes THEN 63 % of the way to steady state
    steady = P.ambient_temperature_k + P.thermal_resistance_k_per_w * 21.1**2 * P.winding_resistance_ohm
    t = P.ambient_temperature_k
    for _ in range(600):
        t = motor.winding_temperature_k(t, 21.1, 0.1, P)
    assert (t - P.ambient_temperature_k) / (steady - P.ambient_temperature_k) == pytest.approx(1 - math.exp(-1), rel=1e-9)
    assert motor.winding_temperature_k(steady, 21.1, 5.0, P) == pytest.approx(steady)


def test_the_bank_wide_temperature_step_is_each_motors_bit_for_bit() -> None:
    temperatures = [288.15, 290.0, 301.7, 288.15, 350.25, 289.5]
    currents = (0.1, 21.1, 7.3, 0.0, 15.25, 3.3)
    for dt_s in (0.004, 0.1, 1e-9, 7.0):
        want = [motor.winding_temperature_k(t, i, dt_s, P) for t, i in zip(temperatures, currents)]
        assert motor.winding_temperatures_k(temperatures, currents, dt_s, P) == want
        temperatures = want
