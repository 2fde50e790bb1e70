"""cuv-hil replay: a logged flight's HIL input through a fresh autopilot, compared with the log."""

from __future__ import annotations

import json
import shutil
import socket

import pytest

from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.cli import main
from cuv_hil.config import with_overrides
from cuv_hil.errors import ConfigError, UserError
from cuv_hil.launch import free_udp_port, run_single_process
from cuv_hil.log import open_log
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.connection import Link
from cuv_hil.mission.replay import Flight, replay, replay_config
from cuv_hil.mavlink.codec import FrameCodec
from cuv_hil.mission.replay_link import ReplayLink
from cuv_hil.system import load_run_config

pytestmark = pytest.mark.timeout(120)
HEADING_SIGMA = "autopilot.navigation.ekf.channels.heading.sigma"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    log = tmp_path_factory.mktemp("replay") / "flight.mcap"
    config = with_overrides(load_run_config(), {"duration_s": 2.0})
    result = run_single_process(config, should_stop=lambda: False, log_path=str(log))
    assert result["ok"]
    return log


def test_same_code_and_parameters_give_identical_outputs(flight):
    # WHEN the flight is replayed with its own config
    result = replay(str(flight))
    # THEN every answer is byte-identical, and so is every estimate
    assert result["identical"] and result["outputs"]["identical"] and result["estimate"]["identical"]
    assert result["outputs"]["logged"] == result["outputs"]["replayed"] == result["datagrams"] > 400
    assert result["effort_n2s"]["logged"] == result["effort_n2s"]["replayed"]
    assert result["damaged"] is None


def test_a_changed_ekf_noise_changes_the_estimate_and_the_comparison_says_so(flight, tmp_path):
    # GIVEN a much larger heading noise than the logged config's
    sigma = load_run_config().autopilot.navigation.ekf.channels.heading.sigma
    out = tmp_path / "replayed.mcap"
    # WHEN replayed with it
    result = replay(str(flight), overrides={HEADING_SIGMA: sigma * 20}, out=str(out))
    # THEN the estimate differs, its error against the logged truth is reported for both
    assert not result["identical"] and not result["estimate"]["identical"]
    logged, replayed = result["estimate"]["logged"], result["estimate"]["replayed"]
    assert logged["samples"] == replayed["samples"] > 400
    assert logged["heading_rms_deg"] != replayed["heading_rms_deg"]
    # AND the new log holds the replayed autopilot's estimates, one per step
    counts = {t.topic: t.count for t in open_log(out).summary().topics}
    assert counts["/autopilot/estimate"] == replayed["samples"]


def test_cli_replay_json_and_bad_param(flight, tmp_path, capsys):
    assert main(["replay", str(flight), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["identical"] is True
    assert main(["replay", str(flight), "--param", "autopilot.no_such=1", "--out", str(tmp_path / "x.mcap")]) == 2
    assert "no_such" in capsys.readouterr().err
    assert main(["replay", str(flight), "--param", "novalue"]) == 2
    assert main(["replay", str(flight), "--speed", "0"]) == 2


def test_truncated_log_replays_what_is_readable_and_says_so(flight, tmp_path):
    # GIVEN the log cut in the middle (a killed run)
    cut = tmp_path / "cut.mcap"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    # WHEN replayed
    result = replay(str(cut))
    # THEN the readable part replays identically and the damage is named
    assert result["damaged"] and "damaged at byte" in result["damaged"]
    assert 0 < result["datagrams"] < replay(str(flight))["datagrams"]
    assert result["outputs"]["identical"] and result["estimate"]["identical"]


def test_garbage_and_foreign_files_are_one_line_errors(tmp_path, capsys):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    with pytest.raises(UserError):
        replay(str(garbage))
    assert main(["replay", str(garbage)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "error" in err
    # a valid log without the autopilot's HIL bytes
    from cuv_hil.clock import SimClock
    from cuv_hil.log import Recorder

    other = tmp_path / "other.mcap"
    with Recorder(other, metadata={"segment": "x"}, clock=SimClock()) as rec:
        rec.write("/plant/truth", 0, {"eta": [0.0] * 6})
    with pytest.raises(UserError, match="nothing to replay"):
        replay(str(other))


def test_missing_file(tmp_path):
    with pytest.raises(UserError):
        replay(str(tmp_path / "missing.mcap"))
    shutil.rmtree(tmp_path, ignore_errors=True)


# --------------------------------------------------------------------------- the replay's link


def _frames(mav, *msgs) -> bytes:
    """The messages' frames back to back, each with the next sequence number of ``mav``."""
    out = b""
    for m in msgs:
        out += bytes(m.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
    return out


def _datagrams() -> list[bytes]:
    """What a plant (1, 51) and others may put on the HIL link: a tick, garbage, a cut frame, a stranger, a HEARTBEAT."""
    plant = mavlink2.MAVLink(None, 1, 51)
    stranger = mavlink2.MAVLink(None, 7, 9)

    tick = _frames(plant, hil.vision_speed_estimate(4000, (0.5, 0.0, 0.0), 0.01),
                  hil.hil_sensor(4000, accel_mps2=(0.1, 0.0, -9.81), gyro_rads=(0.0, 0.0, 0.02), mag_gauss=(0.2, 0.0, 0.4)))
    sensor = _frames(plant, hil.hil_sensor(8000, accel_mps2=(0.1, 0.0, -9.81)))
    return [
        tick,
        b"\x00garbage" * 3,
        sensor[:-5],  # cut short
        _frames(stranger, hil.hil_sensor(8000, accel_mps2=(0.0, 0.0, -9.81))),
        _frames(plant, mavlink2.MAVLink_heartbeat_message(12, 0, 0, 0, 4, 3)),  # not a hot message: pymavlink's path
        sensor[:7] + bytes([sensor[7] ^ 0xFF]) + sensor[8:],  # a bad CRC
        sensor,
    ]


def _fields(msg) -> tuple:
    return msg.get_type(), msg.get_srcSystem(), tuple(getattr(msg, n) for n in msg.get_fieldnames())


def test_replay_link_parses_and_packs_exactly_as_the_udp_link():
    # GIVEN the autopilot's real UDP link and a replay link with the same identities
    port = free_udp_port()
    udp = Link(f"udpin:127.0.0.1:{port}", name="ap", source_system=1, source_component=1, peer=(1, 51))
    replay_link = ReplayLink(name="ap", source_system=1, source_component=1, peer=(1, 51))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sender.connect(("127.0.0.1", port))
        # WHEN the same datagrams arrive at both, one by one
        for data in _datagrams():
            sender.send(data)
            assert udp.wait(2.0)
            got = udp.receive()
            # THEN both hand over the same messages and count the same garbage, strangers and cut frames
            assert [_fields(m) for m in replay_link.feed(data)] == [_fields(m) for m in got]
            assert replay_link.counters == udp.counters
        assert udp.counters.bad >= 3 and udp.counters.unexpected_source == 1
        # AND what the autopilot sends is packed to the same bytes (same sequence numbers)
        answers = [hil.servo_output_raw(4000, [1500 + k] * 6) for k in range(3)]
        for msg in answers:
            udp.send(msg)
            replay_link.send(msg)
        wire = []
        for _ in answers:
            sender.settimeout(2.0)
            wire.append(sender.recv(65536))
        assert replay_link.sent == wire and replay_link.counters.sent == udp.counters.sent == 3
        # AND an answer whose payload its encoder packed goes out as the same bytes on both
        for msg in answers:
            payload = FrameCodec(hil.mavlink2.MAVLink(None, 1, 1)).pack(msg)[10:-2]
            udp.send_packed(msg.id, payload, lambda msg=msg: msg)
            replay_link.send_packed(msg.id, payload, lambda msg=msg: msg)
        for _ in answers:
            wire.append(sender.recv(65536))
        assert replay_link.sent == wire and replay_link.counters.sent == udp.counters.sent == 6
        assert [f[4] for f in wire] == [0, 1, 2, 3, 4, 5] and wire[3][5:-2] == wire[0][5:-2]
    finally:
        sender.close()
        udp.close()


def test_a_log_older_than_a_parameter_replays_with_todays_default_and_says_so():
    # GIVEN a logged config that predates a parameter (here: the control section's newest)
    config = load_run_config().model_dump(mode="json")
    old = json.loads(json.dumps(config))
    newest = list(old["autopilot"]["navigation"]["control"])[-1]
    del old["autopilot"]["navigation"]["control"][newest]
    flight = Flight(config=old)
    # WHEN its replay config is built THEN that parameter is today's default, and named
    assert replay_config(flight).model_dump(mode="json") == config
    assert flight.defaults_filled == [f"autopilot.navigation.control.{newest}"]
    # AND a log older than the flight log's own settings (log:) is filled with them, unnamed:
    # they cannot change what the replay computes
    del old["log"]
    flight = Flight(config=old)
    assert replay_config(flight).model_dump(mode="json") == config
    assert flight.defaults_filled == [f"autopilot.navigation.control.{newest}"]
    # AND a logged config that is wrong (not merely older) is still an error
    old["autopilot"]["navigation"]["control"]["surge"] = "fast"
    with pytest.raises(ConfigError):
        replay_config(Flight(config=old))


def test_what_replay_reads_is_what_a_finished_log_keeps_in_chunks_of_its_own(flight):
    from cuv_hil.log.merge import OWN_CHUNK_TOPICS
    from cuv_hil.mission.replay import REPLAY_TOPICS, read_flight

    assert set(REPLAY_TOPICS) <= OWN_CHUNK_TOPICS
    # and the replay's view of the log is the same whether its chunks are checked at open or when read
    eager, lazy = read_flight(open_log(flight)), read_flight(open_log(flight, check_chunks=False))
    assert (lazy.rx, lazy.tx, lazy.estimates, lazy.thrusts, lazy.truth) == (eager.rx, eager.tx, eager.estimates, eager.thrusts, eager.truth)
    assert len(lazy.rx) > 400 and lazy.config == eager.config


# --------------------------------------------------------------------------- the reader child


def _without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in ("wall_time_s", "speed_x")}


def test_the_log_read_by_a_child_while_replaying_gives_what_reading_it_first_gives(flight, tmp_path):
    # GIVEN the flight whole and cut in the middle
    cut = tmp_path / "cut.mcap"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    for path in (flight, cut):
        # WHEN replayed with the log decoded by a child while the loop runs, and read first in-process
        steps: dict[str, list] = {}
        parallel = replay(str(path), progress=lambda step, done, total: steps.setdefault(step, []).append((done, total)))
        # THEN the verdict and every figure are the same
        assert _without_timing(parallel) == _without_timing(replay(str(path), parallel=False))
        # AND the three bars ran, to their ends (the index pass of a cut file stops at the cut)
        assert set(steps) == {"reading", "decoding", "replaying"}
        ended = ("decoding", "replaying") if path == cut else tuple(steps)
        assert all(steps[step][-1][0] == steps[step][-1][1] > 0 for step in ended)


def _children(monkeypatch) -> list[int]:
    import cuv_hil.mission.replay as replay_module
    from cuv_hil.mission.replay_read import ReaderChild

    pids: list[int] = []

    class Recorded(ReaderChild):
        def __init__(self, path) -> None:
            super().__init__(path)
            pids.append(self.pid)

    monkeypatch.setattr(replay_module, "ReaderChild", Recorded)
    return pids


def _gone(pid: int) -> bool:
    import os

    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return True  # reaped
    return False


def test_no_reader_child_outlives_the_replay_whatever_ends_it(flight, tmp_path, monkeypatch):
    pids = _children(monkeypatch)
    # a replay that ends well, one that a config error ends after the fork, one whose file is not a log
    assert replay(str(flight))["identical"]
    with pytest.raises(ConfigError):
        replay(str(flight), overrides={"autopilot.no_such": 1})
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    with pytest.raises(UserError):
        replay(str(garbage))
    assert len(pids) == 3 and all(_gone(pid) for pid in pids)


def test_a_consumer_that_stops_early_ends_the_child(flight):
    from cuv_hil.mission.replay_read import ReaderChild

    with ReaderChild(flight) as child:
        child.index()
        times, datas = next(child.batches())
        pid = child.pid
    assert len(times) == len(datas) > 0 and child.pid is None and _gone(pid)


def test_a_message_without_the_fields_replay_reads_is_a_one_line_error_both_ways(tmp_path, capsys):
    from cuv_hil.clock import SimClock
    from cuv_hil.log import Recorder
    from cuv_hil.log.errors import DamagedLogError

    from cuv_hil.log.recorder import run_metadata

    # GIVEN a log (of a run, with its config) whose HIL topic holds a message that is JSON but not the link's bytes
    bad = tmp_path / "bad.mcap"
    meta = run_metadata(config=load_run_config(), seed=1, argv=(), segment="single-process")
    with Recorder(bad, metadata=meta, clock=SimClock()) as rec:
        rec.write_raw("/autopilot/link/hil", 0, b"\xfd\x00", protocol="mavlink", link="hil", direction="rx")
        rec.write("/autopilot/link/hil", 4_000_000, {"direction": "rx"})
    # WHEN replayed THEN the message is named, read in a child or first
    for parallel in (True, False):
        with pytest.raises(DamagedLogError, match="lacks a field"):
            replay(str(bad), parallel=parallel)
    assert main(["replay", str(bad)]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_the_comparison_on_arrays_gives_the_per_sample_figures_bit_for_bit():
    import numpy as np

    from cuv_hil.mission.replay import Replayed, _compare_tracks
    from cuv_hil.mission.replay_read import Track

    rng = np.random.default_rng(3)
    n = 5000
    t = np.cumsum(rng.integers(1, 9, n)) * 4_000_000

    def track(times, width, scale):
        return Track.of(times.tolist(), [tuple(r) for r in (rng.normal(size=(len(times), width)) * scale).tolist()])

    # headings far past half a turn, the replay missing and adding steps, thrusts of large spread
    flight = Flight(estimates=track(t, 3, 4.0), thrusts=track(t, 6, 30.0), truth=track(t[::2], 3, 4.0))
    replayed = Replayed(track(t[5:], 3, 4.0), track(np.concatenate([t[3:], t[-1:] + 7]), 6, 30.0))
    arrays = _compare_tracks(flight, replayed)

    def as_lists(tr):  # not regular: the per-sample (dict) path
        return Track(*tr.lists())

    dicts = _compare_tracks(
        Flight(estimates=as_lists(flight.estimates), thrusts=as_lists(flight.thrusts), truth=as_lists(flight.truth)),
        Replayed(as_lists(replayed.estimates), as_lists(replayed.thrusts)))
    assert arrays == dicts and arrays[2]["samples"] > 1000
    # AND the same tracks with a repeated time take the per-sample path (a dict keeps the last row)
    twice = Track.of([0, 0, 4], [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0)])
    assert not twice.regular() and twice.as_dict()[0] == (4.0, 5.0, 6.0)


def test_a_packed_answer_is_the_frame_count_and_tap_call_of_its_message():
    # GIVEN two replay links with taps, one sent messages, one their packed payloads
    class Tap:
        def __init__(self):
            self.calls = []

        def sent(self, data, msgs):
            self.calls.append((data, [_fields(m) for m in msgs]))

        def received(self, data, msgs):
            pass

    plain, packed = (ReplayLink(name="ap", source_system=1, source_component=1, peer=(1, 51)) for _ in range(2))
    plain.tap, packed.tap = Tap(), Tap()
    made = []
    for k in range(300):
        msg = hil.servo_output_raw(4000 + k, [1100 + 3 * k] * 6)
        payload = FrameCodec(hil.mavlink2.MAVLink(None, 1, 1)).pack(msg)[10:-2]
        plain.send(msg)
        packed.send_packed(msg.id, payload, lambda msg=msg: made.append(msg) or msg)
    # THEN the same bytes (sequence wrapping), counts and tap calls; the message made only for the tap
    assert packed.sent == plain.sent and packed.counters == plain.counters and packed.tap.calls == plain.tap.calls
    assert len(made) == 300
    # AND without a tap no message is made; with signing the message goes through pymavlink's pack
    packed.tap = None
    packed.send_packed(msg.id, payload, lambda: made.append(msg) or msg)
    assert len(made) == 300 and packed.sent[-1][10:-2] == payload
    packed.mav.signing.sign_outgoing = True
    packed.mav.signing.secret_key = bytes(32)
    packed.send_packed(msg.id, payload, lambda: made.append(msg) or msg)
    assert len(made) == 301 and packed.sent[-1][2] & 1  # signed (incompat flag)


def test_a_packed_answer_is_not_made_for_a_tap_that_only_counts_it():
    # GIVEN a replay link whose tap counts the messages of each write, as the flight recorder's does
    class CountingTap:
        def __init__(self):
            self.counts = []

        def sent(self, data, msgs):
            self.counts.append(len(msgs))

        def received(self, data, msgs):
            pass

    link = ReplayLink(name="ap", source_system=1, source_component=1, peer=(1, 51))
    link.tap = CountingTap()
    made = []
    msg = hil.servo_output_raw(4000, [1500] * 6)
    payload = FrameCodec(hil.mavlink2.MAVLink(None, 1, 1)).pack(msg)[10:-2]
    # WHEN answers are sent packed
    for _ in range(5):
        link.send_packed(msg.id, payload, lambda: made.append(msg) or msg)
    # THEN each write counts one message and none was made
    assert link.tap.counts == [1] * 5 and link.counters.sent == 5 and made == []


def test_a_message_the_process_ignores_is_counted_but_not_made_unless_a_tap_logs():
    # GIVEN ticks with the plant's truth (and a stranger's), on links told the truth goes unread, and on one not told
    plant, stranger = mavlink2.MAVLink(None, 1, 51), mavlink2.MAVLink(None, 7, 9)

    truth = hil.hil_state_quaternion(4000, euler_rad=(0.0, 0.0, 0.3), rates_rads=(0.0, 0.0, 0.0), lat_deg=-43.6, lon_deg=172.7,
                                     alt_m=0.0, vel_ned_mps=(0.0, 0.0, 0.0), accel_body_mps2=(0.0, 0.0, -9.81))
    sensor = hil.hil_sensor(4000, accel_mps2=(0.1, 0.0, -9.81))
    datagrams = [_frames(plant, truth, sensor), _frames(stranger, truth), _frames(plant, truth),
                 _frames(plant, truth, sensor)[:-3], _frames(plant, sensor)] * 3
    port = free_udp_port()
    udp = Link(f"udpin:127.0.0.1:{port}", name="ap", source_system=1, source_component=1, peer=(1, 51))
    told, plain = (ReplayLink(name="ap", source_system=1, source_component=1, peer=(1, 51)) for _ in range(2))
    told.set_unread((hil.ID_HIL_STATE_QUATERNION,))
    udp.set_unread((hil.ID_HIL_STATE_QUATERNION,))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sender.connect(("127.0.0.1", port))
        skipped = 0
        for k, data in enumerate(datagrams):
            # WHEN the same datagram reaches each (a tap on the told replay link for the last third)
            if k == 10:
                told.tap = plain.tap = _NullTap()
            sender.send(data)
            assert udp.wait(2.0)
            got_udp, got_told, got_plain = udp.receive(), told.feed(data), plain.feed(data)
            # THEN the same counts; the truth handed on only while a tap logs (the sensor always)
            assert told.counters == plain.counters == udp.counters
            every = [_fields(m) for m in got_plain]
            unread = [f for f in every if f[0] != "HIL_STATE_QUATERNION"]
            told_fields = [_fields(m) for m in got_told]
            assert [f for f in told_fields if f[0] != "HIL_STATE_QUATERNION"] == unread
            if told.tap is None:  # (a datagram the fast codec refuses goes to pymavlink whole: its truth is handed on)
                assert [_fields(m) for m in got_udp] == told_fields
                skipped += len(every) - len(told_fields)
            else:
                assert told_fields == every
        assert skipped == 4 and plain.counters.unexpected_source == 3 and plain.counters.bad == 3
    finally:
        sender.close()
        udp.close()


class _NullTap:
    def sent(self, data, msgs) -> None:
        pass

    def received(self, data, msgs) -> None:
        self.last = (data, list(msgs))


def test_a_lone_sensor_datagram_goes_to_the_process_as_its_wire_tuple_with_the_same_effects():
    # GIVEN ticks as the plant sends them (sensor with truth, alone, with a DVL reading) and datagrams
    # the short path must leave to feed: a stranger's, a cut one, a bad CRC, two sensors, truth alone
    from cuv_hil.mission.replay import build_replay_autopilot

    plant, stranger = mavlink2.MAVLink(None, 1, 51), mavlink2.MAVLink(None, 7, 9)

    def truth(t_us):
        return hil.hil_state_quaternion(t_us, euler_rad=(0.0, 0.0, 0.3), rates_rads=(0.0, 0.0, 0.0), lat_deg=-43.6,
                                        lon_deg=172.7, alt_m=0.0, vel_ned_mps=(0.0, 0.0, 0.0),
                                        accel_body_mps2=(0.0, 0.0, -9.81))

    def sensor(t_us):
        return hil.hil_sensor(t_us, accel_mps2=(0.1, 0.0, -9.81), gyro_rads=(0.0, 0.0, 0.01), mag_gauss=(0.2, 0.05, 0.4),
                              abs_pressure_hpa=1013.25 + t_us * 1e-6)

    datagrams, short = [], []
    for k in range(1, 60):
        t_us = 4000 * k
        kind = k % 8
        if kind == 0:
            d, ok = _frames(plant, truth(t_us), sensor(t_us)), True
        elif kind == 1:
            d, ok = _frames(plant, sensor(t_us)), True
        elif kind == 2:
            d, ok = _frames(plant, hil.vision_speed_estimate(t_us, (0.3, 0.0, 0.0), 0.01), truth(t_us), sensor(t_us)), False
        elif kind == 3:
            d, ok = _frames(stranger, sensor(t_us)) + _frames(plant, sensor(t_us)), False
        elif kind == 4:
            d, ok = _frames(plant, truth(t_us), sensor(t_us))[:-3], False
        elif kind == 5:
            good = bytearray(_frames(plant, sensor(t_us)))
            good[-1] ^= 0x55
            d, ok = bytes(good), False
        elif kind == 6:
            d, ok = _frames(plant, sensor(t_us), sensor(t_us + 1)), False
        else:
            d, ok = _frames(plant, truth(t_us)), False
        datagrams.append(d)
        short.append(ok)
    config = with_overrides(load_run_config(), {"autopilot.gcs": None})
    (fused, fused_link), (plain, plain_link) = build_replay_autopilot(config), build_replay_autopilot(config)
    for data, ok in zip(datagrams, short):
        # WHEN one process gets each datagram through the short path where it applies, the other through feed
        fields = fused_link.sensor_fields(data)
        assert (fields is not None) == ok
        if fields is not None:
            fused.on_sensor_fields(fields)
        else:
            for msg in fused_link.feed(data):
                fused.handle(msg)
        for msg in plain_link.feed(data):
            plain.handle(msg)
        # THEN the same counts, answers, thrusts and estimate after every datagram
        assert fused_link.counters == plain_link.counters and fused.counters == plain.counters
        assert fused_link.sent == plain_link.sent and fused.thrust_n == plain.thrust_n
        assert fused.navigator.estimator.pose() == plain.navigator.estimator.pose()
    assert plain_link.counters.bad == 14 and plain_link.counters.unexpected_source == 8  # the short path was tried on each
    # AND with a tap on the link, the short path is not taken (the tap sees every message)
    fused_link.tap = _NullTap()
    assert fused_link.sensor_fields(datagrams[0]) is None
