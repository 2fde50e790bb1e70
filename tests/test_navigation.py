"""The Navigator: engagement rules, modes, the process loop's protocol, and the Fig. 6/7 comparison."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.guidance import PointTarget, Waypoint
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    VelocityMeasurement,
    sample_measurements,
)
from cuv_hil.autopilot.modes import Mode, ModeInputs
from cuv_hil.autopilot.navigation import ZERO, Navigator
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.autopilot.raw_estimator import RawEstimator
from cuv_hil.config import load
from surge_yaw_plant import PAPER_NOISE, SurgeYawPlant, fly

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "autopilot"
IMU_NS = 4_000_000


@pytest.fixture(scope="module")
def params() -> NavigationParams:
    return load(CONFIGS / "default.yaml", NavigationParams)


@pytest.fixture(scope="module")
def tuned() -> NavigationParams:
    return load(CONFIGS / "tuned_q.yaml", NavigationParams)


def ekf_navigator(params: NavigationParams) -> Navigator:
    return Navigator(params, EkfEstimator(params.ekf, params.depth_filter))


def feed(nav: Navigator, steps: int, *, t0_ns: int = 0, depth_m: float | None = None, heading: float = 0.0) -> int:
    t = t0_ns
    for k in range(steps):
        t = t0_ns + k * IMU_NS
        nav.on_measurement(ImuMeasurement(t, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0)))
        nav.on_measurement(HeadingMeasurement(t, heading))
        if k % 25 == 0:
            nav.on_measurement(VelocityMeasurement(t, (0.0, 0.0, 0.0)))
        if depth_m is not None and k % 5 == 0:
            nav.on_measurement(DepthMeasurement(t, depth_m))
    return t


# --------------------------------------------------------------------------- engagement


def test_modes_refuse_without_their_inputs_and_say_why(params):
    nav = ekf_navigator(params)
    # GIVEN nothing measured THEN only SURFACE engages; the others name the missing estimate
    for mode in (Mode.DEPTH_HOLD, Mode.POSITION_HOLD, Mode.AUTO):
        ok, reason = nav.can_engage(mode)
        assert not ok and "no estimate" in reason
    assert nav.can_engage(Mode.SURFACE) == (True, "ok")
    assert not nav.can_engage(Mode.MANUAL)[0] and "not served" in nav.can_engage(Mode.MANUAL)[1]
    # GIVEN heading, IMU and DVL but no depth and no mission
    t = feed(nav, 50)
    assert nav.can_engage(Mode.POSITION_HOLD, t) == (True, "ok")
    ok, reason = nav.can_engage(Mode.DEPTH_HOLD, t)
    assert not ok and "depth" in reason
    ok, reason = nav.can_engage(Mode.AUTO, t)
    assert not ok and "mission" in reason
    # AND the mode machine sees the same through the process loop's protocol
    assert nav.inputs(t) == ModeInputs(heading=True, depth=False, position=True, mission=False)
    # WHEN a mission is set and depth measured THEN AUTO and DEPTH_HOLD engage
    nav.set_mission((Waypoint(5.0, 0.0),))
    t = feed(nav, 10, t0_ns=t + IMU_NS, depth_m=2.0)
    assert nav.can_engage(Mode.AUTO, t) == (True, "ok") and nav.can_engage(Mode.DEPTH_HOLD, t) == (True, "ok")
    assert nav.inputs(t) == ModeInputs(heading=True, depth=True, position=True, mission=True)
    # WHEN the IMU stops THEN the estimate is stale: refused, and inputs say so
    later = t + 2_000_000_000
    ok, reason = nav.can_engage(Mode.POSITION_HOLD, later)
    assert not ok and "no IMU" in reason
    assert not nav.inputs(later).heading


def test_engaged_mode_whose_inputs_vanish_commands_zero_and_says_why(params):
    # GIVEN AUTO engaged towards a point 20 m ahead, thrusting forward
    nav = ekf_navigator(params)
    nav.set_reference(PointTarget(20.0, 0.0))
    t = feed(nav, 50)
    thrust, snap = nav.command(t, Mode.AUTO)
    assert thrust[0] > 10.0 and thrust[1] > 10.0 and "inhibited" not in snap
    # WHEN no IMU arrives for a second THEN zero thrust, the snapshot names the reason
    thrust, snap = nav.command(t + 1_000_000_000, Mode.AUTO)
    assert thrust == ZERO and "no IMU" in snap["inhibited"]
    assert snap["thrust_hl_n"] == 0.0


def test_surface_pushes_verticals_up_and_horizontals_off(params):
    nav = ekf_navigator(params)
    thrust, snap = nav.command(0, Mode.SURFACE)
    up = params.control.surface_vertical_thrust_n
    assert up < 0.0  # negative = up (positive vertical thrust pushes +z, down)
    assert thrust == (0.0, 0.0, up, up, up, up) and snap["mode"] == "SURFACE"
    # AND through the process loop's protocol the same, with the snapshot kept for logging
    assert nav.thrust_demand_n(Mode.SURFACE, IMU_NS) == thrust and nav.last_snapshot["mode"] == "SURFACE"


def test_depth_hold_holds_the_depth_at_engagement_against_buoyancy(params):
    # GIVEN the vehicle measured at 3 m, still
    nav = ekf_navigator(params)
    t = feed(nav, 50, depth_m=3.0)
    # WHEN DEPTH_HOLD engages THEN the verticals push down by the buoyancy feed-forward (no error yet)
    thrust, snap = nav.command(t, Mode.DEPTH_HOLD)
    assert snap["depth_target_m"] == 3.0
    assert sum(thrust[2:]) == pytest.approx(params.control.net_buoyancy_n)
    assert thrust[:2] == (0.0, 0.0)  # heading on target: no yaw moment
    # WHEN it reads 2.5 m (too shallow; a jump the depth gate first rejects, then re-initialises to)
    t = feed(nav, 250, t0_ns=t + IMU_NS, depth_m=2.5)
    thrust, snap = nav.command(t, Mode.DEPTH_HOLD)
    # THEN it pushes down harder: the feed-forward plus kp · 0.5 m
    assert snap["depth_m"] == pytest.approx(2.5, abs=0.01)
    assert sum(thrust[2:]) > params.control.net_buoyancy_n + 0.9 * params.control.depth.kp * 0.5
    # WHEN a depth target is set THEN it is held instead
    nav.set_depth_target(5.0)
    _, snap = nav.command(t + IMU_NS, Mode.DEPTH_HOLD)
    assert snap["depth_target_m"] == 5.0


def test_position_hold_returns_to_the_point_of_engagement(params):
    # GIVEN the vehicle cruising north at 0.5 m/s when POSITION_HOLD engages at the origin
    nav = ekf_navigator(params)
    plant = SurgeYawPlant(u=0.5)
    nav.on_measurement(VelocityMeasurement(0, (0.5, 0.0, 0.0)))
    nav.estimator.filter.x[4, 0] = 0.5  # the speed it already had (the test starts mid-cruise)
    flight = fly(nav, plant, 90.0, mode=Mode.POSITION_HOLD, alloc=params.allocation, imu_hz=50, control_every=1,
                 dvl_every=5)
    t, n, e = flight.arrays()
    # THEN it overshoots by its stopping distance, comes back, and holds within 0.5 m
    assert n.max() > 0.2
    assert math.hypot(n[-1], e[-1]) < 0.5
    assert np.hypot(n[t > 60], e[t > 60]).max() < 1.0


def test_auto_flies_a_mission_and_reports_each_waypoint(params):
    # GIVEN three waypoints WHEN AUTO flies them on the paper's surge/yaw model
    nav = ekf_navigator(params)
    nav.set_mission((Waypoint(10.0, 0.0), Waypoint(10.0, 10.0), Waypoint(0.0, 5.0)))
    flight = fly(nav, SurgeYawPlant(), 150.0, alloc=params.allocation, imu_hz=50, control_every=1, dvl_every=5)
    # THEN each is reached in order and it ends at the last one
    assert nav.mission.reached == [0, 1, 2]
    assert math.hypot(flight.north_m[-1] - 0.0, flight.east_m[-1] - 5.0) < 1.0
    assert [s["target_index"] for s in flight.snapshots][-1] == 2


# --------------------------------------------------------------------------- Fig. 6/7


def excitation(flight, after_s: float) -> float:
    """Total variation of the two horizontal thrust demands after ``after_s`` (N): how hard they are worked."""
    t = np.array(flight.t_s)
    hl, hr = np.array(flight.thrust_hl_n)[t > after_s], np.array(flight.thrust_hr_n)[t > after_s]
    return float(np.abs(np.diff(hl)).sum() + np.abs(np.diff(hr)).sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fig6_thrusters_are_less_excited_with_the_ekf(params, tuned, seed):
    # GIVEN Fig. 6/7's run, origin → (−30, −30), the paper's sensor noise (eq. 27), one noise seed,
    # the vehicle holding at the target from 100 s on
    def run(nav: Navigator) -> float:
        nav.set_reference(PointTarget(-30.0, -30.0))
        return excitation(fly(nav, SurgeYawPlant(), 150.0, noise=PAPER_NOISE, seed=seed, alloc=params.allocation), 100.0)

    raw = run(Navigator(params, RawEstimator(params.ekf.health.imu_timeout_s, params.depth_filter.timeout_s)))
    paper_q = run(Navigator(params, EkfEstimator(params.ekf, params.depth_filter)))
    tuned_q = run(Navigator(tuned, EkfEstimator(tuned.ekf, tuned.depth_filter)))
    # THEN with the EKF the thruster demands vary less than fed raw (measured 1.3-1.8x with eq. 28's Q),
    # and "much less" with Q tuned (measured ~10x)
    assert paper_q < raw
    assert tuned_q < raw / 5.0


def test_garbage_targets_are_refused_and_the_old_ones_kept(params):
    # GIVEN a navigator with a mission
    nav = ekf_navigator(params)
    nav.set_mission((Waypoint(5.0, 0.0),))
    mission = nav.mission
    # WHEN targets with NaN or inf arrive THEN ValueError names the value, the old mission stays
    with pytest.raises(ValueError, match="finite"):
        nav.set_mission((Waypoint(1.0, 1.0), Waypoint(math.nan, 0.0)))
    with pytest.raises(ValueError, match="finite"):
        nav.set_target(0.0, math.inf)
    with pytest.raises(ValueError, match="finite"):
        nav.set_depth_target(math.nan)
    assert nav.mission is mission
    # WHEN an empty mission arrives THEN the mission is cleared and AUTO refuses
    nav.set_mission(())
    t = feed(nav, 10)
    assert nav.mission is None and "mission" in nav.can_engage(Mode.AUTO, t)[1]


def test_nan_thrust_never_reaches_the_thrusters(params):
    from cuv_hil.autopilot.allocation import thrust_to_duty_pct

    assert thrust_to_duty_pct(math.nan, params.allocation.fit) == 0.0
    # GIVEN an estimate that became NaN (a numerical failure) while AUTO is engaged
    nav = ekf_navigator(params)
    nav.set_reference(PointTarget(20.0, 0.0))
    t = feed(nav, 20)
    nav.estimator.filter.x[2, 0] = math.nan
    # THEN the command is zero and says why (health catches the NaN first)
    thrust, snap = nav.command(t, Mode.AUTO)
    assert thrust == ZERO and "not finite" in snap["inhibited"]


def test_non_finite_demand_from_any_estimator_is_zeroed(params):
    # GIVEN an estimator (behind the same protocol) whose estimate carries a NaN heading but
    # reports itself healthy -- the navigator must not trust it with the thrusters
    from dataclasses import replace

    class NanHeading(RawEstimator):
        def estimate(self):
            e = super().estimate()
            return None if e is None else replace(e, heading_rad=math.nan)

    nav = Navigator(params, NanHeading(0.1, 1.0))
    nav.set_reference(PointTarget(20.0, 0.0))
    t = feed(nav, 5)
    thrust, snap = nav.command(t, Mode.AUTO)
    assert thrust == ZERO and snap["inhibited"] == "non-finite thrust demand"


def test_auto_stops_depth_control_when_depth_readings_stop(params):
    # GIVEN AUTO at 2 m with depth readings WHEN they stop (IMU and heading go on) for 2 s
    nav = ekf_navigator(params)
    nav.set_reference(PointTarget(20.0, 0.0, depth_m=3.0))
    t = feed(nav, 50, depth_m=2.0)
    thrust, snap = nav.command(t, Mode.AUTO)
    assert sum(thrust[2:]) > params.control.net_buoyancy_n and snap["depth_target_m"] == 3.0
    t = feed(nav, 500, t0_ns=t + IMU_NS)
    thrust, snap = nav.command(t, Mode.AUTO)
    # THEN the horizontals still steer, the verticals are off (not steering on a stale depth)
    assert thrust[0] > 10.0 and thrust[2:] == (0.0, 0.0, 0.0, 0.0)
    assert "depth" in snap["depth_control"]


@pytest.mark.parametrize("kind", ["ekf", "raw"])
def test_a_sensor_sample_is_fed_as_its_measurements(params, kind):
    # GIVEN two navigators on the same estimator kind: the EKF takes a sample whole, the raw one by parts
    def make() -> Navigator:
        est = EkfEstimator(params.ekf, params.depth_filter) if kind == "ekf" else RawEstimator(0.1, 0.5)
        return Navigator(params, est)

    whole, parts = make(), make()
    assert (getattr(whole.update_sample, "__func__", None) is EkfEstimator.on_sensor_sample) == (kind == "ekf")
    t = 0
    for k in range(400):
        t += IMU_NS
        imu = k % 7 != 3
        sample = (t, (0.1, 0.0, -9.81) if imu else None, (0.0, 0.0, 0.02) if imu else None,
                  0.002 * k if k % 5 != 1 else None, 2.0 + 0.001 * k if k % 5 == 0 else None)
        if k % 50 == 20:  # a NaN now and then: counted as invalid either way
            sample = (t, (math.nan, 0.0, -9.81), (0.0, 0.0, 0.02), math.nan, None)
        # WHEN one is fed the sample, the other its measurements one by one
        n = whole.update_sample(sample)
        measurements = sample_measurements(sample)
        for m in measurements:
            parts.update(m)
        # THEN it says how many it held, and both estimate the same
        assert n == len(measurements)
        assert whole.estimator.estimate() == parts.estimator.estimate()
        assert whole.estimator.health(t) == parts.estimator.health(t)
    assert whole.thrust_demand_n(Mode.DEPTH_HOLD, t) == parts.thrust_demand_n(Mode.DEPTH_HOLD, t)


class _ByParts:
    """A navigator without ``update_sample`` (as a wrapper such as the paper trace's): fed one by one."""

    def __init__(self, inner: Navigator) -> None:
        self._inner = inner

    def update(self, measurement) -> None:
        self._inner.update(measurement)

    def inputs(self, t_ns: int):
        return self._inner.inputs(t_ns)

    def thrust_demand_n(self, mode, t_ns: int):
        return self._inner.thrust_demand_n(mode, t_ns)


def test_the_process_feeds_a_tick_whole_or_by_parts_to_the_same_answers():
    # GIVEN two autopilots on the replay link, in AUTO on a point, one navigator taking samples whole
    from cuv_hil.config import with_overrides
    from cuv_hil.mavlink import hil
    from cuv_hil.mission.replay import build_replay_autopilot
    from cuv_hil.system import load_run_config

    config = with_overrides(load_run_config(), {
        "autopilot.gcs": None, "autopilot.mode_schedule": [{"at_s": 0.05, "mode": "AUTO"}],
        "autopilot.reference": {"kind": "point", "north_m": 5.0, "east_m": -3.0, "depth_m": 1.0}})
    whole, whole_link = build_replay_autopilot(config)
    parts, parts_link = build_replay_autopilot(config)
    parts.navigator = _ByParts(parts.navigator)
    rng = np.random.default_rng(3)
    all_bits = hil.ACCEL_BITS | hil.GYRO_BITS | hil.MAG_BITS | hil.ABS_PRESSURE_BIT
    # WHEN the same HIL_SENSOR stream arrives (every fifth with the pressure, some fields missing, a NaN)
    for k in range(500):
        fields = [float(v) for v in rng.normal(0, 0.05, 9)]
        fields[6:9] = [0.2 + fields[6], 0.01 + fields[7], 0.4]
        if k == 300:
            fields[5] = math.nan
        updated = all_bits if k % 5 == 0 else all_bits & ~hil.ABS_PRESSURE_BIT
        if k % 37 == 7:
            updated = hil.MAG_BITS
        msg = hil.mavlink2.MAVLink_hil_sensor_message(
            1_000_000 + k * 4000, *fields, 1013.25 + 10.0, 0.0, 0.0, 15.0, updated, 0)
        whole.handle(msg)
        parts.handle(msg)
    # THEN the same answers, modes and counters (measurements counted alike)
    assert whole.mode is parts.mode is Mode.AUTO and any(whole.thrust_n)  # steering on the estimate
    assert whole_link.sent == parts_link.sent
    assert whole.counters == parts.counters and whole.counters.measurements > 1000
