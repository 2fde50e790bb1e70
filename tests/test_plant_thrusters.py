"""Thrusters: the duty -> thrust fit of §2.8, the layout -> eq. (21), the lag."""

from __future__ import annotations

import math

import pytest

from cuv_hil.plant.params import load_vehicle
from cuv_hil.plant.thrusters import configuration_matrix, dofs_driven, duty_to_thrust_n, lag_factors, max_thrust_n

PARAMS = load_vehicle()
FIT = PARAMS.thrusters.fit


@pytest.mark.parametrize(
    "duty_pct, thrust_n",
    [(100.0, 42.55), (-100.0, -42.55), (50.0, 20.25), (-50.0, -20.25), (4.0, 0.0), (-4.0, 0.0), (0.0, 0.0),
     (150.0, 42.55), (-1e9, -42.55)],
)
def test_duty_to_thrust_is_the_papers_fit_mirrored_with_deadband_and_saturation(duty_pct, thrust_n):
    assert duty_to_thrust_n(duty_pct, FIT) == pytest.approx(thrust_n, abs=1e-12)


def test_the_fit_starts_at_its_zero_crossing():
    zero_pct = FIT.offset_n / FIT.slope_n_per_pct  # 4.6 %
    assert duty_to_thrust_n(zero_pct - 1e-6, FIT) == 0.0
    assert duty_to_thrust_n(zero_pct + 0.1, FIT) == pytest.approx(0.0446, rel=1e-9)
    assert max_thrust_n(FIT) == pytest.approx(42.55)


def test_layout_gives_eq_21():
    """GIVEN the shipped layout WHEN mapped THEN F_u = HL + HR, F_w = sum of verticals, N = 0.4·HL - 0.4·HR."""
    b = configuration_matrix(PARAMS.thrusters.layout)
    assert b[0] == pytest.approx((1, 1, 0, 0, 0, 0))
    assert b[1] == pytest.approx((0, 0, 0, 0, 0, 0))
    assert b[2] == pytest.approx((0, 0, 1, 1, 1, 1))
    assert b[5] == pytest.approx((0.4, -0.4, 0, 0, 0, 0))
    driven = dofs_driven(PARAMS.thrusters.layout)
    assert driven["HL"] == ("surge", "yaw") and driven["HR"] == ("surge", "yaw")
    assert all(driven[n] == ("heave", "roll", "pitch") for n in ("VFL", "VFR", "VBL", "VBR"))


def test_vertical_corners_give_physical_roll_and_pitch_signs():
    """Front thrusters pushing down pitch the nose down (q < 0 in FRD); starboard ones roll to starboard (p > 0)."""
    b = configuration_matrix(PARAMS.thrusters.layout)
    vfl, vfr = 2, 3
    assert b[4][vfl] < 0 and b[4][vfr] < 0
    assert b[3][vfr] > 0 and b[3][vfl] < 0


def test_lag_factors():
    decay, weight = lag_factors(0.1, 0.001)
    assert decay == pytest.approx(math.exp(-0.01))
    assert weight == pytest.approx((1 - decay) * 100.0)
    assert 0.5 < weight < 1.0  # the mean over the step lies between start and end
    assert lag_factors(0.0, 0.001) == (0.0, 0.0)
