"""HIL message builders and parsers: fields_updated bits, units, lockstep pairing, sanitising."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.mavlink import hil


def roundtrip(msg):
    mav = mavlink2.MAVLink(None, 1, 51)
    return mav.parse_buffer(bytes(msg.pack(mav)))[0]


def test_fields_updated_names_only_the_fresh_fields():
    assert hil.hil_sensor(0).fields_updated == 0
    assert hil.hil_sensor(0, accel_mps2=(0, 0, -9.81)).fields_updated == 0x7
    assert hil.hil_sensor(0, gyro_rads=(0, 0, 0)).fields_updated == 0x38
    assert hil.hil_sensor(0, mag_gauss=(0.2, 0, 0.5)).fields_updated == 0x1C0
    assert hil.hil_sensor(0, abs_pressure_hpa=1100.0).fields_updated == 0x200
    assert hil.hil_sensor(0, temperature_degc=12.0).fields_updated == 0x1000
    full = hil.hil_sensor(
        0, accel_mps2=(0, 0, 0), gyro_rads=(0, 0, 0), mag_gauss=(0, 0, 0), abs_pressure_hpa=1.0, temperature_degc=1.0
    )
    assert full.fields_updated == 0x7 | 0x38 | 0x1C0 | 0x200 | 0x1000


def test_hil_sensor_reads_back_only_what_was_updated():
    msg = roundtrip(hil.hil_sensor(123_456, gyro_rads=(0.1, -0.2, 0.3), abs_pressure_hpa=1113.5))
    frame = hil.parse_hil_sensor(msg)
    assert frame.time_usec == 123_456
    assert frame.accel_mps2 is None and frame.mag_gauss is None and frame.temperature_degc is None
    assert frame.gyro_rads == pytest.approx((0.1, -0.2, 0.3), abs=1e-6)
    assert frame.abs_pressure_hpa == pytest.approx(1113.5, rel=1e-6)


def test_gps_units_on_the_wire():
    msg = roundtrip(
        hil.hil_gps(5, lat_deg=-43.615, lon_deg=172.73, alt_m=-0.1, vel_ned_mps=(0.0, 0.5, 0.0), eph_m=1.5, satellites=10)
    )
    assert msg.lat == -436150000 and msg.lon == 1727300000 and msg.alt == -100
    assert msg.eph == 150 and msg.ve == 50 and msg.vel == 50 and msg.cog == 9000 and msg.fix_type == 3


def test_truth_quaternion_of_a_yaw_is_about_z():
    msg = hil.hil_state_quaternion(
        0, euler_rad=(0.0, 0.0, math.pi / 2), rates_rads=(0, 0, 0.1), lat_deg=0.0, lon_deg=0.0, alt_m=-2.0,
        vel_ned_mps=(0.5, 0, 0), accel_body_mps2=(0, 0, 0),
    )
    w, x, y, z = msg.attitude_quaternion
    assert (w, x, y, z) == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
    assert msg.alt == -2000 and msg.vx == 50


def test_servo_output_raw_answers_its_tick_modulo_2_32():
    t_usec = (1 << 32) + 4000  # 71 minutes and a bit of simulated time
    cmd = hil.parse_actuators(roundtrip(hil.servo_output_raw(t_usec, [1100, 1200, 1300, 1400, 1500, 1600])), (1, 2, 3, 4, 5, 6))
    assert cmd.pwm_us == (1100, 1200, 1300, 1400, 1500, 1600)
    assert cmd.answers(t_usec) and not cmd.answers(t_usec + 4000)


def test_hil_actuator_controls_armed_bit_and_lockstep_flag():
    msg = roundtrip(hil.hil_actuator_controls(8000, [0.5, -0.5], armed=True, lockstep=True))
    assert msg.mode & 128 and msg.flags & 1
    cmd = hil.parse_actuators(msg, (1, 2, 3, 4, 5, 6))
    assert cmd.armed and cmd.normalized == pytest.approx((0.5, -0.5, 0, 0, 0, 0))
    disarmed = hil.parse_actuators(roundtrip(hil.hil_actuator_controls(8000, [0.5], armed=False, lockstep=False)), (1,))
    assert not disarmed.armed


def test_other_messages_are_no_actuator_command():
    assert hil.parse_actuators(hil.hil_sensor(0), (1, 2, 3, 4, 5, 6)) is None


def test_pwm_outside_1000_2000_is_clamped_and_counted():
    out = hil.sanitize_pwm((900, 1000, 1500, 2000, 2600, 0), min_us=1000, max_us=2000)
    assert out.values == (1000, 1000, 1500, 2000, 2000, 0)  # 0 = output off, passed on
    assert out.clamped == 2 and not out.rejected


def test_non_finite_controls_reject_the_message():
    assert hil.sanitize_normalized((0.1, math.nan, 0, 0, 0, 0)).rejected
    assert hil.sanitize_normalized((math.inf,) * 6).rejected
    ok = hil.sanitize_normalized((1.5, -2.0, 0.25, 0, 0, 0))
    assert ok.values == (1.0, -1.0, 0.25, 0, 0, 0) and ok.clamped == 2


def test_too_many_channels_is_a_programming_error():
    with pytest.raises(ValueError):
        hil.servo_output_raw(0, [1500] * 17)
