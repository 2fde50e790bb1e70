"""The plant side's log producers: CAN taps, sample packers, ESC statuses and command, the duty
tuple the bank keeps for the log, the launcher's clock -- each cheaper path against the plain one."""

from __future__ import annotations

import base64
import functools
import itertools
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import pytest

from cuv_hil.clock import SimClock
from cuv_hil.config import load
from cuv_hil.esc.bus import open_bus
from cuv_hil.esc.emulator import EscBank, duty_pct_of
from cuv_hil.esc.gateway import EscGateway
from cuv_hil.esc.params import BusParams, EscParams
from cuv_hil.geo import GeoOrigin
from cuv_hil.launch import FollowClock
from cuv_hil.log import Recorder, open_log
from cuv_hil.log.link_tap import CanTap
from cuv_hil.log.packed import Layout, flat_values, layout_of
from cuv_hil.plant import telemetry
from cuv_hil.plant.params import ThrusterFit
from cuv_hil.plant.samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from cuv_hil.plant.state import Truth
from cuv_hil.plant.thrusters import duty_to_thrust_n

pytestmark = pytest.mark.timeout(60)

ROOT = Path(__file__).parent.parent
FIT = ThrusterFit(slope_n_per_pct=0.446, offset_n=2.05, max_duty_pct=100.0)
TICK_NS = 4_000_000
_channels = itertools.count()
ORIGIN = GeoOrigin(-43.52, 172.58)


def _can_frames(path: Path) -> list[tuple[int, str, dict, bytes]]:
    return [(m.t_ns, m.data["direction"], m.data["ids"], base64.b64decode(m.data["data"]))
            for m in open_log(path).messages("/p/can")]


def test_a_transfer_logged_at_once_gives_the_frames_logged_one_by_one(tmp_path):
    # GIVEN the same CAN traffic (two transfers out, one poll in, a stranger's identifiers) fed
    # frame by frame to one recorder and transfer by transfer to another
    strangers = [(0x80000000 | (0x100000 + k), bytes([k % 256])) for k in range(300)]  # more ids than are cached
    ticks = [
        ([(0x80000000 | 0x1401, b"\x01\x02\xc0"), (0x80000000 | 0x1401, b"\x03\x40")], [(0x80000000 | 0x0A7A, b"\x09\xe0")]),
        ([(0x80000000 | 0x1401, b"\x05\x06\xc1")], strangers),
        ([], [(0x123, b"")]),  # a standard-frame identifier, no data
    ]
    logs = {}
    for how in ("one by one", "at once"):
        clock = SimClock()
        with Recorder(tmp_path / f"{how}.mcap", metadata={}, clock=clock) as rec:
            tap = CanTap(rec, "/p/can", "esc", clock.now_ns)
            for i, (out, into) in enumerate(ticks):
                clock.set(i * TICK_NS)
                if how == "one by one":
                    for can_id, data in out:
                        tap.sent(can_id, data)
                    for can_id, data in into:
                        tap.received(can_id, data)
                else:
                    tap.sent_frames(out)
                    tap.received_frames(into)
        logs[how] = _can_frames(tmp_path / f"{how}.mcap")
    # THEN both logs hold the same LinkBytes messages, one per frame, in order
    assert logs["at once"] == logs["one by one"]
    assert len(logs["at once"]) == 2 + 1 + 1 + 300 + 1
    assert logs["at once"][0] == (0, "tx", {"can_id": 0x1401, "extended": 1}, b"\x01\x02\xc0")
    assert logs["at once"][-1] == (2 * TICK_NS, "rx", {"can_id": 0x123, "extended": 0}, b"")


@dataclass(frozen=True, slots=True)
class _Nested:  # a sample shape no sensor has yet: a matrix and a string (the generic packer)
    t_ns: int
    label: str
    matrix: tuple[tuple[float, float], tuple[float, float]]


_SAMPLES = [
    ImuSample(0, (0.1, -0.2, -9.81), (0.01, 0.02, -0.03)),
    MagSample(0, (0.2, -0.05, 0.45)),
    PressureSample(0, 1013.25 + 0.5, 14.5),
    DvlSample(0, (0.5, 0.0, -0.01)),
    GpsSample(0, -43.52, 172.58, 0.0, (0.1, 0.2, 0.0), 2.5, 9),
    _Nested(0, "ned", ((1.0, 2.0), (3.0, 4.0))),
]


@pytest.mark.parametrize("sample", _SAMPLES, ids=lambda s: type(s).__name__)
def test_each_sample_packer_packs_what_the_layout_of_its_fields_packs(sample):
    names = tuple(k for k in asdict(sample) if k != "t_ns")
    message = {k: getattr(sample, k) for k in names}
    layout = Layout(layout_of(message))
    expected = layout.struct.pack(*flat_values(message))
    assert telemetry._sample_packer(layout, names)(sample) == expected
    assert telemetry._record_maker(7, layout, names)(sample) == (7, sample.t_ns, expected, 0)
    generated = telemetry._packed_arguments(layout, names) is not None
    assert generated == (not isinstance(sample, _Nested))


def _truth(t_ns: int) -> Truth:
    k = t_ns / 1e9
    return Truth(t_ns, (k, 2 * k, 0.5, 0.01, -0.02, 0.3 + k), (0.4, 0.0, 0.01, 0.0, 0.0, 0.02),
                 (0.0,) * 6, (1.0, -1.0, 0.5, 0.5, 0.0, 0.0), (0.05, 0.0, 0.0))


@pytest.mark.parametrize("statuses_by", ["statuses()", "tick(readings)"])
def test_the_plant_telemetry_logs_every_sample_status_and_command_with_its_values(tmp_path, statuses_by):
    # GIVEN a plant telemetry on a real recorder, fed 30 ticks: samples of every sensor, the ESC
    # readings the gateway replaces in place (one fresh status every 4 ticks), commands that change;
    # the statuses handed over on their own or with the tick (the bridge's way)
    params = load(ROOT / "configs" / "esc" / "default.yaml", EscParams)
    bus_params = BusParams(interface="virtual", channel=f"test-taps-{next(_channels)}")
    esc_bus, gw_bus = open_bus(bus_params), open_bus(bus_params)
    bank = EscBank(params.bank, esc_bus, functools.partial(duty_to_thrust_n, fit=FIT))
    gateway = EscGateway(params.gateway, gw_bus)
    clock = SimClock()
    fed = {"samples": [], "statuses": [], "commands": []}
    try:
        with Recorder(tmp_path / "f.mcap", metadata={}, clock=clock) as rec:
            tel = telemetry.PlantTelemetry(rec, ORIGIN, clock.now_ns)
            for i in range(30):
                t_ns = i * TICK_NS
                clock.set(t_ns)
                pwm = [1500 + 20 * (i // 10)] * 6  # a new command every 10 ticks
                gateway.send_pwm(pwm, t_ns)
                bank.poll(t_ns)
                gateway.poll(t_ns)
                samples = [ImuSample(t_ns, (0.1 * i, 0.0, -9.81), (0.0, 0.0, 0.001 * i))]
                if i % 5 == 0:
                    samples.append(PressureSample(t_ns, 1013.0 + i, 14.0))
                if i % 4 == 3:  # a status the gateway took, written in place in its list
                    old = gateway.statuses[i % 6]
                    if old is not None:
                        gateway.statuses[i % 6] = old._replace(t_ns=t_ns)
                if statuses_by == "statuses()":
                    tel.tick(_truth(t_ns), samples, bank.duty_pct)
                    tel.statuses(gateway.statuses)
                else:
                    tel.tick(_truth(t_ns), samples, bank.duty_pct, gateway.statuses)
                fed["samples"] += samples
                fed["statuses"] += [(j, r.t_ns) for j, r in enumerate(gateway.statuses) if r is not None]
                failsafe = i >= 25
                raw = None if i == 20 else tuple(int(v) for v in bank.duty_raw)
                tel.command(t_ns, raw, failsafe)
                fed["commands"].append((t_ns, raw, failsafe))
    finally:
        esc_bus.shutdown()
        gw_bus.shutdown()
    log = open_log(tmp_path / "f.mcap")
    # THEN every sample is on its topic with its fields' values
    imu = [m.data for m in log.messages("/plant/sensors/imu")]
    assert imu == [{"accel_mps2": list(s.accel_mps2), "gyro_rads": list(s.gyro_rads)} for s in fed["samples"] if isinstance(s, ImuSample)]
    pressure = [m.data for m in log.messages("/plant/sensors/pressure")]
    assert pressure == [{"abs_pressure_hpa": s.abs_pressure_hpa, "temperature_degc": s.temperature_degc}
                        for s in fed["samples"] if isinstance(s, PressureSample)]
    # AND each status once per fresh reading (a call with nothing new logs nothing)
    logged = sorted((int(m.topic.split("/")[2]), m.t_ns) for m in log.messages() if m.topic.startswith("/esc/"))
    assert logged == sorted(set(fed["statuses"]))
    # AND one command per tick with its values, the repeated ones included
    commands = [(m.t_ns, m.data) for m in log.messages("/plant/esc/command")]
    assert commands == [(t, {"raw": list(raw) if raw is not None else [0] * 6, "sent": raw is not None, "failsafe": fs})
                        for t, raw, fs in fed["commands"]]
    # AND the truth's duties are the bank's
    truth = [m.data for m in log.messages("/plant/truth")]
    assert len(truth) == 30 and truth[-1]["esc_duty_pct"] == [duty_pct_of(d) for d in bank.duty_raw]
    # AND a tick's statuses follow its other records in the file (same time: file order is log order)
    order = [m.topic for m in log.messages() if m.t_ns == 11 * TICK_NS]
    assert order[0] == "/plant/truth" and order[-2].startswith("/esc/") and order[-1] == "/plant/esc/command"


def test_the_banks_duty_tuple_follows_its_duties():
    params = load(ROOT / "configs" / "esc" / "default.yaml", EscParams)
    bus_params = BusParams(interface="virtual", channel=f"test-taps-{next(_channels)}")
    esc_bus, gw_bus = open_bus(bus_params), open_bus(bus_params)
    try:
        bank = EscBank(params.bank, esc_bus, functools.partial(duty_to_thrust_n, fit=FIT))
        gateway = EscGateway(params.gateway, gw_bus)
        seen = []
        for i in range(100):  # ramping up (0.25 s to full scale), then holding: the tuple is rebuilt only when a duty moved
            gateway.send_pwm([1900, 1100, 1500, 1700, 1300, 1600], i * TICK_NS)
            bank.poll(i * TICK_NS)
            duty = bank.duty_pct
            assert duty == tuple(duty_pct_of(d) for d in bank.duty_raw)
            seen.append(duty)
        assert seen[-1] is seen[-2]  # held: the same tuple
        assert seen[0] != seen[-1] and math.isclose(seen[-1][0], 100.0)
    finally:
        esc_bus.shutdown()
        gw_bus.shutdown()


def test_the_follow_clock_reads_its_source_also_through_a_method_bound_before():
    clock = FollowClock()
    bound = clock.now_ns  # what a recorder made before the loop existed would hold
    assert clock.now_ns() == 0 and bound() == 0

    class Loop:
        t_ns = 5

    loop = Loop()
    clock.source = lambda: loop.t_ns
    loop.t_ns = 12
    assert clock.now_ns() == 12 and bound() == 12
    clock.source = None
    assert clock.now_ns() == 0 and bound() == 0
