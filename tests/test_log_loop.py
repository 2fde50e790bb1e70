"""The flight log of a real `cuv-hil run` (two processes, merged file) holds everything, once."""

from __future__ import annotations

import base64
import json
import math
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from cuv_hil.log import open_log

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    log = tmp_path_factory.mktemp("flight") / "flight.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "cuv_hil", "run", "--duration", "3", "--log", str(log), "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=150,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), open_log(log)


def test_link_counters_match_the_logged_messages_exactly(flight):
    # GIVEN a two-process run with its merged log
    result, log = flight
    counts = {t.topic: t.count for t in log.summary().topics}
    # THEN per side and direction the decoded MAVLink messages equal the link's counters
    for side in ("plant", "autopilot"):
        link = result[side]["link"]
        for direction, counter in (("tx", "sent"), ("rx", "received")):
            logged = sum(n for topic, n in counts.items() if topic.startswith(f"/{side}/link/hil/{direction}/"))
            assert logged == link[counter], (side, direction)
    # AND so do the GCS link's (the autopilot's ground-station port, heartbeats out)
    gcs = result["autopilot"]["gcs"]["link"]
    for direction, counter in (("tx", "sent"), ("rx", "received")):
        logged = sum(n for topic, n in counts.items() if topic.startswith(f"/autopilot/link/gcs/{direction}/"))
        assert logged == gcs[counter], direction
    assert gcs["sent"] > 0
    # AND every record the processes wrote is in the merged file, none dropped (the children
    # leave their segments compact: the merge adds the decoded link messages)
    decoded = sum(n for topic, n in counts.items() if re.search(r"/link/[^/]+/(tx|rx)/", topic))
    assert sum(counts.values()) - decoded == result["plant"]["log"]["written"] + result["autopilot"]["log"]["written"]
    assert sum(counts.values()) == result["log"]["messages"]
    assert result["plant"]["log"]["dropped"] == result["autopilot"]["log"]["dropped"] == 0


def test_raw_bytes_hold_every_logged_message(flight):
    # GIVEN the raw datagrams the autopilot received
    import cuv_hil.mavlink.hil  # noqa: F401  (registers ESC_STATUS in the dialect)
    from pymavlink.dialects.v20 import common as mavlink2

    result, log = flight
    parser = mavlink2.MAVLink(None)
    parsed = Counter()
    for m in log.messages("/autopilot/link/hil"):
        assert m.data["direction"] in ("rx", "tx")
        for msg in parser.parse_buffer(base64.b64decode(m.data["data"])) or ():
            parsed[(m.data["direction"], msg.get_type())] += 1
    # THEN parsing them again gives exactly the decoded topics' counts
    counts = {t.topic: t.count for t in log.summary().topics}
    for (direction, name), n in parsed.items():
        assert counts[f"/autopilot/link/hil/{direction}/{name}"] == n


def test_every_topic_of_the_issue_is_there_with_one_fixed_schema(flight):
    result, log = flight
    topics = {t.topic: t for t in log.summary().topics}
    ticks = result["plant"]["ticks"]
    # ground truth, sensors, ESC commands at the tick rate; statuses of the six ESCs
    for topic in ("/plant/truth", "/plant/sensors/imu", "/plant/sensors/mag", "/plant/esc/command",
                  "/autopilot/output", "/autopilot/estimate"):
        assert topics[topic].count == ticks, topic
    assert all(topics[f"/esc/{i}/status"].count > 0 for i in range(6))
    assert topics["/plant/can"].count == result["plant"]["escs"]["frames_in"] + result["plant"]["escs"]["frames_out"]
    # Foxglove's schemas for truth and estimate, and the static frame
    for topic, schema in (("/plant/pose", "foxglove.PoseInFrame"), ("/autopilot/pose", "foxglove.PoseInFrame"),
                          ("/plant/fix", "foxglove.LocationFix"), ("/autopilot/fix", "foxglove.LocationFix"),
                          ("/foxglove/ned_in_enu", "foxglove.FrameTransform")):
        assert topics[topic].schema_name == schema
    # one channel per topic (one schema for the whole flight)
    names = Counter(c.topic for c in log.channels.values())
    assert max(names.values()) == 1
    # the EKF's state and covariance; truth carries nu_dot
    est = next(m for m in log.messages("/autopilot/estimate") if "P" in m.data)
    assert len(est.data["x"]) == len(est.data["P_diag"]) == 6 and len(est.data["P"]) == 6
    truth = next(iter(log.messages("/plant/truth")))
    assert len(truth.data["nu_dot"]) == 6 and len(truth.data["esc_duty_pct"]) == 6


def test_bench_log_rows_on_the_real_loop():
    # a smoke test of the benchmark's loop rows on tiny runs: the rows exist, the replay is identical
    import argparse

    from cuv_hil.analysis.benchmarks import log as bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--minutes", "0.02", "--loop-seconds", "0.5", "--replay-minutes", "0.02", "--pairs", "1"])
    rows = {row.name: row for row in bench.run(args, lambda _: None)}
    for name in ("logging overhead on the one-process loop", "real flight log per flight-minute", "replay of a 0.02-minute flight",
                 "default loop (two processes), no log", "default loop (two processes), with --log"):
        assert name in rows and rows[name].value > 0
    # the default loop's overhead: two real `cuv-hil run` processes each way (its sign is the host's on so short a run)
    default = rows["logging overhead on the default loop"]
    assert math.isfinite(default.value) and default.ok is (default.value <= 10) and "1 interleaved pairs" in default.note
    assert "outputs and estimates identical" in rows["replay of a 0.02-minute flight"].note
    for bad in (["--loop-seconds", "0"], ["--pairs", "0"], ["--pairs", "two"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)


def test_a_tapped_message_with_bytes_fields_is_logged_as_integers(tmp_path):
    # GIVEN a FILE_TRANSFER_PROTOCOL message whose payload is bytes, sent as a real frame
    import cuv_hil.mavlink  # noqa: F401
    from pymavlink.dialects.v20 import common as mavlink2

    from cuv_hil.clock import SimClock
    from cuv_hil.log import Recorder
    from cuv_hil.log.link_tap import MavlinkTap

    msg = mavlink2.MAVLink_file_transfer_protocol_message(0, 1, 1, bytes([1, 2, 3]) + bytes(248))
    frame = msg.pack(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1))
    with Recorder(tmp_path / "tap.mcap", metadata={}, clock=SimClock()) as rec:
        tap = MavlinkTap(rec, "/x/link/gcs", "gcs", lambda: 5)
        tap.sent(frame, [msg])
    # THEN the raw bytes and the decoded message are both in the finished log, the payload as numbers
    (decoded,) = open_log(tmp_path / "tap.mcap").messages("/x/link/gcs/tx/FILE_TRANSFER_PROTOCOL")
    assert decoded.data["payload"][:3] == [1, 2, 3] and decoded.t_ns == 5
    (raw,) = open_log(tmp_path / "tap.mcap").messages("/x/link/gcs")
    assert base64.b64decode(raw.data["data"]) == frame and raw.data["direction"] == "tx"
