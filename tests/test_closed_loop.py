"""Closed loop through the real HIL loop in lockstep (plant + ESCs on the virtual CAN bus + autopilot,
MAVLink over UDP, one process): point to point and the ellipse, with physical tolerances."""

from __future__ import annotations

import numpy as np
import pytest

import paper_runs

pytestmark = pytest.mark.timeout(600)


# The top speed through still water at full thrust on both horizontal thrusters (2 x 42.55 N against
# Table 2's drag 60 u + 173.4 u|u|): the vehicle has no sway thruster, so no ground speed is higher.
TOP_SPEED_MPS = (-60.0 + np.sqrt(60.0**2 + 4 * 173.4 * 2 * 42.55)) / (2 * 173.4)  # 0.548 m/s


def test_point_to_point_converges_and_stays_within_1m():
    # GIVEN the autopilot in AUTO with the point (-30, -30) m at 2 m, EKF, noise-free sensors
    run = paper_runs.point_clean_result()
    t, truth = run["t_s"], run["truth"]
    # WHEN it has flown 100 s
    distance = np.hypot(truth[:, 0] + 30.0, truth[:, 1] + 30.0)
    inside = distance <= 1.0
    assert inside.any()
    arrival_s = float(t[np.argmax(inside)])
    # THEN it arrives inside 1 m no sooner than the top speed allows for the 42.4 m less the 1 m band
    # (75.6 s) and before 95 s (measured 84.8 s, after the turn from zero yaw)
    assert (np.hypot(30.0, 30.0) - 1.0) / TOP_SPEED_MPS < arrival_s < 95.0
    # AND once inside it never leaves: the overshoot past the target (measured 0.54 m) is what could
    # take it out again. (An earlier form, distance <= 1 m from the settling time on, could not fail:
    # the settling time is the first sample after the last one outside, and its seeming 0.5 mm margin
    # was the last tick's step into the circle, at most 0.548 m/s x 4 ms = 2.2 mm.)
    assert np.all(inside[t >= arrival_s])
    assert run["metrics"]["overshoot_m"] < 1.0
    assert run["metrics"]["settling_time_s"] == arrival_s
    # AND 2 m depth held within 0.2 m from 30 s on, after the descent (measured: <= 39 mm, 3 mm after 60 s)
    assert np.all(np.abs(truth[t >= 30.0, 2] - 2.0) < 0.2)
    assert run["summary"]["plant"]["actuators"]["failsafe_entries"] == 0


def test_ellipse_is_tracked_within_the_stated_cross_track_error():
    # GIVEN Fig. 5's ellipse in AUTO, the paper's sensor noise, the EKF (quick run: most of lap 1)
    fig5 = paper_runs.results()["quick"]["fig5"]
    # THEN the true path stays near the ellipse: RMS cross-track error below 4 m on lap 1 (which starts at
    # the centre, 5-8 m off the ellipse), as docs/paper.md states. Measured 3.07 m (seed 1): most of it is
    # the estimate's drift (4.6 m RMS), no position is measured under water
    (lap1,) = fig5["rms_cross_track_per_lap_ekf_m"]
    assert 0.0 < lap1 < 4.0
