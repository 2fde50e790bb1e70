"""Packed telemetry channels: the tick packs values, the finished log holds the JSON it replaced."""

from __future__ import annotations

import math
import struct

import numpy as np
import orjson
import pytest

from cuv_hil.clock import SimClock
from cuv_hil.geo import GeoOrigin
from cuv_hil.log import Recorder, open_log, recover, schemas
from cuv_hil.log.errors import DamagedLogError, LogSchemaError
from cuv_hil.log.packed import Layout, PackedFormat, declare_packed, flat_values, layout_of
from cuv_hil.plant.telemetry import PlantTelemetry
from cuv_hil.plant.state import Truth
from log_fixtures import official_counts

pytestmark = pytest.mark.timeout(60)
STEP_NS = 4_000_000


def _messages(i: int) -> dict[str, dict]:
    """A message per shape the telemetry packs: flat lists, scalars of each type, nested keys, a matrix."""
    return {
        "/a/truth": {"eta": (0.1 * i, -2.5, 3e-9, 0.0, -0.0, math.pi), "thrust_n": [1.0] * 6, "armed": i % 2 == 0, "n": i},
        "/a/status": {"esc": "vfl", "node_id": 23, "voltage_v": 14.7890625, "rpm": -1069},
        "/a/pose": schemas.pose_in_frame(i * STEP_NS, "ned", (0.5 * i, 1e300, -7.0), (1.0, 0.0, 0.0, 0.0)),
        "/a/cov": {"P": [[float(r * 3 + c) for c in range(3)] for r in range(3)], "t_ns": i * STEP_NS},
    }


def _write(rec: Recorder, packed: bool, seconds: float = 2.0) -> None:
    ids: dict[str, tuple[int, Layout]] = {}
    for i in range(int(seconds * 250)):
        t_ns = i * STEP_NS
        rec._clock.set(t_ns)
        for topic, message in _messages(i).items():
            name = schemas.POSE_IN_FRAME if topic == "/a/pose" else None
            if not packed:
                rec.write(topic, t_ns, message, schema_name=name)
                continue
            if topic not in ids:
                ids[topic] = rec.packed_channel_like(topic, message, schema_name=name)
            channel_id, layout = ids[topic]
            rec.append(channel_id, t_ns, layout.struct.pack(*flat_values(message)))


def _content(path) -> tuple[list, list]:
    log = open_log(path)
    schemas_ = sorted((ch.topic, *log.schema_of(ch), ch.message_encoding) for ch in log._index.channels.values())
    return schemas_, [(ch.topic, raw.log_time, bytes(raw.data)) for ch, raw in log.raw_messages()]


def test_a_packed_flight_expands_to_the_same_channels_schemas_and_bytes_as_written_json(tmp_path):
    # GIVEN the same messages written as JSON and as packed records
    for name, packed in (("json", False), ("packed", True)):
        rec = Recorder(tmp_path / f"{name}.mcap", metadata={}, clock=SimClock())
        _write(rec, packed)
        # WHEN the recorder closes (packed records expanded in place)
        stats = rec.close()
        assert stats.written == {topic: 500 for topic in _messages(0)}
    # THEN both files hold the same JSON channels, schemas and message bytes, and the official reader agrees
    assert _content(tmp_path / "json.mcap") == _content(tmp_path / "packed.mcap")
    assert official_counts(tmp_path / "packed.mcap") == {topic: 500 for topic in _messages(0)}


def test_a_killed_segment_reads_recovers_and_loses_at_most_its_last_flush(tmp_path):
    # GIVEN a packed segment whose process died after 1.5 s (no close: its open chunk never written)
    path = tmp_path / "seg.mcap"
    rec = Recorder(path, metadata={}, clock=SimClock(), finalize=False)
    _write(rec, True, seconds=1.5)
    rec._file.close()  # what SIGKILL leaves: the chunks flushed so far, no summary
    # WHEN it is read as it is, and recovered
    log = open_log(path)
    seen = [m.data for m in log.messages("/a/truth", allow_damaged=True)]
    report = recover(path, tmp_path / "fixed.mcap")
    # THEN the first second is there (the flush at 1.0 s took the record that triggered it),
    # decoded to the messages the tick packed, before and after recover
    assert len(seen) == 251 and seen[7] == orjson.loads(orjson.dumps(_messages(7)["/a/truth"]))
    assert report.per_topic["/a/truth"] == 251 and report.per_topic["/a/pose"] == 250
    fixed = [m.data for m in open_log(tmp_path / "fixed.mcap").messages("/a/truth")]
    assert fixed == seen
    assert {ch.message_encoding for ch in open_log(tmp_path / "fixed.mcap")._index.channels.values()} == {"json"}


def test_layouts_round_trip_nan_none_and_nested_keys():
    message = {"a": {"b": 1.5, "c": {"d": -3}}, "s": "MANUAL", "v": [float("nan"), 2.0], "ok": False, "none": None}
    with pytest.raises(TypeError):
        layout_of(message)  # None has no type to pack: such a field is declared by hand (the estimate's depth)
    fields = layout_of({k: v for k, v in message.items() if k != "none"}) + [("none", "d", 0)]
    fmt = PackedFormat([Layout(fields)])
    data = fmt.layouts[0].struct.pack(*flat_values(message))
    assert fmt.json(data) == orjson.dumps(message)  # NaN and None are both JSON null
    assert PackedFormat.from_metadata(fmt.metadata()).json(data) == fmt.json(data)
    with pytest.raises(ValueError):
        fmt.json(data + b"\x00")  # a record of no layout's size


def test_layouts_of_one_channel_must_differ_in_size_and_strings_need_a_size():
    with pytest.raises(LogSchemaError):
        PackedFormat([Layout([("a", "d", 0)]), Layout([("b", "q", 0)])])
    with pytest.raises(LogSchemaError):
        Layout([("s", "s", 0)])
    with pytest.raises(LogSchemaError):
        Layout([("x", "f", 0)])


def test_a_packer_that_drifts_from_its_message_is_refused_at_the_first_record(tmp_path):
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock())
    message = {"eta": (1.0, 2.0), "n": 3}
    assert declare_packed(rec, "/good", message, struct.pack("<2dq", 1.0, 2.0, 3)) > 0
    with pytest.raises(LogSchemaError, match="/bad"):
        declare_packed(rec, "/bad", message, struct.pack("<2dq", 2.0, 1.0, 3))  # fields swapped
    rec.close()


def test_a_topic_is_packed_or_json_never_both(tmp_path):
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock())
    rec.write("/json", 0, {"a": 1.0})
    with pytest.raises(LogSchemaError):
        rec.packed_channel_like("/json", {"a": 1.0})
    channel_id, _ = rec.packed_channel_like("/packed", {"a": 1.0})
    assert rec.packed_channel_like("/packed", {"a": 1.0})[0] == channel_id  # declared again: the same channel
    with pytest.raises(LogSchemaError):
        rec.write("/packed", 0, {"a": 1.0})
    with pytest.raises(LogSchemaError):
        rec.channel("/packed", "other")
    rec.close()


def test_a_segment_record_that_matches_no_layout_is_a_damage_error_when_read(tmp_path):
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock(), finalize=False)
    channel_id, layout = rec.packed_channel_like("/a", {"x": 1.0})
    rec.append(channel_id, 0, layout.struct.pack(1.0))
    rec.append(channel_id, 1, b"\x00" * 3)
    rec.close()
    with pytest.raises(DamagedLogError, match="does not decode"):
        list(open_log(tmp_path / "f.mcap").messages())


def test_plant_telemetry_logs_the_messages_it_used_to_build(tmp_path):
    # GIVEN the plant's telemetry on a recorder, fed truth with numbers JSON prints in many ways
    rec = Recorder(tmp_path / "p.mcap", metadata={}, clock=SimClock())
    telemetry = PlantTelemetry(rec, GeoOrigin(-43.615, 172.73), lambda: 0)
    rng = np.random.default_rng(3)
    expected_truth, expected_pose = [], []
    for i in range(30):
        v = [float(x) for x in rng.normal(size=27) * 10.0 ** rng.integers(-9, 9, size=27)]
        truth = Truth(i * STEP_NS, tuple(v[0:6]), tuple(v[6:12]), tuple(v[12:18]), tuple(v[18:24]), tuple(v[24:27]))
        duty = tuple(v[18:24])
        telemetry.tick(truth, [], duty)
        telemetry.command(i * STEP_NS, (i, -i, 8191, -8191, 0, 1) if i % 3 else None, i % 5 == 0)
        expected_truth.append({"eta": truth.eta, "nu": truth.nu, "nu_dot": truth.nu_dot, "thrust_n": truth.thrust_n,
                               "esc_duty_pct": duty, "current_ned_mps": truth.current_ned_mps})
        if i % 10 == 0:
            from cuv_hil.mavlink import hil

            x, y, z, phi, theta, psi = truth.eta
            expected_pose.append(schemas.pose_in_frame(i * STEP_NS, "ned", (x, y, z), hil.quaternion_from_euler(phi, theta, psi)))
    rec.close()
    # THEN the finished log holds exactly those messages, as orjson wrote the dicts
    log = open_log(tmp_path / "p.mcap")
    raw = {t: [bytes(r.data) for c, r in log.raw_messages(t)] for t in ("/plant/truth", "/plant/pose", "/plant/esc/command")}
    assert raw["/plant/truth"] == [orjson.dumps(m) for m in expected_truth]
    assert raw["/plant/pose"] == [orjson.dumps(m) for m in expected_pose]
    assert orjson.loads(raw["/plant/esc/command"][0]) == {"raw": [0] * 6, "sent": False, "failsafe": True}
    assert orjson.loads(raw["/plant/esc/command"][1]) == {"raw": [1, -1, 8191, -8191, 0, 1], "sent": True, "failsafe": False}
    assert log.schema_of(next(c for c in log._index.channels.values() if c.topic == "/plant/pose"))[0] == schemas.POSE_IN_FRAME


@pytest.mark.parametrize("feed_bytes", [0, 64, 16 * 1024])
def test_a_chunk_compressed_as_it_grows_reads_back_with_crc_validation(tmp_path, feed_bytes):
    import io

    from mcap.reader import make_reader

    from cuv_hil.log.segment_writer import SegmentWriter

    # GIVEN a writer compressing its open chunk in steps of feed_bytes, three chunks of records
    buffer = io.BytesIO()
    writer = SegmentWriter(buffer, zstd_level=1, feed_bytes=feed_bytes)
    writer.start(profile="cuv-hil", library="test")
    channel_id = writer.register_channel("/a", "json", 0)
    sent = []
    for i in range(3000):
        data = orjson.dumps({"i": i, "v": [i * 0.37 % 1.0] * (i % 7)})
        writer.add_unindexed(channel_id, i * STEP_NS, data, i * STEP_NS)
        sent.append((i * STEP_NS, data))
        if i % 1000 == 999:
            writer.flush()
    writer.finish()
    # WHEN the official reader reads it, checking every chunk's CRC
    buffer.seek(0)
    reader = make_reader(buffer, validate_crcs=True)
    got = [(m.log_time, m.data) for _, _, m in reader.iter_messages()]
    # THEN every record is there, in order, and the chunks are compressed
    assert got == sent
    summary = reader.get_summary()
    assert summary.statistics.chunk_count == 3
    assert all(c.compressed_size < c.uncompressed_size / 2 for c in summary.chunk_indexes)


def test_append_many_writes_its_records_in_order_and_refuses_a_bad_time(tmp_path):
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock())
    a, layout = rec.packed_channel_like("/a", {"x": 1.0})
    b, _ = rec.packed_channel_like("/b", {"x": 1.0})
    assert rec.append_many([(a, 5, layout.struct.pack(1.0), 0), (b, 5, layout.struct.pack(2.0), 0), (a, 9, layout.struct.pack(3.0), 0)])
    with pytest.raises(LogSchemaError, match="/b"):
        rec.append_many([(a, 10, layout.struct.pack(4.0), 0), (b, -1, layout.struct.pack(5.0), 0), (a, 11, layout.struct.pack(6.0), 0)])
    stats = rec.close()
    assert stats.written == {"/a": 3, "/b": 1}  # the records before the refused one are in
    got = [(m.topic, m.t_ns, m.data["x"]) for m in open_log(tmp_path / "f.mcap").messages()]
    assert got == [("/a", 5, 1.0), ("/b", 5, 2.0), ("/a", 9, 3.0), ("/a", 10, 4.0)]


def test_staged_records_keep_call_order_and_a_stage_only_recorder_still_flushes_each_period(tmp_path):
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock, finalize=False)
    a, layout = rec.packed_channel_like("/a", {"i": 0})
    for i in range(600):  # 2.4 s at 250 Hz, stage only but every tenth record
        clock.set(i * STEP_NS)
        (rec.append if i % 10 == 0 else rec.stage)(a, i * STEP_NS, layout.struct.pack(i))
        if i == 251:
            # the flush at 1.0 s came from stage itself: the first second is in the file already
            assert rec.stats().chunks_flushed == 1 and rec.stats().written == {"/a": 251}
    stats = rec.close()
    rec.stage(a, 0, layout.struct.pack(-1))  # after the close: dropped, counted
    assert stats.written == {"/a": 600} and rec.stats().dropped == {"/a": 1}
    assert [m.data["i"] for m in open_log(tmp_path / "f.mcap").messages()] == list(range(600))


def test_threads_staging_and_appending_at_once_lose_nothing(tmp_path):
    import threading

    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock(), chunk_size=8192)
    ids = [rec.packed_channel_like(f"/t{k}", {"i": 0})[0] for k in range(4)]
    pack = struct.Struct("<q").pack

    def run(k: int) -> None:
        for i in range(5000):
            if k % 2:
                rec.stage(ids[k], i, pack(i))
            else:
                rec.append_many([(ids[k], i, pack(i), 0)])

    threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stats = rec.close()
    assert stats.written == {f"/t{k}": 5000 for k in range(4)} and not stats.dropped
    log = open_log(tmp_path / "f.mcap")
    for k in range(4):
        assert sorted(m.data["i"] for m in log.messages(f"/t{k}")) == list(range(5000))


def test_staged_records_that_do_not_pack_are_dropped_and_counted_and_the_rest_keep_their_order(tmp_path):
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock, finalize=False)
    a, layout = rec.packed_channel_like("/a", {"i": 0})
    b, _ = rec.packed_channel_like("/b", {"i": 0})
    good = []
    # GIVEN staged records among which some have a time that does not pack, data that is not
    # bytes, or a channel that was never declared, in more than one packed group
    for i in range(700):
        clock.set(i * STEP_NS)
        channel = (a, b)[i % 2]
        if i % 97 == 5:
            rec.stage(channel, (-1, 1.5, None, 2**64)[i % 4], layout.struct.pack(i))
        elif i % 101 == 7:
            rec.stage(channel, i * STEP_NS, "not bytes")
        elif i == 300:  # in place of an /a record
            rec.stage(999, i * STEP_NS, layout.struct.pack(i))
        else:
            rec.stage(channel, i * STEP_NS, layout.struct.pack(i))
            good.append((i % 2, i))
    stats = rec.close()
    # THEN each of them is dropped and counted on its topic, and every other record is in, in order
    bad_a = sum(1 for i in range(700) if (i % 97 == 5 or i % 101 == 7) and i % 2 == 0)
    bad_b = sum(1 for i in range(700) if (i % 97 == 5 or i % 101 == 7) and i % 2 == 1)
    assert stats.dropped == {"/a": bad_a, "/b": bad_b, "(channel 999)": 1}
    assert stats.written == {"/a": 350 - bad_a - 1, "/b": 350 - bad_b}
    log = open_log(tmp_path / "f.mcap")
    got = [(m.topic == "/b", m.data["i"]) for m in log.messages()]
    assert got == [(bool(k), i) for k, i in good]


def test_append_many_takes_numpy_integer_times_as_it_always_did(tmp_path):
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock())
    a, layout = rec.packed_channel_like("/a", {"x": 1.0})
    assert rec.append_many([(a, np.int64(5), layout.struct.pack(1.0), 0), (a, 7, layout.struct.pack(2.0), 0)])
    rec.append(a, np.int64(9), layout.struct.pack(3.0))
    assert rec.close().written == {"/a": 3}
    assert [m.t_ns for m in open_log(tmp_path / "f.mcap").messages()] == [5, 7, 9]


def test_every_chunk_is_compressed_in_steps_as_it_grows_not_only_the_first(tmp_path):
    import io

    from cuv_hil.log.segment_writer import SegmentWriter

    writer = SegmentWriter(io.BytesIO(), zstd_level=-1, feed_bytes=4096)
    writer.start(profile="cuv-hil", library="test")
    channel_id = writer.register_channel("/a", "json", 0)
    for chunk in range(3):
        for i in range(200):  # ~20 kB a chunk: fed to the compressor ~5 times before its flush
            writer.add_unindexed_many([(channel_id, (chunk * 200 + i) * STEP_NS, bytes(100), 0)])
        # THEN most of the open chunk was given to the compressor already, in every chunk
        assert writer.pending_bytes - writer._fed < 4096 + 131
        writer.flush()
