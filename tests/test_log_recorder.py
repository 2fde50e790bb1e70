"""The flight recorder: what goes in comes out, read by our reader and by the official one."""

from __future__ import annotations

import base64
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import orjson
import pytest

from cuv_hil.clock import SimClock
from cuv_hil.errors import UserError
from cuv_hil.log import schemas
from cuv_hil.log.errors import LogSchemaError
from cuv_hil.log.reader import open_log
from cuv_hil.log.recorder import Recorder
from log_fixtures import STEP_NS, official_counts, write_flight


def test_given_a_flight_when_read_back_then_every_message_and_counter_matches(tmp_path):
    stats = write_flight(tmp_path / "f.mcap", seconds=3.0)
    log = open_log(tmp_path / "f.mcap")
    summary = log.summary()
    assert summary.complete and not summary.damage and not summary.foreign
    assert {t.topic: t.count for t in summary.topics} == stats.written == official_counts(tmp_path / "f.mcap")
    assert stats.dropped == {} and not stats.degraded
    truth = [m for m in log.messages("/plant/truth")]
    assert [m.data["i"] for m in truth] == list(range(750))
    assert [m.t_ns for m in truth] == [i * STEP_NS for i in range(750)]
    assert truth[0].publish_ns == truth[0].t_ns
    rate = {t.topic: t.rate_hz for t in summary.topics}
    assert rate["/plant/truth"] == pytest.approx(250.0) and rate["/plant/pose"] == pytest.approx(10.0)
    assert summary.duration_s == pytest.approx(749 * STEP_NS / 1e9)


def test_metadata_holds_config_seed_versions_and_command_line(tmp_path):
    write_flight(tmp_path / "f.mcap")
    (name, record), = open_log(tmp_path / "f.mcap").metadata
    assert name == "cuv-hil"
    assert orjson.loads(record["config"]) == {"rate_hz": 250} and record["seed"] == "7"
    assert orjson.loads(record["command_line"]) == ["cuv-hil", "run"]
    versions = orjson.loads(record["versions"])
    assert {"cuv-hil", "python", "numpy", "pymavlink", "python-can", "mcap"} <= set(versions)
    assert int(record["start_wall_ns"]) > 0
    (attachment,) = open_log(tmp_path / "f.mcap").attachments
    assert (attachment.name, attachment.media_type) == ("vehicle.yaml", "application/yaml")


def test_a_topic_keeps_its_schema(tmp_path):
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.channel("/a", "cuv_hil.A", {"type": "object", "properties": {"x": {"type": "number"}}})
        rec.channel("/a", "cuv_hil.A", {"type": "object", "properties": {"x": {"type": "number"}}})  # no-op
        rec.write("/a", 0, {"x": 1.0}, schema_name="cuv_hil.A")
        with pytest.raises(LogSchemaError, match="cuv_hil.A"):
            rec.write("/a", 1, {"x": 1.0}, schema_name="cuv_hil.B")
        with pytest.raises(LogSchemaError):
            rec.channel("/b", "cuv_hil.A", {"type": "object"})  # same name, other layout
        with pytest.raises(LogSchemaError):
            rec.write_raw("/a", 2, b"\x00", protocol="can", link="esc", direction="rx")
        with pytest.raises(LogSchemaError, match="not known"):
            rec.channel("/c", "cuv_hil.Unknown")
        with pytest.raises(LogSchemaError, match="JSON"):
            rec.write("/d", 3, {"raw": b"bytes"})
    assert open_log(tmp_path / "f.mcap").summary().message_count == 1 == sum(official_counts(tmp_path / "f.mcap").values())


def test_inferred_schema_describes_the_first_message_and_numpy_values_are_written(tmp_path):
    msg = {"depth_m": np.float64(1.5), "n": np.int64(3), "v": np.array([1.0, 2.0]), "ok": True, "tag": "x", "sub": {"a": [1]}}
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.write("/plant/x", 0, msg)
    log = open_log(tmp_path / "f.mcap")
    (channel,) = log.channels.values()
    name, encoding, data = log.schema_of(channel)
    assert (name, encoding) == ("cuv_hil.inferred.plant.x", "jsonschema")
    props = orjson.loads(data)["properties"]
    assert props["depth_m"] == {"type": "number"} and props["n"] == {"type": "integer"}
    assert props["v"] == {"type": "array", "items": {"type": "number"}} and props["ok"] == {"type": "boolean"}
    assert props["sub"]["properties"]["a"] == {"type": "array", "items": {"type": "integer"}}
    (message,) = log.messages()
    assert message.data == {"depth_m": 1.5, "n": 3, "v": [1.0, 2.0], "ok": True, "tag": "x", "sub": {"a": [1]}}
    assert official_counts(tmp_path / "f.mcap") == {"/plant/x": 1}


def test_raw_link_bytes_round_trip_exactly(tmp_path):
    frames = [bytes(i % 256 for i in range(n)) for n in (0, 1, 8, 280)]
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        for i, frame in enumerate(frames):
            rec.write_raw("/esc/can", i, frame, protocol="can", link="can0", direction="rx", ids={"can_id": 0x1401 + i})
    messages = list(open_log(tmp_path / "f.mcap").messages("/esc/can"))
    assert [base64.b64decode(m.data["data"]) for m in messages] == frames
    assert [m.data["ids"]["can_id"] for m in messages] == [0x1401 + i for i in range(4)]
    assert messages[3].data["size"] == 280 and messages[0].schema_name == schemas.LINK_BYTES
    assert official_counts(tmp_path / "f.mcap") == {"/esc/can": 4}


def test_chunks_reach_the_file_every_simulated_second_while_recording(tmp_path):
    """GIVEN a recorder still open WHEN the file is read as it is THEN at most the last second is missing."""
    clock = SimClock()
    path = tmp_path / "f.mcap"
    rec = Recorder(path, metadata={}, clock=clock)
    for i in range(250 * 5 + 100):  # 5.4 s at 250 Hz
        clock.set(i * STEP_NS)
        rec.write("/plant/truth", i * STEP_NS, {"i": i})
    shutil.copy(path, tmp_path / "copy.mcap")  # what a SIGKILL now would leave
    log = open_log(tmp_path / "copy.mcap")
    assert log.damage and not log.summary().complete
    seen = [m.data["i"] for m in log.messages(allow_damaged=True)]
    assert seen == list(range(len(seen)))  # a gap-free prefix
    assert (1349 - seen[-1]) * STEP_NS <= 1_000_000_000  # lost at most the last second
    assert rec.stats().written == {"/plant/truth": len(seen)}
    rec.close()
    rec.close()  # idempotent
    assert rec.stats().written == {"/plant/truth": 1350}


def test_foxglove_helpers_follow_the_foxglove_layouts():
    pose = schemas.pose_in_frame(1_500_000_001, "ned", (1, 2, 3), (0.5, 0.5, 0.5, 0.5))
    assert pose == {
        "timestamp": {"sec": 1, "nsec": 500_000_001},
        "frame_id": "ned",
        "pose": {"position": {"x": 1.0, "y": 2.0, "z": 3.0}, "orientation": {"x": 0.5, "y": 0.5, "z": 0.5, "w": 0.5}},
    }
    fix = schemas.location_fix(0, "gps", -43.5, 172.6, -2.0)
    assert set(fix) == set(schemas.KNOWN_SCHEMAS[schemas.LOCATION_FIX]["required"])
    assert fix["position_covariance"] == [0.0] * 9
    with pytest.raises(ValueError):
        schemas.location_fix(0, "gps", 0, 0, 0, position_covariance_enu_m2=[1.0])
    tf = schemas.frame_transform(0, "enu", "ned", (0, 0, 0), (1, 0, 0, 0))
    assert set(tf) == set(schemas.KNOWN_SCHEMAS[schemas.FRAME_TRANSFORM]["required"])


def test_ned_in_enu_rotation_maps_north_east_down_to_enu():
    q = schemas.ned_in_enu_transform(0)["rotation"]
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    north, east, down = np.eye(3)
    np.testing.assert_allclose(rot @ north, [0, 1, 0], atol=1e-12)  # north is ENU +y
    np.testing.assert_allclose(rot @ east, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot @ down, [0, 0, -1], atol=1e-12)  # down is -z (up is +z)
    assert np.linalg.det(rot) == pytest.approx(1.0)


@pytest.mark.parametrize("where", ["missing_dir/f.mcap", "a_file/f.mcap"])
def test_a_log_that_cannot_be_created_is_a_user_error_naming_the_path(tmp_path, where):
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(UserError, match="cannot create flight log .*f.mcap"):
        Recorder(tmp_path / where, metadata={}, clock=SimClock())


def test_an_existing_log_is_not_overwritten(tmp_path):
    write_flight(tmp_path / "f.mcap", seconds=0.1)
    with pytest.raises(UserError, match="File exists"):
        Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock())
    assert open_log(tmp_path / "f.mcap").summary().complete


def test_a_full_device_at_start_is_a_user_error():
    with pytest.raises(UserError, match="/dev/full: No space left on device"):
        Recorder("/dev/full", metadata={}, clock=SimClock(), overwrite=True)


_FILL_TMPFS = textwrap.dedent(
    """
    import json, shutil, sys
    from cuv_hil.clock import SimClock
    from cuv_hil.log.recorder import Recorder
    clock = SimClock()
    rec = Recorder("/mnt/full/f.mcap", metadata={}, clock=clock)
    i = 0
    while True:
        clock.set(i * 4_000_000)
        ok = rec.write("/plant/truth", i * 4_000_000, {"i": i, "noise": [i * 0.37 % 1.0 for _ in range(8)]})
        i += 1
        if rec.degraded and i > 200:
            break
    for _ in range(50):  # writing on after the failure never raises
        rec.write("/plant/truth", i * 4_000_000, {"i": i})
        i += 1
    stats = rec.close()
    shutil.copy("/mnt/full/f.mcap", sys.argv[1])
    print(json.dumps({"written": stats.written, "dropped": stats.dropped, "degraded": stats.degraded,
                      "warning": rec.warning, "attempted": i}))
    """
)


def test_disk_full_mid_flight_degrades_without_raising_and_counts_every_drop(tmp_path):
    """GIVEN a 256 KiB tmpfs WHEN it fills THEN the recorder degrades, drops and counts; the file recovers."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for a private mount namespace")
    script = tmp_path / "fill.py"
    script.write_text(_FILL_TMPFS)
    shell = (
        "mkdir -p /mnt/full && mount -t tmpfs -o size=256k tmpfs /mnt/full && "
        f"exec {sys.executable} {script} {tmp_path / 'copy.mcap'}"
    )
    probe = subprocess.run(["unshare", "--mount", "--propagation", "private", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no private mount namespace here: {probe.stderr.decode().strip()}")
    done = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", shell],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = orjson.loads(done.stdout)
    assert result["degraded"] and "No space left on device" in result["warning"]
    written, dropped = result["written"]["/plant/truth"], result["dropped"]["/plant/truth"]
    assert written + dropped == result["attempted"]
    log = open_log(tmp_path / "copy.mcap")
    assert log.damage  # never finished: a truncated segment
    assert [m.data["i"] for m in log.messages(allow_damaged=True)] == list(range(written))


def test_messages_filter_by_topic_and_half_open_time_range(tmp_path):
    write_flight(tmp_path / "f.mcap", seconds=2.0)
    log = open_log(tmp_path / "f.mcap")
    window = list(log.messages(["/plant/truth", "/plant/status"], start_ns=400_000_000, end_ns=800_000_000))
    assert {m.topic for m in window} == {"/plant/truth", "/plant/status"}
    assert min(m.t_ns for m in window) == 400_000_000 and max(m.t_ns for m in window) < 800_000_000
    assert sum(m.topic == "/plant/truth" for m in window) == 100  # 0.4 s at 250 Hz
    assert list(log.messages("/no/such/topic")) == []


def test_publish_time_is_kept_when_given(tmp_path):
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.write("/a", 1_000, {"x": 1}, publish_ns=900)
    (message,) = open_log(tmp_path / "f.mcap").messages()
    assert (message.t_ns, message.publish_ns) == (1_000, 900)
    assert official_counts(tmp_path / "f.mcap") == {"/a": 1}


def test_poll_flushes_a_quiet_recorder_after_one_period(tmp_path):
    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock)
    rec.write("/a", 0, {"x": 1})
    rec.poll()
    assert rec.stats().written == {}  # not yet due
    clock.advance(1_000_000_000)
    rec.poll()
    assert rec.stats().written == {"/a": 1} and rec.stats().chunks_flushed == 1
    shutil.copy(tmp_path / "f.mcap", tmp_path / "copy.mcap")
    assert open_log(tmp_path / "copy.mcap").message_count == 1
    rec.close()


def test_a_writer_thread_and_a_reader_of_counters_do_not_corrupt_the_log(tmp_path):
    import threading

    clock = SimClock()
    rec = Recorder(tmp_path / "f.mcap", metadata={}, clock=clock, flush_period_ns=10_000_000)

    def writer() -> None:
        for i in range(5000):
            rec.write("/a", i * 1_000_000, {"i": i})

    thread = threading.Thread(target=writer)
    thread.start()
    while thread.is_alive():
        rec.stats()
        rec.poll()
        clock.advance(1_000_000)
    thread.join(timeout=30)
    stats = rec.close()
    assert stats.written == {"/a": 5000} == official_counts(tmp_path / "f.mcap")


def test_a_time_that_is_not_integer_ns_is_refused_and_the_log_stays_valid(tmp_path):
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.write("/a", 0, {"x": 1})
        for bad in (-1, 1.5, 2**64):
            with pytest.raises(LogSchemaError, match="integer ns"):
                rec.write("/a", bad, {"x": 2})
        rec.write("/a", 5, {"x": 3})
    assert official_counts(tmp_path / "f.mcap") == {"/a": 2}


def test_log_params_load_from_the_shipped_config_and_drive_the_recorder(tmp_path):
    from pathlib import Path

    from cuv_hil.config import ConfigError, from_mapping, load
    from cuv_hil.log.log_params import LogParams

    params = load(Path(__file__).parent.parent / "configs" / "log.yaml", LogParams)
    # a lockstep run's segment uncompressed, a real-time run's at the recorder's own zstd level
    assert params.recorder_options("lockstep") == {"flush_period_ns": 1_000_000_000, "chunk_size": 1 << 20, "zstd_level": None}
    assert params.recorder_options("realtime") == {"flush_period_ns": 1_000_000_000, "chunk_size": 1 << 20}
    for chosen, timing, level in (("zstd", "lockstep", False), ("none", "realtime", True)):
        options = from_mapping({"segment_compression": chosen}, LogParams, source="test").recorder_options(timing)
        assert ("zstd_level" in options) is level and options.get("zstd_level") is None
    with pytest.raises(ConfigError):
        from_mapping({"segment_compression": "lz4"}, LogParams, source="test")
    clock = SimClock()
    fast = from_mapping({"flush_period_s": 0.1}, LogParams, source="test")
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=clock, **fast.recorder_options()) as rec:
        for i in range(100):
            clock.set(i * 10_000_000)
            rec.write("/a", i * 10_000_000, {"i": i})
        assert rec.stats().chunks_flushed == 9  # every 0.1 s over 0.99 s
    with pytest.raises(ConfigError):
        from_mapping({"flush_period_s": 0}, LogParams, source="test")


def _mixed_segment(path, zstd_level) -> None:
    """5.4 s of compact, packed and JSON records, left compact (finalize=False): six chunks."""
    clock = SimClock()
    rec = Recorder(path, metadata={"segment": "plant"}, clock=clock, finalize=False, zstd_level=zstd_level)
    link = rec.link_channel("/plant/link/hil", protocol="mavlink", link="hil", direction="tx", payload="mavlink")
    packed, layout = rec.packed_channel_like("/plant/truth", {"i": 0, "depth_m": 0.0, "q": [1.0, 0.0, 0.0, 0.0]})
    import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before pymavlink)
    from pymavlink.dialects.v20 import common as mavlink2

    frame = bytes(mavlink2.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3).pack(mavlink2.MAVLink(None, 1, 1)))
    for i in range(250 * 5 + 100):
        t_ns = i * STEP_NS
        clock.set(t_ns)
        rec.stage(link, t_ns, frame, 1)
        rec.append(packed, t_ns, layout.struct.pack(i, 0.01 * i, 1.0, 0.0, 0.0, 0.0))
        if i % 25 == 0:
            rec.write("/plant/status", t_ns, {"mode": "HOLD", "i": i})
    rec.close()


def test_a_segment_stored_uncompressed_finishes_to_the_same_flight_log(tmp_path):
    # GIVEN the same records in a zstd segment and in an uncompressed one
    from mcap.reader import make_reader

    from cuv_hil.log.merge import merge

    for name, level in (("zstd", -2), ("raw", None)):
        _mixed_segment(tmp_path / f"{name}.mcap", level)
    # THEN the uncompressed segment's chunks are stored as they are, CRC'd, and the official
    # reader (validating CRCs) and ours read every record of it
    with open(tmp_path / "raw.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        chunks = reader.get_summary().chunk_indexes
        assert len(chunks) >= 5 and {c.compression for c in chunks} == {""}
        assert all(c.compressed_size == c.uncompressed_size for c in chunks)
        assert sum(1 for _ in reader.iter_messages()) == 2 * 1350 + 54  # link, packed, status
    assert open_log(tmp_path / "raw.mcap").message_count == open_log(tmp_path / "zstd.mcap").message_count
    # WHEN each is finished (expanded and merged)
    for name in ("zstd", "raw"):
        merge([tmp_path / f"{name}.mcap"], tmp_path / f"{name}-log.mcap")
    # THEN both flight logs hold the same messages, compressed, and the uncompressed segment was ~3-4 x larger
    zstd_log, raw_log = ([(m.topic, m.t_ns, m.data) for m in open_log(tmp_path / f"{name}-log.mcap").messages()]
                         for name in ("zstd", "raw"))
    assert raw_log == zstd_log and len(raw_log) == 2 * 1350 + 1350 + 54  # the link's bytes and decoded HEARTBEATs
    assert official_counts(tmp_path / "raw-log.mcap") == official_counts(tmp_path / "zstd-log.mcap")
    assert (tmp_path / "raw.mcap").stat().st_size > 2 * (tmp_path / "zstd.mcap").stat().st_size


def test_an_uncompressed_segment_cut_mid_flight_keeps_its_flushed_chunks_and_finds_a_flipped_byte(tmp_path):
    # GIVEN an uncompressed segment still being written (what a SIGKILL would leave)
    clock = SimClock()
    path = tmp_path / "f.mcap"
    rec = Recorder(path, metadata={}, clock=clock, zstd_level=None)
    for i in range(250 * 5 + 100):
        clock.set(i * STEP_NS)
        rec.write("/plant/truth", i * STEP_NS, {"i": i})
    data = bytearray(path.read_bytes())
    rec.close()
    (tmp_path / "cut.mcap").write_bytes(data)
    # THEN every flushed second reads, gap-free, losing at most the last second
    seen = [m.data["i"] for m in open_log(tmp_path / "cut.mcap").messages(allow_damaged=True)]
    assert seen == list(range(len(seen))) and (1349 - seen[-1]) * STEP_NS <= 1_000_000_000
    # WHEN one byte of the first chunk's records flips
    at = bytes(data).index(b'{"i":100}')
    data[at + 5] ^= 0x01
    (tmp_path / "flipped.mcap").write_bytes(data)
    # THEN the chunk's CRC gives it away: reported as damage, never read as good data
    log = open_log(tmp_path / "flipped.mcap")
    assert log.damage and any("crc" in d.reason.lower() for d in log.damage)
    assert 100 not in [m.data["i"] for m in log.messages(allow_damaged=True)]
