"""Guidance (§4.3): line of sight, references, the hold at the last point, the Fig. 3 profile."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cuv_hil.autopilot.guidance import (
    EllipseTrajectory,
    LineOfSight,
    PointTarget,
    Target,
    Waypoint,
    WaypointMission,
    line_of_sight_rad,
    paper_fig3_acceleration_profile,
    paper_fig3_kinematics,
)
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "autopilot" / "default.yaml"


@pytest.fixture(scope="module")
def params() -> NavigationParams:
    return load(CONFIG, NavigationParams)


@pytest.mark.parametrize(
    "target, expected_deg",
    [((10, 0), 0.0), ((0, 10), 90.0), ((-10, 0), 180.0), ((0, -10), -90.0), ((-30, -30), -135.0), ((-1, 1), 135.0)],
)
def test_line_of_sight_uses_atan2_in_all_quadrants(target, expected_deg):
    # GIVEN the vehicle at the origin WHEN aiming at a target THEN ψ_d = atan2(east, north), in (−π, π]
    assert math.degrees(line_of_sight_rad(0.0, 0.0, *target)) == pytest.approx(expected_deg)


def test_along_track_error_is_signed_projection_on_heading(params):
    los = LineOfSight(params.guidance)
    # GIVEN a target 10 m north of a vehicle heading north / east / south
    ahead = los.step(0.0, 0.0, 0.0, Target(10.0, 0.0, None, final=False))
    abeam = los.step(0.0, 0.0, math.pi / 2, Target(10.0, 0.0, None, final=False))
    behind = los.step(0.0, 0.0, math.pi, Target(10.0, 0.0, None, final=False))
    # THEN the surge error is +10 m, 0 m (turn first), −10 m (back up), the distance 10 m each time
    assert ahead.along_track_error_m == pytest.approx(10.0)
    assert abeam.along_track_error_m == pytest.approx(0.0, abs=1e-12)
    assert behind.along_track_error_m == pytest.approx(-10.0)
    assert {ahead.distance_m, abeam.distance_m, behind.distance_m} == {10.0}


def test_heading_is_frozen_near_the_final_point_until_the_vehicle_drifts_off(params):
    g = params.guidance
    los = LineOfSight(g)
    final = Target(0.0, 0.0, None, final=True)
    # GIVEN the vehicle inside the hold radius, heading 0.3 rad
    out = los.step(0.9 * g.hold_radius_m, 0.0, 0.3, final)
    assert out.holding and out.heading_demand_rad == 0.3
    # WHEN it moves about between hold and release radius THEN the demand stays frozen
    out = los.step(0.0, 0.9 * g.hold_release_radius_m, -1.0, final)
    assert out.holding and out.heading_demand_rad == 0.3
    # WHEN it drifts beyond the release radius THEN it re-aims along the line of sight
    out = los.step(0.0, 1.1 * g.hold_release_radius_m, -1.0, final)
    assert not out.holding and out.heading_demand_rad == pytest.approx(-math.pi / 2)
    # AND a non-final target is never held
    assert not los.step(0.01, 0.0, 0.0, Target(0.0, 0.0, None, final=False)).holding


def test_waypoint_mission_advances_inside_acceptance_radius_and_holds_last():
    mission = WaypointMission((Waypoint(10.0, 0.0, 2.0), Waypoint(10.0, 10.0), Waypoint(0.0, 0.0, 1.0)), 1.0)
    # GIVEN far from the first WHEN asked THEN the first, not final
    t = mission.target(0.0, 0.0, 0.0)
    assert (t.north_m, t.east_m, t.depth_m, t.final, t.index) == (10.0, 0.0, 2.0, False, 0)
    # WHEN inside 1 m of it THEN the second
    assert mission.target(1.0, 9.5, 0.3).index == 1
    # WHEN at the second THEN the last, final
    t = mission.target(2.0, 10.0, 10.2)
    assert t.index == 2 and t.final
    # WHEN at the last THEN it stays the target, even when the vehicle drifts off; each reached once
    mission.target(3.0, 0.2, 0.1)
    assert mission.reached == [0, 1, 2] and mission.target(4.0, 50.0, 50.0).index == 2
    with pytest.raises(ValueError):
        WaypointMission((), 1.0)


def test_ellipse_starts_ahead_of_the_centre_runs_laps_then_holds(params):
    ep = params.guidance.ellipse
    ref = EllipseTrajectory(ep, start_t_s=10.0, depth_m=2.0)
    # GIVEN Fig. 5's start WHEN t = start THEN the point is the north vertex (straight ahead at zero yaw)
    assert ref.point(10.0) == pytest.approx((ep.centre_north_m + ep.semi_axis_north_m, ep.centre_east_m))
    # THEN a quarter period later the east vertex (clockwise seen from above), a lap later back at the start
    assert ref.point(10.0 + ep.period_s / 4) == pytest.approx((ep.centre_north_m, ep.centre_east_m + ep.semi_axis_east_m))
    assert ref.point(10.0 + ep.period_s) == pytest.approx(ref.point(10.0))
    assert not ref.target(10.0 + ep.period_s * ep.laps - 1.0, 0.0, 0.0).final
    # AND after the last lap it holds the end point, final
    end = ref.target(10.0 + ep.period_s * ep.laps + 100.0, 0.0, 0.0)
    assert end.final and (end.north_m, end.east_m) == pytest.approx(ref.point(10.0)) and end.depth_m == 2.0
    # AND the chosen size suits a 0.5 m/s vehicle: the mean path speed is below 80 % of the cruise
    a, b = ep.semi_axis_north_m, ep.semi_axis_east_m
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    assert perimeter / ep.period_s < 0.8 * 0.5


def test_point_target_is_final():
    t = PointTarget(-30.0, -30.0).target(0.0, 5.0, 5.0)
    assert (t.north_m, t.east_m, t.final) == (-30.0, -30.0, True)


def test_fig3_profile_accelerates_then_cruises():
    # GIVEN the Fig. 3 profile THEN it starts at x̂₀'s 0.5 m/s², cruises at 0.5 m/s after a few seconds
    assert paper_fig3_acceleration_profile(0.0) == pytest.approx(0.5)
    assert paper_fig3_kinematics(5.0)[1] == pytest.approx(0.5, rel=0.01)
    assert paper_fig3_acceleration_profile(10.0) < 1e-4
    # AND speed and distance are the integrals of acceleration and speed (central differences)
    h = 1e-5
    for t in (0.5, 2.0, 6.0):
        a, u, _ = paper_fig3_kinematics(t)
        assert (paper_fig3_kinematics(t + h)[1] - paper_fig3_kinematics(t - h)[1]) / (2 * h) == pytest.approx(a, rel=1e-6)
        assert (paper_fig3_kinematics(t + h)[2] - paper_fig3_kinematics(t - h)[2]) / (2 * h) == pytest.approx(u, rel=1e-6)


def test_waypoints_have_their_own_radius_and_hold_before_the_mission_goes_on():
    # GIVEN wp 0 with a 0.3 m radius and a 5 s hold, wp 1 with 2 m, wp 2 the mission's 1 m
    m = WaypointMission((Waypoint(10.0, 0.0, hold_s=5.0, accept_radius_m=0.3), Waypoint(20.0, 0.0, accept_radius_m=2.0),
                         Waypoint(30.0, 0.0)), 1.0)
    # 0.5 m short of wp 0 is inside the default 1 m but not its 0.3 m: not reached
    t = m.target(0.0, 9.5, 0.0)
    assert (t.index, m.reached, t.final) == (0, [], False)
    # inside 0.3 m: reached at once (MISSION_ITEM_REACHED on arrival), then held: the target stays, final
    t = m.target(1.0, 9.8, 0.0)
    assert (t.index, m.reached, t.final) == (0, [0], True)
    assert m.target(5.9, 9.8, 0.0).index == 0 and m.reached == [0]
    # the hold over (5 s after it was reached), on to wp 1, not final
    t = m.target(6.0, 9.8, 0.0)
    assert (t.index, t.final) == (1, False)
    # wp 1 counts inside 2 m (1.9 m short), no hold: straight on to wp 2
    t = m.target(7.0, 18.1, 0.0)
    assert (t.index, m.reached, t.final) == (2, [0, 1], True)
    # wp 2 with the mission's 1 m: 1.1 m short is not reached, 0.9 m is
    m.target(8.0, 28.9, 0.0)
    assert m.reached == [0, 1]
    m.target(9.0, 29.1, 0.0)
    assert m.reached == [0, 1, 2]


def test_a_mission_speed_is_the_last_one_set_up_to_a_waypoint():
    m = WaypointMission((Waypoint(1.0, 0.0), Waypoint(2.0, 0.0, speed_mps=0.3), Waypoint(3.0, 0.0),
                         Waypoint(4.0, 0.0, speed_mps=0.1)), 1.0)
    assert [m.speed_in_effect_mps(i) for i in range(4)] == [None, 0.3, 0.3, 0.1]
