"""The plant's sensors: noise statistics, rates, physics of each reading, faults, seeding, config errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cuv_hil.config import ConfigError, from_mapping, load, with_overrides
from cuv_hil.errors import UserError
from cuv_hil.geo import GeoOrigin, heading_from_mag, lat_lon_to_ned, wrap_pi
from cuv_hil.plant.noise import DRAWS_PER_BLOCK, NormalBlocks
from cuv_hil.plant.samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from cuv_hil.plant.sensor_params import Fault, SensorParams
from cuv_hil.plant.sensors import SensorSuite, sensor_rng
from cuv_hil.plant.state import Truth

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "sensors"
DEFAULT = load(CONFIGS / "default.yaml", SensorParams)
PERFECT = load(CONFIGS / "perfect.yaml", SensorParams)
NAMES = ("imu", "mag", "pressure", "dvl", "gps")
N_STATS = 100_000
MS = 1_000_000


def truth(t_ns: int = 0, eta=(0.0,) * 6, nu=(0.0,) * 6, nu_dot=(0.0,) * 6) -> Truth:
    return Truth(t_ns, tuple(eta), tuple(nu), tuple(nu_dot), (0.0,) * 6, (0.0, 0.0, 0.0))


def only(params: SensorParams, name: str) -> SensorParams:
    """``params`` with every sensor but ``name`` disabled."""
    return with_overrides(params, {f"{other}.enabled": other == name for other in NAMES})


def run(suite: SensorSuite, n_steps: int, step_ns: int, make=lambda t: truth(t)) -> list:
    out = []
    for k in range(n_steps):
        out.extend(suite.sample(make(k * step_ns)))
    return out


def period_ns(rate_hz: float) -> int:
    return round(1e9 / rate_hz)


def collect(name: str, n: int, make, params: SensorParams = DEFAULT, seed: int = 7) -> list:
    """``n`` samples of one sensor alone, calling it exactly at its rate."""
    p = only(params, name)
    return run(SensorSuite(p, seed), n, period_ns(getattr(p, name).rate_hz), make)


def assert_white(errors: np.ndarray, sigma: float) -> None:
    """Sample sigma within 5 % of the configured one, mean within 4 standard errors of zero."""
    assert errors.std() == pytest.approx(sigma, rel=0.05)
    assert abs(errors.mean()) < 4 * sigma / math.sqrt(errors.size)


# --------------------------------------------------------------------------- noise statistics


def test_gyro_and_accel_noise_have_the_3dm_gx1_sigmas():
    # GIVEN a vehicle turning steadily and pitched, so the truth is not zero
    nu = (0.5, 0.1, 0.0, 0.02, -0.01, 0.3)
    eta = (0.0, 0.0, 2.0, 0.05, 0.1, 1.0)
    samples = collect("imu", N_STATS, lambda t: truth(t, eta, nu))
    exact = collect("imu", 1, lambda t: truth(t, eta, nu), params=PERFECT)[0]
    # WHEN 100k samples are compared with the noise-free reading
    accel = np.array([s.accel_mps2 for s in samples]) - exact.accel_mps2
    gyro = np.array([s.gyro_rads for s in samples]) - exact.gyro_rads
    # THEN each axis has the paper's sigma: 0.1 m/s^2 and 0.0401 rad/s, zero mean, uncorrelated axes
    for axis in range(3):
        assert_white(accel[:, axis], DEFAULT.imu.accel_sigma_mps2)
        assert_white(gyro[:, axis], DEFAULT.imu.gyro_sigma_rads)
    correlation = np.corrcoef(np.hstack([accel, gyro]).T) - np.eye(6)
    assert np.abs(correlation).max() < 0.02


def test_heading_from_the_magnetometer_has_sigma_0_0489_rad_about_true_heading():
    # GIVEN a level vehicle turning slowly through every heading (the wrap at +-pi included)
    def make(t_ns: int) -> Truth:
        return truth(t_ns, eta=(0.0, 0.0, 1.0, 0.0, 0.0, wrap_pi(0.1 * t_ns * 1e-9)))

    samples = collect("mag", N_STATS, make)
    # WHEN the autopilot's way of computing heading is applied (declination added back)
    declination = math.radians(DEFAULT.mag.declination_deg)
    errors = np.array([wrap_pi(heading_from_mag(s.field_gauss, declination) - make(s.t_ns).eta[5]) for s in samples])
    # THEN the heading error is white with the paper's 0.0489 rad
    assert_white(errors, DEFAULT.mag.heading_sigma_rad)


def test_depth_from_pressure_has_the_configured_sigma():
    # GIVEN the vehicle at 5 m depth
    samples = collect("pressure", N_STATS, lambda t: truth(t, eta=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0)))
    p = DEFAULT.pressure
    hpa_per_m = p.water_density_kgpm3 * DEFAULT.gravity_mps2 / 100.0
    # WHEN pressure is turned back into depth
    depth = (np.array([s.abs_pressure_hpa for s in samples]) - p.atmosphere_hpa) / hpa_per_m
    # THEN depth is 5 m with sigma_hpa / (rho g) of scatter (~5 mm)
    assert_white(depth - 5.0, p.sigma_hpa / hpa_per_m)


def test_dvl_noise_is_one_metre_per_second_on_each_axis():
    nu = (0.5, -0.1, 0.05, 0.0, 0.0, 0.0)
    samples = collect("dvl", N_STATS, lambda t: truth(t, nu=nu))
    errors = np.array([s.velocity_body_mps for s in samples]) - nu[:3]
    for axis in range(3):
        assert_white(errors[:, axis], DEFAULT.dvl.sigma_mps)


def test_gps_position_noise_is_the_configured_sigma_in_local_metres():
    # GIVEN a surfaced vehicle 120 m north, 40 m west of the origin, heading east at 0.5 m/s
    eta = (120.0, -40.0, 0.0, 0.0, 0.0, math.pi / 2)
    samples = collect("gps", N_STATS, lambda t: truth(t, eta=eta, nu=(0.5, 0, 0, 0, 0, 0)))
    origin = GeoOrigin(DEFAULT.gps.origin.lat_deg, DEFAULT.gps.origin.lon_deg)
    # WHEN each fix is mapped back to local metres
    local = np.array([lat_lon_to_ned(s.lat_deg, s.lon_deg, origin) for s in samples])
    g = DEFAULT.gps
    # THEN north and east scatter by the horizontal sigma, altitude by the vertical, velocity by its own
    assert_white(local[:, 0] - 120.0, g.horizontal_sigma_m)
    assert_white(local[:, 1] + 40.0, g.horizontal_sigma_m)
    assert_white(np.array([s.alt_m for s in samples]), g.vertical_sigma_m)
    vel = np.array([s.vel_ned_mps for s in samples]) - (0.0, 0.5, 0.0)
    for axis in range(3):
        assert_white(vel[:, axis], g.velocity_sigma_mps)
    assert {s.eph_m for s in samples} == {g.horizontal_sigma_m} and {s.satellites for s in samples} == {g.satellites}


# --------------------------------------------------------------------------- rates and scheduling


def test_each_sensor_produces_its_rate_over_ten_simulated_seconds():
    # GIVEN the default suite stepped at 1 ms at the surface for 10 s
    samples = run(SensorSuite(DEFAULT, 1), 10_000, MS)
    # THEN 250 Hz IMU and mag, 50 Hz pressure, 10 Hz DVL, 5 Hz GPS
    counts = {kind: sum(isinstance(s, kind) for s in samples) for kind in (ImuSample, MagSample, PressureSample, DvlSample, GpsSample)}
    assert counts == {ImuSample: 2500, MagSample: 2500, PressureSample: 500, DvlSample: 100, GpsSample: 50}
    # AND the IMU is exactly every 4 ms
    imu_t = np.array([s.t_ns for s in samples if isinstance(s, ImuSample)])
    assert set(np.diff(imu_t).tolist()) == {4 * MS}


def test_samples_come_in_a_fixed_order_when_several_are_due():
    first = SensorSuite(DEFAULT, 1).sample(truth(0))
    assert [type(s) for s in first] == [ImuSample, MagSample, PressureSample, DvlSample, GpsSample]


def test_a_rate_with_an_inexact_period_does_not_drift():
    # GIVEN a 3 Hz DVL (period 333,333,333.3 ns) started at t = 0 and next called near t = 1000 s
    params = only(with_overrides(DEFAULT, {"dvl.rate_hz": 3.0}), "dvl")
    suite = SensorSuite(params, 1)
    suite.sample(truth(0))
    assert len(suite.sample(truth(999_800_000_000))) == 1  # late: due since 0.33 s, one sample for all 2999 instants
    assert suite.counters()["dvl"]["skipped"] == 2998
    # WHEN stepped at 1 us across 1000 s
    samples = [s for k in range(10_000) for s in suite.sample(truth(1000 * 10**9 - 5_000 + 1000 * k))]
    # THEN the 3000th instant is exactly 1000 s and the 3001st round(3001e9 / 3) ns: no drift, no rounding walk
    assert [s.t_ns for s in samples] == [1000 * 10**9]
    assert suite.sample(truth(1000_333_333_332)) == []
    assert len(suite.sample(truth(1000_333_333_333))) == 1


def test_a_caller_slower_than_the_sensor_gets_one_sample_per_call_and_skips_are_counted():
    # GIVEN a 250 Hz IMU called every 10 ms for 1 s
    suite = SensorSuite(only(DEFAULT, "imu"), 1)
    samples = run(suite, 100, 10 * MS)
    # THEN one sample per call, never a late burst, and the passed-over instants are counted
    assert len(samples) == 100
    assert suite.counters()["imu"] == {"produced": 100, "skipped": 248 - 100}  # 248 instants in [0, 0.99 s]


def test_nothing_due_returns_an_empty_list_until_the_earliest_next_due_time():
    suite = SensorSuite(DEFAULT, 1)
    assert len(suite.sample(truth(0))) == 5
    assert suite.next_due_ns == 4 * MS
    assert all(suite.sample(truth(t)) == [] for t in range(MS, 4 * MS, MS))
    assert [type(s) for s in suite.sample(truth(4 * MS))] == [ImuSample, MagSample]


def test_the_schedule_starts_at_the_first_sample():
    # GIVEN a run whose clock starts at 7.5 s
    suite = SensorSuite(only(DEFAULT, "dvl"), 1)
    samples = [s for t in range(7500 * MS, 8500 * MS, MS) for s in suite.sample(truth(t))]
    # THEN the DVL samples at 7.5 s and every 100 ms after, with nothing counted as skipped
    assert [s.t_ns for s in samples] == [7500 * MS + 100 * MS * k for k in range(10)]
    assert suite.counters()["dvl"]["skipped"] == 0


# --------------------------------------------------------------------------- what each sensor reads


def perfect_first(name: str, **truth_fields) -> object:
    (sample,) = SensorSuite(only(PERFECT, name), 1).sample(truth(0, **truth_fields))
    return sample


def test_accelerometer_at_rest_and_level_reads_minus_g_on_z():
    s = perfect_first("imu")
    assert s.accel_mps2 == pytest.approx((0.0, 0.0, -PERFECT.gravity_mps2), abs=1e-12)
    assert s.gyro_rads == (0.0, 0.0, 0.0)
    # AND with noise the mean over 100k samples is still (0, 0, -g) within a few standard errors
    mean = np.mean([s.accel_mps2 for s in collect("imu", N_STATS, truth)], axis=0)
    assert mean == pytest.approx((0.0, 0.0, -DEFAULT.gravity_mps2), abs=4 * DEFAULT.imu.accel_sigma_mps2 / math.sqrt(N_STATS))


def test_accelerometer_at_rest_pitched_and_rolled_feels_gravity_in_body_axes():
    # GIVEN nose up by 0.2 rad, rolled right by 0.3 rad, at rest
    theta, phi = 0.2, 0.3
    s = perfect_first("imu", eta=(0, 0, 3.0, phi, theta, 1.0))
    g = PERFECT.gravity_mps2
    # THEN the reaction to gravity: forward axis up (+x), right wing down (-y), |f| = g
    assert s.accel_mps2 == pytest.approx(
        (g * math.sin(theta), -g * math.cos(theta) * math.sin(phi), -g * math.cos(theta) * math.cos(phi)), abs=1e-12
    )
    assert math.hypot(*s.accel_mps2) == pytest.approx(g, rel=1e-12)


def test_accelerometer_reads_the_centripetal_term_in_a_steady_turn():
    # GIVEN a steady level turn to starboard: u = 0.5 m/s, r = 0.3 rad/s, nu_dot = 0, some sway v
    u, v, r = 0.5, 0.1, 0.3
    s = perfect_first("imu", nu=(u, v, 0.0, 0.0, 0.0, r))
    # THEN the accelerometer feels r*u = 0.15 m/s^2 towards the centre (starboard, +y) and -r*v on x
    assert s.accel_mps2 == pytest.approx((-r * v, r * u, -PERFECT.gravity_mps2), abs=1e-12)
    assert s.gyro_rads == (0.0, 0.0, r)


def test_accelerometer_adds_the_body_acceleration():
    s = perfect_first("imu", nu_dot=(0.4, -0.2, 0.1, 0.0, 0.0, 0.0))
    assert s.accel_mps2 == pytest.approx((0.4, -0.2, 0.1 - PERFECT.gravity_mps2), abs=1e-12)


def rotation_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi), by explicit matrices (independent of the sensor code)."""
    cz, sz, cy, sy, cx, sx = math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return rz @ ry @ rx


def test_accelerometer_matches_the_differentiated_earth_frame_velocity_on_a_tumbling_path():
    # GIVEN a vehicle whose attitude and body velocity all vary in time (every rate nonzero)
    def euler(t: float) -> np.ndarray:
        return np.array([0.3 * math.sin(0.7 * t), -0.2 * math.cos(0.5 * t), 1.0 + 0.4 * t])

    def euler_rate(t: float) -> np.ndarray:
        return np.array([0.21 * math.cos(0.7 * t), 0.1 * math.sin(0.5 * t), 0.4])

    def v_body(t: float) -> np.ndarray:
        return np.array([0.5 + 0.1 * math.sin(t), 0.05 * math.cos(2 * t), -0.03 * t])

    def v_body_rate(t: float) -> np.ndarray:
        return np.array([0.1 * math.cos(t), -0.1 * math.sin(2 * t), -0.03])

    t = 1.3
    (phi, theta, psi), (dphi, dtheta, dpsi) = euler(t), euler_rate(t)
    pqr = (  # body rates from Euler angle rates (ZYX)
        dphi - dpsi * math.sin(theta),
        dtheta * math.cos(phi) + dpsi * math.cos(theta) * math.sin(phi),
        -dtheta * math.sin(phi) + dpsi * math.cos(theta) * math.cos(phi),
    )
    s = perfect_first("imu", eta=(0, 0, 2.0, phi, theta, psi), nu=(*v_body(t), *pqr), nu_dot=(*v_body_rate(t), 0, 0, 0))
    # WHEN the earth-frame acceleration is found by differentiating R(t) v(t) numerically
    h = 1e-5
    a_ned = (rotation_body_to_ned(*euler(t + h)) @ v_body(t + h) - rotation_body_to_ned(*euler(t - h)) @ v_body(t - h)) / (2 * h)
    expected = rotation_body_to_ned(phi, theta, psi).T @ (a_ned - (0.0, 0.0, PERFECT.gravity_mps2))
    # THEN the accelerometer reads exactly that specific force (to the finite-difference error)
    assert s.accel_mps2 == pytest.approx(tuple(expected), abs=1e-7)
    assert s.gyro_rads == pytest.approx(pqr, abs=1e-15)


def test_magnetometer_reads_the_ned_field_rotated_into_the_body():
    phi, theta, psi = 0.4, -0.3, 2.2
    s = perfect_first("mag", eta=(0, 0, 1.0, phi, theta, psi))
    m = PERFECT.mag
    dip, decl = math.radians(m.inclination_deg), math.radians(m.declination_deg)
    field_ned = m.field_total_gauss * np.array([math.cos(dip) * math.cos(decl), math.cos(dip) * math.sin(decl), math.sin(dip)])
    assert s.field_gauss == pytest.approx(tuple(rotation_body_to_ned(phi, theta, psi).T @ field_ned), abs=1e-14)


def test_magnetometer_field_has_the_configured_strength_and_dip_and_gives_true_heading():
    # GIVEN a level vehicle heading 1.2 rad (true)
    s = perfect_first("mag", eta=(0, 0, 1.0, 0.0, 0.0, 1.2))
    mx, my, mz = s.field_gauss
    m = PERFECT.mag
    # THEN the field is 0.55 gauss, dipping -69 deg (upward in the southern hemisphere)
    assert math.hypot(mx, my, mz) == pytest.approx(m.field_total_gauss, rel=1e-12)
    assert math.degrees(math.atan2(mz, math.hypot(mx, my))) == pytest.approx(m.inclination_deg, abs=1e-9)
    # AND the level formula gives the magnetic heading, plus declination the true one
    assert wrap_pi(math.atan2(-my, mx)) == pytest.approx(1.2 - math.radians(m.declination_deg), abs=1e-12)
    assert heading_from_mag(s.field_gauss, math.radians(m.declination_deg)) == pytest.approx(1.2, abs=1e-12)


def test_magnetometer_when_tilted_needs_roll_and_pitch_to_give_heading():
    s = perfect_first("mag", eta=(0, 0, 1.0, -0.3, 0.25, -2.9))
    decl = math.radians(PERFECT.mag.declination_deg)
    assert heading_from_mag(s.field_gauss, decl, roll_rad=-0.3, pitch_rad=0.25) == pytest.approx(-2.9, abs=1e-12)


def test_pressure_is_atmosphere_plus_the_water_column_and_atmosphere_above_the_surface():
    p = PERFECT.pressure
    deep = perfect_first("pressure", eta=(0, 0, 12.0, 0, 0, 0))
    assert deep.abs_pressure_hpa == pytest.approx(p.atmosphere_hpa + p.water_density_kgpm3 * PERFECT.gravity_mps2 * 12.0 / 100)
    assert deep.temperature_degc == p.water_temperature_degc
    assert perfect_first("pressure", eta=(0, 0, -0.2, 0, 0, 0)).abs_pressure_hpa == p.atmosphere_hpa


def test_dvl_reads_body_velocity_over_ground():
    assert perfect_first("dvl", nu=(0.4, -0.1, 0.2, 0.3, 0.0, 0.5)).velocity_body_mps == (0.4, -0.1, 0.2)


def test_gps_fix_is_the_vehicle_position_and_earth_velocity():
    # GIVEN a surfaced vehicle 250 m south, 80 m east of the origin, heading east (psi = pi/2) at 1 m/s
    s = perfect_first("gps", eta=(-250.0, 80.0, 0.1, 0.0, 0.0, math.pi / 2), nu=(1.0, 0.0, 0.0, 0, 0, 0))
    origin = GeoOrigin(PERFECT.gps.origin.lat_deg, PERFECT.gps.origin.lon_deg)
    assert lat_lon_to_ned(s.lat_deg, s.lon_deg, origin) == pytest.approx((-250.0, 80.0), abs=1e-6)
    assert s.alt_m == pytest.approx(-0.1)
    assert s.vel_ned_mps == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)


def test_gps_only_when_surfaced():
    # GIVEN 2 s at the surface, 2 s at 1 m depth, 2 s at 0.2 m (antenna out: shallower than 0.3 m)
    def make(t_ns: int) -> Truth:
        depth = 0.0 if t_ns < 2000 * MS else 1.0 if t_ns < 4000 * MS else 0.2
        return truth(t_ns, eta=(0, 0, depth, 0, 0, 0))

    fixes = [s for s in run(SensorSuite(DEFAULT, 3), 6000, MS, make) if isinstance(s, GpsSample)]
    # THEN 5 Hz fixes at the surface, none under water, fixes again once shallow
    seconds = [s.t_ns // (1000 * MS) for s in fixes]
    assert [seconds.count(k) for k in range(6)] == [5, 5, 0, 0, 5, 5]


# --------------------------------------------------------------------------- faults


def dvl_run(suite: SensorSuite, start_ms: int, n: int, nu=(0.5, 0.0, 0.0, 0, 0, 0)) -> list[DvlSample]:
    return [s for k in range(n) for s in suite.sample(truth((start_ms + k) * MS, nu=nu)) if isinstance(s, DvlSample)]


def test_off_silences_one_sensor_and_clearing_resumes_it_with_the_unfaulted_stream():
    # GIVEN two suites with the same seed; in one the DVL is switched off for a second
    faulted, clean = SensorSuite(DEFAULT, 5), SensorSuite(DEFAULT, 5)
    faulted.set_fault("dvl", Fault(kind="off"))
    assert faulted.faults() == {"dvl": Fault(kind="off")}
    off = run(faulted, 1000, MS)
    reference = run(clean, 1000, MS)
    # THEN no DVL sample that second, while the other sensors are unchanged
    assert not any(isinstance(s, DvlSample) for s in off)
    assert off == [s for s in reference if not isinstance(s, DvlSample)]
    # AND once cleared the DVL is back at 10 Hz with exactly the samples it would have given
    faulted.clear_fault("dvl")
    assert faulted.faults() == {}
    assert dvl_run(faulted, 1000, 1000) == dvl_run(clean, 1000, 1000)


def test_stuck_repeats_the_last_values_with_advancing_time():
    suite = SensorSuite(only(DEFAULT, "dvl"), 5)
    last = dvl_run(suite, 0, 500)[-1]
    suite.set_fault("dvl", Fault(kind="stuck"))
    stuck = dvl_run(suite, 500, 1000, nu=(1.5, 0.2, 0.0, 0, 0, 0))
    assert len(stuck) == 10
    assert {s.velocity_body_mps for s in stuck} == {last.velocity_body_mps}
    assert [s.t_ns for s in stuck] == [(500 + 100 * k) * MS for k in range(10)]


def test_stuck_before_the_first_sample_freezes_on_the_first():
    suite = SensorSuite(only(DEFAULT, "pressure"), 5)
    suite.set_fault("pressure", Fault(kind="stuck"))
    samples = run(suite, 200, MS, lambda t: truth(t, eta=(0, 0, t * 1e-9, 0, 0, 0)))
    assert len(samples) == 10 and len({s.abs_pressure_hpa for s in samples}) == 1


def test_bias_adds_to_every_channel_or_to_each_channel():
    nu = (0.4, -0.1, 0.2, 0.0, 0.0, 0.0)
    suite = SensorSuite(only(PERFECT, "dvl"), 1)
    suite.set_fault("dvl", Fault(kind="bias", value=0.25))
    assert suite.sample(truth(0, nu=nu))[0].velocity_body_mps == pytest.approx((0.65, 0.15, 0.45))
    suite.set_fault("dvl", Fault(kind="bias", value=(0.1, 0.0, -0.2)))
    assert suite.sample(truth(100 * MS, nu=nu))[0].velocity_body_mps == pytest.approx((0.5, -0.1, 0.0))
    suite.clear_fault("dvl")
    assert suite.sample(truth(200 * MS, nu=nu))[0].velocity_body_mps == (0.4, -0.1, 0.2)


def test_a_magnetometer_bias_is_a_heading_offset_in_radians():
    suite = SensorSuite(only(PERFECT, "mag"), 1)
    suite.set_fault("mag", Fault(kind="bias", value=0.1))
    (s,) = suite.sample(truth(0, eta=(0, 0, 0, 0, 0, 0.5)))
    assert heading_from_mag(s.field_gauss, math.radians(PERFECT.mag.declination_deg)) == pytest.approx(0.6, abs=1e-12)


def test_a_gps_bias_shifts_the_fix_in_local_metres():
    suite = SensorSuite(only(PERFECT, "gps"), 1)
    suite.set_fault("gps", Fault(kind="bias", value=(3.0, -4.0)))
    (s,) = suite.sample(truth(0))
    origin = GeoOrigin(PERFECT.gps.origin.lat_deg, PERFECT.gps.origin.lon_deg)
    assert lat_lon_to_ned(s.lat_deg, s.lon_deg, origin) == pytest.approx((3.0, -4.0), abs=1e-6)


def test_noise_scale_multiplies_the_sigma():
    # GIVEN the gyro's noise scaled by 3, then by 0
    suite = SensorSuite(only(DEFAULT, "imu"), 2)
    suite.set_fault("imu", Fault(kind="noise_scale", value=3.0))
    gyro = np.array([s.gyro_rads for s in run(suite, 20_000, 4 * MS)])
    # THEN its sigma is three times the configured one, and zero with scale 0
    assert gyro.std(axis=0) == pytest.approx([3 * DEFAULT.imu.gyro_sigma_rads] * 3, rel=0.05)
    suite.set_fault("imu", Fault(kind="noise_scale", value=0.0))
    (s,) = suite.sample(truth(20_000 * 4 * MS))
    assert s.gyro_rads == (0.0, 0.0, 0.0)


def test_bad_faults_are_refused_with_one_line():
    suite = SensorSuite(DEFAULT, 1)
    with pytest.raises(UserError, match=r"^dvl bias \(1\.0, 2\.0\): needs one number or 3 \(u_mps, v_mps, w_mps\)$"):
        suite.set_fault("dvl", Fault(kind="bias", value=(1.0, 2.0)))
    with pytest.raises(UserError, match=r"^sensor 'sonar': no such enabled sensor; enabled: imu, mag, pressure, dvl, gps$"):
        suite.set_fault("sonar", Fault(kind="off"))
    with pytest.raises(ConfigError, match=r"^mission\.yaml: value = -2\.0: noise_scale needs one number >= 0$"):
        from_mapping({"kind": "noise_scale", "value": -2.0}, Fault, source="mission.yaml")
    with pytest.raises(ConfigError, match=r"^mission\.yaml: kind = 'jammed': must be one of"):
        from_mapping({"kind": "jammed"}, Fault, source="mission.yaml")
    # AND the sensor keeps working unfaulted
    assert suite.faults() == {}


# --------------------------------------------------------------------------- seeding


def stream(suite: SensorSuite, kind: type) -> list:
    return [s for s in run(suite, 2000, MS) if isinstance(s, kind)]


def test_same_seed_same_stream_different_seed_different_stream():
    assert run(SensorSuite(DEFAULT, 11), 2000, MS) == run(SensorSuite(DEFAULT, 11), 2000, MS)
    a, b = stream(SensorSuite(DEFAULT, 11), ImuSample), stream(SensorSuite(DEFAULT, 12), ImuSample)
    assert len(a) == len(b) and all(x.gyro_rads != y.gyro_rads for x, y in zip(a, b))


def test_a_sensors_stream_does_not_depend_on_which_other_sensors_exist():
    # GIVEN the full suite and a suite of the IMU alone, same seed
    # THEN the IMU samples are identical: each sensor has its own fixed seed key
    assert stream(SensorSuite(DEFAULT, 11), ImuSample) == stream(SensorSuite(only(DEFAULT, "imu"), 11), ImuSample)
    assert stream(SensorSuite(DEFAULT, 11), DvlSample) == stream(SensorSuite(only(DEFAULT, "dvl"), 11), DvlSample)


def test_sensor_streams_are_children_of_the_seed_sequence():
    # Child key k of SeedSequence(seed).spawn(...) whatever the number spawned: a caller may pass a child of its own
    for key in range(5):
        expected = np.random.default_rng(np.random.SeedSequence(42).spawn(key + 3)[key]).standard_normal(4)
        assert sensor_rng(42, key).standard_normal(4).tolist() == expected.tolist()
    parent = np.random.SeedSequence(42).spawn(2)[1]
    assert SensorSuite(DEFAULT, parent).sample(truth(0)) != SensorSuite(DEFAULT, 42).sample(truth(0))


def test_block_noise_is_the_generators_plain_stream_across_refills():
    blocks = NormalBlocks(np.random.default_rng(3), per_draw=6)
    drawn = [x for _ in range(3 * DRAWS_PER_BLOCK + 5) for x in blocks.take()]
    assert drawn == np.random.default_rng(3).standard_normal(len(drawn)).tolist()


# --------------------------------------------------------------------------- config errors


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("  sigma_mps: 1.0", "  sigma_mps: -1.0", r"dvl\.sigma_mps = -1\.0: must be >= 0$"),
        ("  rate_hz: 250.0            # Hz; *assumed*: PX4", "  rate_hz: 0   # PX4", r"imu\.rate_hz = 0: must be > 0$"),
        ("  horizontal_sigma_m: 1.5", "  horizontal_sigma_m: .nan", r"gps\.horizontal_sigma_m = nan: must be a finite number$"),
        ("    lat_deg: -43.615", "    lat_deg: -95.0", r"gps\.origin\.lat_deg = -95\.0: must be >= -89$"),
        ("  satellites: 10", "  satellites: 10.5", r"gps\.satellites = 10\.5: must be an integer$"),
        ("dvl:  ", "dvl:\n  range_m: 30\n ", r"dvl\.range_m = 30: unknown key; allowed: enabled, rate_hz, sigma_mps$"),
    ],
)
def test_bad_sensor_config_refused_in_one_line(tmp_path, old, new, message):
    text = (CONFIGS / "default.yaml").read_text()
    assert old in text
    path = tmp_path / "sensors.yaml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=r"^" + str(path).replace(".", r"\.") + ": " + message) as info:
        load(path, SensorParams)
    assert "\n" not in str(info.value)


def test_noise_free_config_equals_default_but_for_the_sigmas():
    sigmas = {
        k: 0.0
        for k in ("imu.gyro_sigma_rads", "imu.accel_sigma_mps2", "mag.heading_sigma_rad", "pressure.sigma_hpa",
                  "dvl.sigma_mps", "gps.horizontal_sigma_m", "gps.vertical_sigma_m", "gps.velocity_sigma_mps")
    }
    assert with_overrides(DEFAULT, sigmas) == PERFECT
