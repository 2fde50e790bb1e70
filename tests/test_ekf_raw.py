"""The "without EKF" estimator: raw readings and dead reckoning, behind the same interface."""

from __future__ import annotations

import math

import pytest

from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    PositionFix,
    VelocityMeasurement,
)
from cuv_hil.autopilot.raw_estimator import RawEstimator

IMU_NS = 4_000_000


def test_raw_estimator_passes_readings_through_and_dead_reckons():
    # GIVEN a raw estimator, a DVL reading 0.5 m/s and a heading of 60 deg held for 10 s
    est = RawEstimator(imu_timeout_s=0.1, depth_timeout_s=1.0)
    assert est.estimate() is None
    heading = math.radians(60.0)
    est.on_measurement(VelocityMeasurement(0, (0.5, 0.1, 0.0)))
    for k in range(2501):
        t = k * IMU_NS
        est.on_measurement(ImuMeasurement(t, (0.03, 0.0, -9.81), (0.0, 0.0, 0.02)))
        est.on_measurement(HeadingMeasurement(t, heading))
    e = est.estimate()
    # THEN heading, rate, speed and acceleration are the raw values, the position is u·t along ψ
    assert (e.heading_rad, e.yaw_rate_rads, e.surge_mps, e.surge_accel_mps2) == (heading, 0.02, 0.5, 0.03)
    assert e.north_m == pytest.approx(5.0 * math.cos(heading), abs=1e-9)
    assert e.east_m == pytest.approx(5.0 * math.sin(heading), abs=1e-9)
    # WHEN a GPS fix arrives THEN it replaces the dead-reckoned position
    est.on_measurement(PositionFix(10_000_000_000, -3.0, 4.0, 1.5))
    assert (est.estimate().north_m, est.estimate().east_m) == (-3.0, 4.0)


def test_raw_estimator_depth_rate_and_health():
    est = RawEstimator(imu_timeout_s=0.1, depth_timeout_s=1.0)
    assert not est.health().healthy and not est.health().depth_ok
    est.on_measurement(ImuMeasurement(0, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)))
    est.on_measurement(HeadingMeasurement(0, 0.0))
    est.on_measurement(DepthMeasurement(0, 2.0))
    est.on_measurement(DepthMeasurement(100_000_000, 2.05))
    # GIVEN two depth readings 0.1 s apart THEN the rate is their difference quotient
    assert est.estimate().depth_rate_mps == pytest.approx(0.5)
    assert est.health(100_000_000).healthy and est.health(100_000_000).depth_ok
    # WHEN asked 2 s later THEN both are stale; WHEN NaN arrives THEN dropped and counted
    stale = est.health(2_100_000_000)
    assert not stale.healthy and not stale.depth_ok
    est.on_measurement(HeadingMeasurement(200_000_000, math.nan))
    assert est.health().invalid["heading"] == 1 and est.estimate().heading_rad == 0.0


def test_raw_imu_channels_are_judged_apart():
    # GIVEN an IMU sample with a NaN accelerometer but a good gyro THEN the rate is used, the accel counted
    est = RawEstimator(imu_timeout_s=0.1, depth_timeout_s=1.0)
    est.on_measurement(HeadingMeasurement(0, 0.0))
    est.on_measurement(ImuMeasurement(0, (math.nan, 0.0, -9.81), (0.0, 0.0, 0.1)))
    assert est.estimate().yaw_rate_rads == 0.1 and est.estimate().surge_accel_mps2 == 0.0
    assert est.health().invalid["surge_accel"] == 1 and est.health().invalid["yaw_rate"] == 0
