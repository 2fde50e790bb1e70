"""The plant bridge in lockstep against a real pymavlink peer over UDP: answers, bad input, failsafe, silence."""

from __future__ import annotations

import math

import pytest

from cuv_hil.config import with_overrides
from cuv_hil.errors import PeerError
from cuv_hil.launch import free_udp_port
from cuv_hil.mavlink import hil
from cuv_hil.system import build_plant, close_all, load_run_config
from hil_peer import ScriptedPeer


def plant_and_peer(answer, duration_s: float = 2.0, **overrides):
    port = free_udp_port()
    config = with_overrides(
        load_run_config(),
        {"duration_s": duration_s, "bridge.link": f"udpout:127.0.0.1:{port}", **overrides},
    )
    peer = ScriptedPeer(f"udpin:127.0.0.1:{port}", answer)
    peer.start()
    bridge, closers = build_plant(config)
    return config, bridge, closers, peer


def run(answer, duration_s: float = 2.0, **overrides):
    config, bridge, closers, peer = plant_and_peer(answer, duration_s, **overrides)
    try:
        summary = bridge.run_lockstep(config.duration_ns)
        return bridge, summary, peer
    finally:
        peer.stop()
        close_all(closers)


def pwm(value_us: int, horizontal_only: bool = True):
    def answer(msg, mav):
        values = [value_us, value_us, 1500, 1500, 1500, 1500] if horizontal_only else [value_us] * 6
        return [hil.servo_output_raw(msg.time_usec, values)]

    return answer


def test_lockstep_answers_every_tick_and_the_vehicle_moves():
    # GIVEN a peer commanding both horizontal thrusters to 1700 us (+50 % duty)
    bridge, summary, peer = run(pwm(1700))
    truth = bridge.vehicle.truth()
    # THEN every one of the 500 ticks of 2 s was answered, none stale
    assert summary["ticks"] == 500 and summary["actuators"]["answered"] == 500
    assert summary["actuators"]["stale"] == 0 and summary["actuators"]["failsafe_entries"] == 0
    # AND the ESCs deliver 0.446*50 - 2.05 = 20.25 N each after their ramp: the vehicle surges ahead
    assert truth.thrust_n[0] == pytest.approx(20.25, abs=0.2)
    assert truth.nu[0] > 0.2 and truth.eta[0] > 0.2
    # AND the peer saw truth and sensors, GPS while at the surface
    assert peer.types["HIL_SENSOR"] == 500 and peer.types["HIL_STATE_QUATERNION"] == 500
    assert peer.types.get("HIL_GPS", 0) > 0 and peer.types["VISION_SPEED_ESTIMATE"] == 20


def test_pwm_out_of_range_is_clamped_and_counted():
    _, summary, _ = run(pwm(2600, horizontal_only=False), duration_s=0.2)
    assert summary["actuators"]["clamped_channels"] == 6 * 50
    assert summary["actuators"]["answered"] == 50


def test_non_finite_controls_are_rejected_and_the_failsafe_zeroes_thrust_then_recovers():
    # GIVEN a PX4-style peer whose controls are NaN from 0.5 s to 1.5 s of simulated time
    def answer(msg, mav):
        t_s = msg.time_usec / 1e6
        value = math.nan if 0.5 <= t_s < 1.5 else 0.6
        return [hil.hil_actuator_controls(msg.time_usec, [value, value, 0, 0, 0, 0], armed=True, lockstep=True)]

    bridge, summary, _ = run(answer, duration_s=2.5)
    act = summary["actuators"]
    # THEN the 250 NaN messages are rejected, the failsafe starts 0.5 s after the last usable one ...
    assert act["rejected"] == 250
    assert act["failsafe_entries"] == 1
    assert act["failsafe_ticks"] == pytest.approx(125, abs=2)  # 1.004 s .. 1.5 s
    # ... and the link recovers: thrust is back at the commanded 60 % when the run ends
    assert bridge.vehicle.truth().thrust_n[0] == pytest.approx(0.446 * 60 - 2.05, abs=0.3)


def test_garbage_foreign_sources_and_a_10k_burst_do_not_stop_the_plant():
    def answer(msg, mav):
        out = [hil.servo_output_raw(msg.time_usec, [1600] * 6)]
        k = msg.time_usec // 4000
        if k % 10 == 3:
            out.insert(0, b"\xfd\x09garbage\x00\x00" * 4)  # garbage
        if k % 10 == 7:
            out.insert(0, bytes(out[-1].pack(type(mav)(None, 1, 1)))[:15])  # a datagram cut short
        if k % 10 == 5:
            out.insert(0, bytes(hil.servo_output_raw(msg.time_usec, [1100] * 6).pack(type(mav)(None, 9, 9))))
        if k == 20:
            out = [hil.mavlink2.MAVLink_heartbeat_message(6, 0, 0, 0, 4, 3)] * 10_000 + out
        return out

    _, summary, _ = run(answer, duration_s=1.0)
    link, act = summary["link"], summary["actuators"]
    assert summary["ticks"] == 250 and act["answered"] == 250
    assert link["bad"] >= 50 and link["unexpected_source"] == 25
    assert act["other"] >= 100  # heartbeats of the burst that fit the socket buffer, counted and ignored


def test_a_silent_autopilot_is_a_clear_error_naming_the_link():
    port = free_udp_port()
    config = with_overrides(
        load_run_config(),
        {"bridge.link": f"udpout:127.0.0.1:{port}", "bridge.startup_timeout_s": 0.5},
    )
    bridge, closers = build_plant(config)
    try:
        with pytest.raises(PeerError, match=rf"autopilot silent on HIL link udpout:127.0.0.1:{port}.*first answer"):
            bridge.run_lockstep(config.duration_ns)
    finally:
        close_all(closers)


def test_an_autopilot_that_stops_answering_mid_run_is_named_with_the_tick():
    def answer(msg, mav):
        return [hil.servo_output_raw(msg.time_usec, [1500] * 6)] if msg.time_usec < 400_000 else []

    config, bridge, closers, peer = plant_and_peer(answer, 2.0, **{"bridge.peer_timeout_s": 1.0})
    try:
        with pytest.raises(PeerError, match=r"answer to HIL_SENSOR t=0\.400 s"):
            bridge.run_lockstep(config.duration_ns)
    finally:
        peer.stop()
        close_all(closers)
