"""The ESC bank and the gateway closed on a python-can virtual bus: commands in, duties, thrust, statuses out."""

from __future__ import annotations

import ast
import functools
import itertools
import math
from pathlib import Path

import can
import pytest

from cuv_hil.config import ConfigError, from_mapping, load
from cuv_hil.errors import UserError
from cuv_hil.esc import messages as msg
from cuv_hil.esc.bus import message_of, open_bus
from cuv_hil.esc.dronecan import message_can_id, transfer_frames
from cuv_hil.esc.emulator import EscBank, EscFault
from cuv_hil.esc.gateway import EscGateway
from cuv_hil.esc.params import BusParams, EscParams
from cuv_hil.plant.params import ThrusterFit
from cuv_hil.plant.thrusters import duty_to_thrust_n

ROOT = Path(__file__).parent.parent
FIT = ThrusterFit(slope_n_per_pct=0.446, offset_n=2.05, max_duty_pct=100.0)  # paper §2.8 (PAPER_NOTES)
THRUST = functools.partial(duty_to_thrust_n, fit=FIT)
TICK_NS = 10_000_000  # 100 Hz actuator rate
_channels = itertools.count()


@pytest.fixture
def rig():
    params = load(ROOT / "configs" / "esc" / "default.yaml", EscParams)
    bus_params = BusParams(interface="virtual", channel=f"test-esc-{next(_channels)}")
    esc_bus, gw_bus = open_bus(bus_params), open_bus(bus_params)
    bank = EscBank(params.bank, esc_bus, THRUST)
    gateway = EscGateway(params.gateway, gw_bus)
    yield bus_params, bank, gateway
    esc_bus.shutdown()
    gw_bus.shutdown()


def _run(bank: EscBank, gateway: EscGateway, pwm, t0_ns: int, seconds: float) -> int:
    t = t0_ns
    for _ in range(round(seconds * 1e9 / TICK_NS)):
        if pwm is not None:
            gateway.send_pwm(pwm, t)
        bank.poll(t)
        gateway.poll(t)
        t += TICK_NS
    return t


def test_pwm_in_gives_duties_thrust_and_statuses_out(rig) -> None:
    # GIVEN six ESCs and the gateway on one virtual bus
    _, bank, gateway = rig
    pwm = [1900, 1100, 1500, 1700, 1300, 1600]
    # WHEN the gateway sends the same PWM at 100 Hz for 1 s
    _run(bank, gateway, pwm, 0, 1.0)
    # THEN the duties reached the commands (ramp 400 %/s: 0.25 s to full scale)
    expected_pct = [100.0, -100.0, 0.0, 50.0, -50.0, 25.0]
    assert bank.duty_pct == pytest.approx(expected_pct, abs=100 / 8191)
    # AND the thrusts are the thruster map's: 0.446·100 − 2.05 = 42.55 N
    assert bank.thrust_n[0] == pytest.approx(42.55, abs=1e-3) and bank.thrust_n[1] == pytest.approx(-42.55, abs=1e-3)
    assert bank.thrust_n[2] == 0.0 and bank.thrust_n[3] == pytest.approx(0.446 * 50 - 2.05, abs=0.01)
    # AND every ESC reported at 10 Hz: the latest Status has its index, duty and the motor model's rpm
    for index, reading in enumerate(gateway.statuses):
        assert reading is not None and reading.status.esc_index == index
        assert reading.source_node_id == bank.params.node_ids[index]
        assert reading.status.power_rating_pct == round(abs(expected_pct[index]))
    assert gateway.statuses[0].status.rpm == 3500 and gateway.statuses[1].status.rpm == -3500
    assert gateway.statuses[2].status.rpm == 0
    full = gateway.statuses[0].status
    assert full.current == pytest.approx(21.1, abs=0.05)  # full-thrust current + idle
    assert 12.0 < full.voltage < 14.8  # sagging under ~60 A total
    assert gateway.counters["statuses"] == 60 and gateway.counters["node_statuses"] == 6
    errors = {k: v for k, v in gateway.counters.items() if v and k not in ("transfers", "statuses", "node_statuses",
                                                                           "commands_sent")}
    assert errors == {}


def test_reversal_and_channel_map_from_config() -> None:
    # GIVEN channels mapped in reverse order and channel 0 reversed WHEN PWM is sent THEN the command follows the map
    params = from_mapping({"gateway": {"channel_to_esc": [5, 4, 3, 2, 1, 0],
                                       "reversed": [True, False, False, False, False, False]}}, EscParams)
    bus = can.Bus(interface="virtual", channel=f"test-esc-map-{next(_channels)}")
    gateway = EscGateway(params.gateway, bus)
    cmd = gateway.send_pwm([1900, 1500, 1500, 1500, 1500, 1300], 0)
    assert cmd == (-4096, 0, 0, 0, 0, -8191)  # channel 5 (1300 µs, −50 %) → ESC 0; channel 0 reversed → ESC 5
    bus.shutdown()


def test_timeout_stops_every_esc_within_half_a_second_plus_one_status_period(rig) -> None:
    # GIVEN ESCs at full duty WHEN the commands stop THEN duty 0 within 0.5 s and the next Status says so
    _, bank, gateway = rig
    t = _run(bank, gateway, [1900] * 6, 0, 0.5)
    last_command_ns = t - TICK_NS
    stopped_ns = None
    while t < last_command_ns + 1_000_000_000:
        bank.poll(t)
        gateway.poll(t)
        if stopped_ns is None and all(d == 0 for d in bank.duty_pct):
            stopped_ns = t
        if all(r.status.power_rating_pct == 0 and r.status.error_count == 1 for r in gateway.statuses):
            break
        t += TICK_NS
    assert stopped_ns is not None and stopped_ns - last_command_ns <= 500_000_000
    assert t - last_command_ns <= 500_000_000 + 100_000_000
    assert [n.health for n in gateway.node_statuses.values()] == [msg.HEALTH_WARNING] * 6


def test_faults_dead_stuck_and_thrust_scale(rig) -> None:
    _, bank, gateway = rig
    bank.inject_fault(0, EscFault(dead=True))
    bank.inject_fault(1, EscFault(stuck_duty_raw=4096))
    bank.inject_fault(3, EscFault(thrust_scale=0.5))
    _run(bank, gateway, [1900, 1100, 1900, 1900, 1500, 1500], 0, 1.0)
    assert bank.duty_pct[0] == 0.0 and bank.thrust_n[0] == 0.0
    assert gateway.statuses[0] is None and bank.params.node_ids[0] not in gateway.node_statuses  # silent
    assert bank.duty_raw[1] == 4096 and bank.nodes[1].duty_raw == -8191  # the node follows, the motor is stuck
    assert bank.thrust_n[1] == pytest.approx(THRUST(4096 * 100 / 8191))
    assert bank.thrust_n[3] == pytest.approx(bank.thrust_n[2] * 0.5)
    # WHEN the dead ESC comes back THEN it takes commands again
    bank.clear_fault(0)
    _run(bank, gateway, [1900] * 6, 1_000_000_000, 0.5)
    assert bank.duty_pct[0] == 100.0 and gateway.statuses[0] is not None


def test_bad_frames_on_the_bus_are_counted_and_the_escs_keep_working(rig) -> None:
    # GIVEN garbage from a third node on the bus WHEN commands keep coming THEN the ESCs follow them
    bus_params, bank, gateway = rig
    rogue = open_bus(bus_params)
    good = transfer_frames(msg.encode_raw_command([8191] * 6), msg.RAW_COMMAND.crc_seed, 0)
    can_id = message_can_id(16, 1030, 77)
    t = 0
    for k in range(100):
        rogue.send(message_of(can_id, good[0]))  # start without an end, again and again
        rogue.send(message_of(can_id, bytes(good[1][:-1]) + bytes([good[1][-1] ^ 0x20])))  # wrong toggle
        rogue.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\x01"))
        gateway.send_pwm([1700] * 6, t)
        bank.poll(t)
        gateway.poll(t)
        t += TICK_NS
    rogue.shutdown()
    assert bank.duty_pct == pytest.approx([50.0] * 6, abs=0.02)
    counters = bank.nodes[0].counters
    assert counters["bad_toggle"] == 100 and counters["not_extended"] == 100 and counters["commands"] == 100


def test_unknown_backend_is_a_user_error() -> None:
    with can.Bus(interface="virtual", channel="unused-backend") as bus, pytest.raises(UserError, match="backend 'verilog' unknown"):
        EscBank(EscParams().bank, bus, THRUST, backend="verilog")


def test_non_finite_or_out_of_range_actuator_values(rig) -> None:
    _, _, gateway = rig
    assert gateway.send_normalized([math.nan, 0, 0, 0, 0, 0], 0) is None
    assert gateway.send_pwm([1500, math.inf, 1500, 1500, 1500, 1500], 0) is None
    assert gateway.send_normalized([2.0, -3.0, 0.5, 0, 0, 0], 0) == (8191, -8191, 4096, 0, 0, 0)
    assert gateway.send_pwm([2500, 900, 0, 1500, 1500, 1500], 0) == (8191, -8191, 0, 0, 0, 0)
    counters = gateway.counters
    assert (counters["rejected_non_finite"], counters["clamped"], counters["pwm_off"], counters["commands_sent"]) == (2, 4, 1, 2)
    with pytest.raises(ValueError, match="6 actuator channels"):
        gateway.send_pwm([1500] * 8, 0)


def test_config_errors_are_one_line() -> None:
    with pytest.raises(ConfigError, match="node_ids"):
        from_mapping({"bank": {"node_ids": [1, 2, 3]}}, EscParams)
    with pytest.raises(ConfigError, match="also an ESC"):
        from_mapping({"gateway": {"node_id": 21}}, EscParams)
    with pytest.raises(ConfigError, match="channel_to_esc"):
        from_mapping({"gateway": {"channel_to_esc": [0, 0, 1, 2, 3, 4]}}, EscParams)


def test_esc_package_imports_nothing_of_the_plant() -> None:
    for path in (ROOT / "cuv_hil" / "esc").glob("*.py"):
        tree = ast.parse(path.read_text())
        names = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        names += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not [n for n in names if n.startswith("cuv_hil.plant")], path


def test_winding_temperature_reported_in_status_follows_the_thermal_lag(rig) -> None:
    # GIVEN one ESC at full duty for one thermal time constant (60 s, commands at 10 Hz)
    _, bank, gateway = rig
    motor = bank.params.motor
    t = 0
    for _ in range(601):
        gateway.send_pwm([1900, 1500, 1500, 1500, 1500, 1500], t)
        bank.poll(t)
        gateway.poll(t)
        t += 100_000_000
    # THEN its Status temperature is 63 % of the way to ambient + R_th·I²·R_w; the idle ESCs stay cool
    current = gateway.statuses[0].status.current
    steady = motor.ambient_temperature_k + motor.thermal_resistance_k_per_w * current**2 * motor.winding_resistance_ohm
    expected = steady - (steady - motor.ambient_temperature_k) * math.exp(-59.8 / motor.thermal_time_constant_s)
    assert gateway.statuses[0].status.temperature == pytest.approx(expected, abs=0.3)  # float16: 0.25 K steps near 300 K
    assert gateway.statuses[1].status.temperature == pytest.approx(motor.ambient_temperature_k, abs=0.2)
