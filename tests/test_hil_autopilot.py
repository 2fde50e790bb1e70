"""The autopilot process on a real UDP link, driven by a plant-side pymavlink peer."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.autopilot.modes import Mode
from cuv_hil.config import with_overrides
from cuv_hil.errors import PeerError
from cuv_hil.launch import free_udp_port
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.connection import Link
from cuv_hil.system import build_autopilot, close_all, load_run_config


@pytest.fixture()
def rig(request):
    overrides = getattr(request, "param", {})
    port = free_udp_port()
    config = with_overrides(load_run_config(), {"autopilot.link": f"udpin:127.0.0.1:{port}", **overrides})
    process, closers = build_autopilot(config)
    plant = Link(f"udpout:127.0.0.1:{port}", name="plant", source_system=1, source_component=51, peer=(1, 1))
    yield process, plant
    plant.close()
    close_all(closers)


def exchange(process, plant, msgs, *, answers: int = 1) -> list:
    plant.send_many(msgs)
    got: list = []
    deadline = time.monotonic() + (2.0 if answers else 0.2)  # expecting none: listen briefly
    while (len(got) < answers or not answers) and time.monotonic() < deadline:
        process.serve_once(0.05)
        plant.wait(0.01)
        got += plant.receive()
    return got


def sensor(t_s: float, **fields):
    return hil.hil_sensor(round(t_s * 1e6), **fields)


@pytest.mark.parametrize("rig", [{"autopilot.initial_mode": "DISARMED"}], indirect=True)
def test_disarmed_answers_every_sensor_tick_with_neutral_pwm(rig):
    process, plant = rig
    got = exchange(process, plant, [sensor(0.004)])
    assert process.mode is Mode.DISARMED
    assert len(got) == 1 and got[0].get_type() == "SERVO_OUTPUT_RAW"
    assert got[0].time_usec == 4000
    assert [getattr(got[0], f"servo{c}_raw") for c in range(1, 7)] == [1500] * 6


def test_manual_profile_maps_thrust_through_the_inverse_fit_to_pwm(rig):
    process, plant = rig
    # GIVEN the default profile: 30 N on HL and HR, 1.5 N on the verticals from 8 s
    got = exchange(process, plant, [sensor(10.0)])
    # THEN duty = (30 + 2.05) / 0.446 = 71.86 % -> 1500 + 4 * 71.86 = 1787 us; (1.5 + 2.05)/0.446 -> 1532 us
    assert process.mode is Mode.MANUAL
    assert [getattr(got[0], f"servo{c}_raw") for c in range(1, 7)] == [1787, 1787, 1532, 1532, 1532, 1532]


@pytest.mark.parametrize("rig", [{"autopilot.output.message": "hil_actuator_controls"}], indirect=True)
def test_px4_style_output_sets_armed_and_lockstep(rig):
    process, plant = rig
    got = exchange(process, plant, [sensor(10.0)])
    msg = got[0]
    assert msg.get_type() == "HIL_ACTUATOR_CONTROLS" and msg.time_usec == 10_000_000
    assert msg.mode & 128 and msg.flags & 1
    assert msg.controls[0] == pytest.approx((30 + 2.05) / 0.446 / 100, rel=1e-6)


def test_a_resent_tick_is_answered_again_and_not_measured_twice(rig):
    process, plant = rig
    tick = [hil.vision_speed_estimate(8000, (0.3, 0, 0), 1.0), sensor(0.008, gyro_rads=(0, 0, 0.1), accel_mps2=(0, 0, -9.8))]
    first = exchange(process, plant, tick)
    measured = process.counters.measurements
    again = exchange(process, plant, tick)
    old = exchange(process, plant, [sensor(0.004)], answers=0)
    assert bytes(first[0].get_msgbuf())[10:-2] == bytes(again[0].get_msgbuf())[10:-2]  # same payload, new seq
    assert process.counters.measurements == measured
    assert process.counters.duplicates == 2  # the DVL and the HIL_SENSOR of the re-sent tick
    assert process.counters.out_of_order == 1 and old == []
    assert process.counters.steps == 1


@pytest.mark.parametrize("rig", [{"autopilot.manual.profile": ()}], indirect=True)
def test_manual_control_sticks_drive_the_thrusters(rig):
    process, plant = rig
    # GIVEN no profile: MANUAL needs a pilot, so the process starts refused and DISARMED
    assert process.mode is Mode.DISARMED and "MANUAL refused" in process.last_refusal
    # WHEN the pilot pushes full ahead and MANUAL is asked for
    exchange(process, plant, [mavlink2.MAVLink_manual_control_message(1, 1000, 0, 500, 0, 0), sensor(0.004)])
    assert process.request_mode(Mode.MANUAL).accepted
    got = exchange(process, plant, [sensor(0.008)])
    # THEN both horizontal thrusters go to full (42.55 N = 100 % duty = 1900 us), the verticals stay neutral
    assert [getattr(got[0], f"servo{c}_raw") for c in range(1, 7)] == [1900, 1900, 1500, 1500, 1500, 1500]


def test_modes_whose_inputs_are_missing_are_refused_with_the_reason(rig):
    process, _ = rig
    result = process.request_mode(Mode.DEPTH_HOLD)
    assert not result.accepted and process.mode is Mode.MANUAL
    assert result.reason == "DEPTH_HOLD refused: no depth estimate; no heading estimate"
    assert process.counters.mode_refusals == 1


def test_garbage_foreign_and_a_burst_do_not_stop_the_autopilot(rig):
    process, plant = rig
    plant.write_bytes(b"\xfe\x00garbage\xfd" * 10)
    whole = bytes(sensor(0.001, accel_mps2=(0.1, 0.2, -9.8), temperature_degc=12.0).pack(mavlink2.MAVLink(None, 1, 51)))
    plant.write_bytes(whole[: len(whole) // 2])  # a datagram cut short
    plant.write_bytes(bytes(sensor(0.002).pack(mavlink2.MAVLink(None, 42, 1))))
    for k in range(100):
        plant.send_many([mavlink2.MAVLink_heartbeat_message(6, 0, 0, 0, 4, 3)] * 100)  # 10k messages
        process.serve_once(0.0)
    got = exchange(process, plant, [sensor(0.004)])
    assert got and got[-1].time_usec == 4000
    c = process.link.counters
    assert c.bad >= 2 and c.unexpected_source == 1
    assert process.counters.other == 10_000
    assert process.counters.steps == 1


@pytest.mark.parametrize("rig", [{"autopilot.startup_timeout_s": 0.3}], indirect=True)
def test_a_plant_that_never_speaks_is_a_clear_error(rig):
    process, _ = rig
    with pytest.raises(PeerError, match=r"plant silent on HIL link udpin:127\.0\.0\.1:\d+: no HIL_SENSOR within 0\.3 s"):
        process.run(poll_s=0.05)


@pytest.mark.parametrize("rig", [{"autopilot.perfect_sensors": True}], indirect=True)
def test_perfect_sensors_steer_by_the_truth_message(rig):
    import math

    process, plant = rig
    seen = []
    process.navigator.update = seen.append  # observe what reaches the navigation stack
    truth = hil.hil_state_quaternion(
        8000, euler_rad=(0.0, 0.0, math.radians(30)), rates_rads=(0.0, 0.0, 0.05), lat_deg=-43.615,
        lon_deg=172.730, alt_m=-2.5, vel_ned_mps=(0.5 * math.cos(math.radians(30)), 0.5 * math.sin(math.radians(30)), 0.0),
        accel_body_mps2=(0.0, 0.0, 0.0),
    )
    exchange(process, plant, [truth, hil.vision_speed_estimate(8000, (9.0, 9.0, 9.0), 1.0), sensor(0.008, gyro_rads=(1, 1, 1), accel_mps2=(1, 1, 1))])
    kinds = {type(m).__name__: m for m in seen}
    # THEN the truth becomes the measurements and the (noisy) sensors are not used
    assert len(seen) == 5
    assert kinds["HeadingMeasurement"].heading_rad == pytest.approx(math.radians(30), abs=1e-6)
    assert kinds["DepthMeasurement"].depth_m == pytest.approx(2.5)
    assert kinds["VelocityMeasurement"].velocity_body_mps == pytest.approx((0.5, 0.0, 0.0), abs=0.01)
    assert kinds["ImuMeasurement"].accel_mps2 == pytest.approx((0.0, 0.0, -9.81), abs=1e-3)
    assert kinds["PositionFix"].north_m == pytest.approx(0.0, abs=0.01)
