"""Closed loop through the real HIL loop in lockstep (plant + ESCs on the virtual CAN bus + autopilot,
MAVLink over UDP, one process): point to point and the ellipse, with physical tolerances."""

from __future__ import annotations

import numpy as np
import pytest

import paper_runs

pytestmark = pytest.mark.timeout(600)


def test_point_to_point_converges_and_stays_within_1m():
    # GIVEN the autopilot in AUTO with the point (-30, -30) m at 2 m, EKF, noise-free sensors
    run = paper_runs.point_clean_result()
    t, truth = run["t_s"], run["truth"]
    # WHEN it has flown 100 s
    distance = np.hypot(truth[:, 0] + 30.0, truth[:, 1] + 30.0)
    # THEN the true position is inside 1 m and stays there, at 2 m depth within 0.2 m
    m = run["metrics"]
    assert m["settling_time_s"] is not None and m["settling_time_s"] < 95.0
    assert np.all(distance[t >= m["settling_time_s"]] <= 1.0)
    assert abs(truth[-1, 2] - 2.0) < 0.2
    assert run["summary"]["plant"]["actuators"]["failsafe_entries"] == 0


def test_ellipse_is_tracked_within_the_stated_cross_track_error():
    # GIVEN Fig. 5's ellipse in AUTO, the paper's sensor noise, the EKF (quick run: most of lap 1)
    fig5 = paper_runs.results()["quick"]["fig5"]
    # THEN the true path stays near the ellipse: RMS cross-track error below 4 m on lap 1 (which starts at
    # the centre, 5-8 m off the ellipse), as docs/paper.md states. Measured 3.07 m (seed 1): most of it is
    # the estimate's drift (4.6 m RMS), no position is measured under water
    (lap1,) = fig5["rms_cross_track_per_lap_ekf_m"]
    assert 0.0 < lap1 < 4.0
