"""The autopilot's 250 Hz step on its fast paths gives what the plain compositions give, bit for bit.

Each fast path (the decoder reading HIL_SENSOR's fields directly, the measurements and estimates
built through their slots, the SERVO_OUTPUT_RAW encoder, the duties of six thrusters at once, the
ellipse's point on cached numbers, filterpy's update attributes kept as one record) is checked
here against the slower code it stands for, on random and edge-case inputs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import cuv_hil.mavlink  # noqa: F401
from cuv_hil.autopilot.allocation import thrust_to_duty_pct, thrusts_to_duty_pct
from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.guidance import EllipseTrajectory, Target
from cuv_hil.autopilot.hil_decoder import HilDecoder
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    PositionFix,
    VelocityMeasurement,
    new_depth,
    new_heading,
    new_imu,
    new_position_fix,
    new_velocity,
)
from cuv_hil.autopilot.outputs import ENCODERS, _servo_output_raw
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.autopilot.process_params import AutopilotProcessParams, OutputParams
from cuv_hil.config import load
from cuv_hil.geo import heading_from_mag
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.codec import FrameCodec

ROOT = Path(__file__).resolve().parents[1]
NAV = ROOT / "configs" / "autopilot" / "default.yaml"
_SPECIAL = (0.0, -0.0, math.inf, -math.inf, math.nan, 1e-300, -1e300)


@pytest.fixture(scope="module")
def nav() -> NavigationParams:
    return load(NAV, NavigationParams)


@pytest.fixture(scope="module")
def process_params() -> AutopilotProcessParams:
    from cuv_hil.system import load_run_config

    return load_run_config().autopilot


def _same_float(a: float, b: float) -> bool:
    return math.copysign(1.0, a) == math.copysign(1.0, b) and (a == b or (a != a and b != b))


# --------------------------------------------------------------------------- decode


def _plain_sensor(decoder: HilDecoder, msg) -> list:
    """The decoder as it was: ``hil.parse_hil_sensor``, ``geo.heading_from_mag``, the dataclasses."""
    frame = hil.parse_hil_sensor(msg)
    t_ns = hil.usec_to_t_ns(frame.time_usec)
    out = []
    if frame.accel_mps2 is not None and frame.gyro_rads is not None:
        out.append(ImuMeasurement(t_ns, frame.accel_mps2, frame.gyro_rads))
    if frame.mag_gauss is not None:
        out.append(HeadingMeasurement(t_ns, heading_from_mag(frame.mag_gauss, decoder._declination_rad)))
    if frame.abs_pressure_hpa is not None:
        p = decoder.params
        out.append(DepthMeasurement(t_ns, (frame.abs_pressure_hpa - p.atmosphere_hpa) * 100.0
                                    / (p.water_density_kgpm3 * p.gravity_mps2)))
    return out


def test_the_decoder_gives_the_measurements_of_parse_hil_sensor_and_heading_from_mag(process_params):
    # GIVEN HIL_SENSOR messages with random fields and every combination of fresh fields,
    # magnetometer readings among them that decide a zero's sign, infinities and NaN
    decoder = HilDecoder(process_params.decoder)
    rng = np.random.default_rng(7)
    for k in range(600):
        fields = [float(v) for v in rng.normal(0, 1, 9)]
        if k % 3 == 0:
            fields[6:9] = [float(rng.choice(_SPECIAL)) for _ in range(3)]
        updated = int(rng.choice([hil.ACCEL_BITS | hil.GYRO_BITS | hil.MAG_BITS | hil.ABS_PRESSURE_BIT,
                                  hil.ACCEL_BITS, hil.GYRO_BITS | hil.MAG_BITS, hil.ABS_PRESSURE_BIT, 0x1, 0]))
        msg = hil.mavlink2.MAVLink_hil_sensor_message(
            1_000_000 + k * 4000, *fields, 1013.25 + 200.0 * float(rng.random()), 0.0, 0.0, 15.0, updated, 0)
        # WHEN decoded THEN the same measurements, to the bit and the sign of zero
        fast, plain = decoder.sensor(msg), _plain_sensor(decoder, msg)
        assert [type(m) for m in fast] == [type(m) for m in plain]
        for a, b in zip(fast, plain):
            assert a.t_ns == b.t_ns
            if isinstance(a, HeadingMeasurement):
                assert _same_float(a.heading_rad, b.heading_rad), (msg.xmag, msg.ymag, msg.zmag)
            else:
                assert a == b


def test_measurements_built_through_their_slots_are_the_dataclasses():
    # GIVEN each measurement made both ways THEN equal, equally hashed, the same class, still frozen
    pairs = [
        (new_imu(1, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)), ImuMeasurement(1, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))),
        (new_heading(2, 0.5), HeadingMeasurement(2, 0.5)),
        (new_depth(3, 1.5), DepthMeasurement(3, 1.5)),
        (new_velocity(4, (0.1, 0.2, 0.3)), VelocityMeasurement(4, (0.1, 0.2, 0.3))),
        (new_position_fix(5, 1.0, 2.0, 3.0), PositionFix(5, 1.0, 2.0, 3.0)),
    ]
    for fast, plain in pairs:
        assert type(fast) is type(plain) and fast == plain and hash(fast) == hash(plain) and repr(fast) == repr(plain)
        with pytest.raises(AttributeError):
            fast.t_ns = 0


# --------------------------------------------------------------------------- outputs


def _message_state(msg) -> dict:
    state = dict(msg.__dict__)
    state["_header"] = dict(msg._header.__dict__)
    return state


@pytest.mark.parametrize("channels", [(1, 2, 3, 4, 5, 6), (16, 3, 9, 1, 2, 10)])
def test_the_servo_encoder_makes_the_message_and_bytes_of_the_plain_composition(process_params, channels):
    # GIVEN duties in range, beyond it, NaN and infinite, armed or not, any reversal pattern and channel map
    encode = ENCODERS["servo_output_raw"]
    out = OutputParams(channels=channels)
    rng = np.random.default_rng(len(channels) + channels[0])
    codec = FrameCodec(hil.mavlink2.MAVLink(None, 1, 1))
    base = process_params.navigation.allocation.pwm
    for k in range(300):
        pwm = base.model_copy(update={"reversed": tuple(bool(b) for b in rng.integers(0, 2, 6))}) if k % 50 == 0 else base
        duty = tuple(float(v) for v in rng.uniform(-130, 130, 6))
        if k % 4 == 0:
            duty = tuple(float(rng.choice(_SPECIAL + (d,))) for d in duty)
        armed = bool(k % 7)
        t_usec = int(rng.integers(0, 1 << 40))
        # WHEN encoded by both THEN the same message object (attributes in the same order) and the same frame
        fast, plain = encode(t_usec, duty, armed, out, pwm), _servo_output_raw(t_usec, duty, armed, out, pwm)
        assert type(fast) is type(plain)
        assert list(fast.__dict__) == list(plain.__dict__)
        assert _message_state(fast) == _message_state(plain)
        assert codec.pack(fast) == codec.pack(plain) and fast.pack(hil.mavlink2.MAVLink(None, 1, 1)) == plain.pack(
            hil.mavlink2.MAVLink(None, 1, 1))


def test_six_duties_at_once_are_each_thrusters_duty(nav):
    fit = nav.allocation.fit
    rng = np.random.default_rng(3)
    for _ in range(200):
        thrusts = tuple(float(rng.choice(_SPECIAL + (v, v, v, fit.min_thrust_n))) for v in rng.normal(0, 30, 6))
        fast, plain = thrusts_to_duty_pct(thrusts, fit), tuple(thrust_to_duty_pct(t, fit) for t in thrusts)
        assert all(_same_float(a, b) for a, b in zip(fast, plain)) and len(fast) == 6


# --------------------------------------------------------------------------- guidance


def test_the_ellipse_point_is_the_formula_of_its_params(nav):
    # GIVEN the Fig. 5 ellipse started at 10 s WHEN asked at times before, during and after the laps
    ep = nav.guidance.ellipse
    ref = EllipseTrajectory(ep, start_t_s=10.0, depth_m=2.0)
    for t in [0.0, 9.999, 10.0, 37.3, 130.0, 10.0 + ep.period_s * ep.laps, 1e4, float("nan")]:
        tau = min(max(t - 10.0, 0.0), ep.period_s * ep.laps)
        angle = math.tau * tau / ep.period_s
        n = ep.centre_north_m + ep.semi_axis_north_m * math.cos(angle)
        e = ep.centre_east_m + ep.semi_axis_east_m * math.sin(angle)
        # THEN the point and the target are the formula's, to the bit
        target = ref.target(t, 0.0, 0.0)
        assert type(target) is Target
        assert all(_same_float(a, b) for a, b in zip(ref.point(t), (n, e)))
        assert all(_same_float(a, b) for a, b in zip(target[:2], (n, e)))
        assert target[2:] == (2.0, t - 10.0 >= ep.period_s * ep.laps, 0)


# --------------------------------------------------------------------------- the filter's attributes


def test_filterpys_update_attributes_follow_the_newest_update(nav):
    # GIVEN our filter after a scalar update: K, y, S, SI, x_post, P_post and the likelihoods are that update's
    est = EkfEstimator(nav.ekf, nav.depth_filter)
    f = est.filter
    y, s = f.innovation(1, 0.2, 0.01, angular=False)
    f.update_scalar(1, y, s)
    assert f.y[0, 0] == y and f.S[0, 0] == s and f.SI[0, 0] == 1.0 / s and f.K.shape == (6, 1)
    np.testing.assert_array_equal(f.x_post, f.x)
    ll1 = f.log_likelihood
    assert ll1 == pytest.approx(-0.5 * (math.log(2 * math.pi * s) + y * y / s), rel=1e-12)
    assert f.mahalanobis == pytest.approx(abs(y) / math.sqrt(s), rel=1e-12)
    # WHEN a value is written THEN it stands until the next update
    f.K = np.ones((6, 1))
    assert f.K[0, 0] == 1.0
    # WHEN filterpy's own vector update runs on it THEN its attributes are filterpy's (as on a bare filter)
    from filterpy.kalman import ExtendedKalmanFilter

    bare = ExtendedKalmanFilter(dim_x=6, dim_z=1)
    bare.x, bare.P = f.x.copy(), f.P.copy()
    H = np.zeros((1, 6))
    H[0, 4] = 1.0
    for kf in (f, bare):
        kf.update(np.array([[0.3]]), lambda _x: H, lambda x: H @ x, R=np.array([[0.5]]))
    np.testing.assert_allclose(f.K, bare.K, rtol=1e-12)
    np.testing.assert_allclose(f.S, bare.S, rtol=1e-12)
    assert f.log_likelihood == pytest.approx(bare.log_likelihood, rel=1e-12)
    # AND the next scalar update replaces them all with its own
    y2, s2 = f.innovation(5, 0.1, 0.02, angular=False)
    f.update_scalar(5, y2, s2)
    assert f.y[0, 0] == y2 and f.S[0, 0] == s2 and not np.array_equal(f.K, bare.K)
    assert f.log_likelihood == pytest.approx(-0.5 * (math.log(2 * math.pi * s2) + y2 * y2 / s2), rel=1e-12)
