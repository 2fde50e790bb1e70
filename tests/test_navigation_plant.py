"""The navigation stack against the REAL plant model (``cuv_hil.plant.vehicle.Vehicle``), in-process.

Tests may import both sides; the product code never does. The measurements are made from
the plant's truth without noise (the sensor models and the HIL link have their own tests;
the loop through MAVLink is the process loop's): this checks that guidance, control and
allocation fly the project's vehicle — its buoyancy, thruster lag, heave and 6-DOF couplings
that the paper's decoupled surge/yaw model leaves out.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.guidance import PointTarget
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    VelocityMeasurement,
)
from cuv_hil.autopilot.modes import Mode
from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load
from cuv_hil.plant.environment import still_water
from cuv_hil.plant.params import load_vehicle
from cuv_hil.plant.vehicle import Vehicle

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "autopilot" / "default.yaml"
STEP_NS = 20_000_000  # 50 Hz sensors and control
DVL_EVERY = 5  # 10 Hz


@pytest.fixture(scope="module")
def params() -> NavigationParams:
    return load(CONFIG, NavigationParams)


def fly_plant(nav: Navigator, vehicle: Vehicle, seconds: float, mode: Mode) -> list:
    """Lockstep at 50 Hz: truth → measurements → command → plant. Returns the truths."""
    truths = []
    thrust = (0.0,) * 6
    for k in range(int(seconds * 1e9 / STEP_NS)):
        truth = vehicle.truth()
        t = truth.t_ns
        nav.on_measurement(ImuMeasurement(t, (truth.nu_dot[0], 0.0, -9.81), (0.0, 0.0, truth.nu[5])))
        nav.on_measurement(HeadingMeasurement(t, math.remainder(truth.eta[5], math.tau)))
        nav.on_measurement(DepthMeasurement(t, truth.eta[2]))
        if k % DVL_EVERY == 0:
            nav.on_measurement(VelocityMeasurement(t, truth.nu[:3]))
        thrust, _ = nav.command(t, mode)
        vehicle.step(thrust, STEP_NS)
        truths.append(truth)
    return truths


@pytest.mark.parametrize("model", ["decoupled", "sixdof"])
def test_depth_hold_holds_against_the_plants_buoyancy(params, model):
    # GIVEN the vehicle at rest at 1 m (net buoyancy +5 N: it floats up unpowered), DEPTH_HOLD to 3 m
    vehicle = Vehicle(load_vehicle(), model, still_water(), eta0=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    nav = Navigator(params, EkfEstimator(params.ekf, params.depth_filter))
    nav.set_depth_target(3.0)
    truths = fly_plant(nav, vehicle, 90.0, Mode.DEPTH_HOLD)
    depth = [tr.eta[2] for tr in truths]
    # THEN it descends, settles within 5 cm of 3 m and stays there over the last 30 s
    late = depth[-1500:]
    assert max(abs(d - 3.0) for d in late) < 0.05
    # AND the overshoot stays small (no integrator windup on the 2 m step)
    assert max(depth) < 3.5
    # AND the heading held (no yaw from the verticals)
    assert abs(truths[-1].eta[5]) < 0.05


@pytest.mark.parametrize("model", ["decoupled", "sixdof"])
def test_point_to_point_at_depth_with_the_real_plant(params, model):
    # GIVEN Fig. 6/7's run on the project's vehicle at 2 m depth: origin → (−30, −30), zero yaw
    vehicle = Vehicle(load_vehicle(), model, still_water(), eta0=(0.0, 0.0, 2.0, 0.0, 0.0, 0.0))
    nav = Navigator(params, EkfEstimator(params.ekf, params.depth_filter))
    nav.set_reference(PointTarget(-30.0, -30.0, depth_m=2.0))
    truths = fly_plant(nav, vehicle, 150.0, Mode.AUTO)
    dist = [math.hypot(tr.eta[0] + 30.0, tr.eta[1] + 30.0) for tr in truths]
    # THEN it arrives within 1 m and stays there for the last 40 s, holding depth within 10 cm
    assert max(dist[-2000:]) < 1.0
    assert max(abs(tr.eta[2] - 2.0) for tr in truths) < 0.1
