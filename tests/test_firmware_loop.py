"""Firmware in the loop: the ESC bank on a python-can virtual bus with `backend: firmware`
(the compiled C node) and with `backend: python`, driven by the same gateway commands,
faults and bus garbage, must put the same frames on the bus and give the same duties."""

from __future__ import annotations

import functools
import itertools
import json
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from cuv_hil.config import load, with_overrides
from cuv_hil.esc.bus import drain, message_of, open_bus
from cuv_hil.esc.dronecan import message_can_id
from cuv_hil.esc.emulator import EscBank, EscFault
from cuv_hil.esc.firmware import FirmwareEscNode
from cuv_hil.esc.gateway import EscGateway
from cuv_hil.esc.params import BusParams, EscParams
from cuv_hil.plant.params import ThrusterFit
from cuv_hil.plant.thrusters import duty_to_thrust_n
from firmware_support import build_library

ROOT = Path(__file__).parent.parent
FIT = ThrusterFit(slope_n_per_pct=0.446, offset_n=2.05, max_duty_pct=100.0)  # paper §2.8 (PAPER_NOTES)
THRUST = functools.partial(duty_to_thrust_n, fit=FIT)
TICK_NS = 10_000_000  # 100 Hz actuator rate
_channels = itertools.count()


@pytest.fixture(scope="module", autouse=True)
def _firmware_built() -> None:
    build_library()


class Rig:
    """A bank, its gateway, a rogue node and a recorder of everything on one virtual bus."""

    def __init__(self, backend: str) -> None:
        params = load(ROOT / "configs" / "esc" / "default.yaml", EscParams)
        bus_params = BusParams(interface="virtual", channel=f"test-firmware-loop-{backend}-{next(_channels)}")
        self.buses = [open_bus(bus_params) for _ in range(4)]
        esc_bus, gw_bus, self.rogue, self.recorder = self.buses
        self.bank = EscBank(params.bank, esc_bus, THRUST, backend)
        self.gateway = EscGateway(params.gateway, gw_bus)

    def tick(self, t_ns: int, pwm: list[float] | None, garbage: list[tuple[int, bytes]]) -> tuple:
        for can_id, data in garbage:
            self.rogue.send(message_of(can_id, data))
        if pwm is not None:
            self.gateway.send_pwm(pwm, t_ns)
        self.bank.poll(t_ns)
        self.gateway.poll(t_ns)
        seen = [(m.arbitration_id, bytes(m.data)) for m in drain(self.recorder)]
        return seen, self.bank.duty_raw, self.bank.thrust_n

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()


def _garbage(rng: np.random.Generator) -> list[tuple[int, bytes]]:
    if rng.random() > 0.3:
        return []
    source = int(rng.integers(1, 128))  # sometimes an ESC's own ID, sometimes the gateway's
    return [(message_can_id(16, int(rng.choice([1030, 1034, 341, 999])), source), rng.bytes(int(rng.integers(1, 9))))]


def test_the_firmware_bank_puts_the_same_frames_on_the_bus_as_the_python_bank() -> None:
    # GIVEN two banks, one per backend, each with its gateway on its own virtual bus
    rigs = {backend: Rig(backend) for backend in ("python", "firmware")}
    assert all(isinstance(n, FirmwareEscNode) for n in rigs["firmware"].bank.nodes)
    rng = np.random.default_rng(11)
    garbage = [_garbage(rng) for _ in range(500)]
    sweep = [[1500 + 400 * np.sin(0.02 * k + ch) for ch in range(6)] for k in range(500)]
    try:
        traces = {}
        for backend, rig in rigs.items():
            trace = []
            for k in range(500):  # 5 s at 100 Hz
                t_ns = k * TICK_NS
                if k == 150:
                    rig.bank.inject_fault(2, EscFault(stuck_duty_raw=1000))
                    rig.bank.inject_fault(4, EscFault(dead=True))
                if k == 300:
                    rig.bank.clear_fault(4)
                pwm = None if 200 <= k < 280 else sweep[k]  # 0.8 s without commands: every ESC times out
                trace.append(rig.tick(t_ns, pwm, garbage[k]))
            traces[backend] = trace
        # WHEN both have flown the same 5 s THEN every tick saw the same frames, duties and thrusts
        for k, (want, got) in enumerate(zip(traces["python"], traces["firmware"])):
            assert got == want, f"tick {k}"
        # AND the gateways heard the same, the nodes counted the same
        py, fw = rigs["python"], rigs["firmware"]
        assert fw.gateway.statuses == py.gateway.statuses and fw.gateway.counters == py.gateway.counters
        assert [n.counters for n in fw.bank.nodes] == [n.counters for n in py.bank.nodes]
        # AND the flight did what it was meant to: ramps, timeouts, re-arming, statuses
        counters = py.bank.nodes[0].counters
        assert counters["timeouts"] == 1 and counters["commands"] > 400 and counters["unknown_type"] > 0
        assert py.gateway.counters["statuses"] > 200
        assert len({duty[0] for _, duty, _ in traces["python"]}) > 100
    finally:
        for rig in rigs.values():
            rig.close()


def test_backend_firmware_from_config_runs_the_c_node() -> None:
    # GIVEN the default ESC config with `backend: firmware` WHEN a bank is built THEN its nodes are the C firmware
    params = with_overrides(load(ROOT / "configs" / "esc" / "default.yaml", EscParams), {"backend": "firmware"})
    bus = can.Bus(interface="virtual", channel=f"test-firmware-config-{next(_channels)}")
    try:
        bank = EscBank(params.bank, bus, THRUST, backend=params.backend)
        bank.poll(0)
        assert [type(n) for n in bank.nodes] == [FirmwareEscNode] * 6
        assert all(n.counters["commands"] == 0 for n in bank.nodes)
    finally:
        bus.shutdown()


def _run_json(*args: str) -> dict:
    done = subprocess.run([sys.executable, "-m", "cuv_hil", "run", "--json", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_a_closed_loop_flight_is_bit_identical_with_either_backend() -> None:
    # GIVEN the whole loop (plant, ESC bank on its CAN bus, autopilot), lockstep, one seed
    args = ("--lockstep", "--single-process", "--duration", "3", "--seed", "5", "--no-log")
    # WHEN it flies once with the Python ESC nodes and once with the C firmware nodes
    python = _run_json(*args, "--set", "esc.backend=python")
    firmware = _run_json(*args, "--set", "esc.backend=firmware")
    # THEN the vehicle's whole truth trajectory (thrusts included) is bit-identical
    assert python["ok"] and firmware["ok"]
    assert firmware["plant"]["truth_sha256"] == python["plant"]["truth_sha256"]
    # AND the gateway heard the same from the ESCs, which did report and did drive the vehicle
    assert firmware["plant"]["gateway"] == python["plant"]["gateway"]
    assert python["plant"]["gateway"]["statuses"] == 6 * 30 and python["plant"]["final"]["depth_m"] != 0.0
