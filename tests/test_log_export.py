"""Exports: a topic as CSV, the MAVLink traffic as a .tlog that pymavlink reads back."""

from __future__ import annotations

import csv
import io

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.cli import main
from cuv_hil.clock import SimClock
from cuv_hil.errors import UserError
from cuv_hil.log.export import export_csv, flatten
from cuv_hil.log.reader import open_log
from cuv_hil.log.recorder import Recorder
from cuv_hil.log.tlog import export_tlog, start_wall_us
from log_fixtures import official_counts, write_flight


def test_flatten_names_nested_fields_by_path():
    assert list(flatten({"pos": {"x": 1, "y": 2}, "q": [1, 0], "ok": True})) == [
        ("pos.x", 1), ("pos.y", 2), ("q.0", 1), ("q.1", 0), ("ok", True)
    ]


def test_csv_has_time_in_seconds_and_one_column_per_field(tmp_path):
    with Recorder(tmp_path / "f.mcap", metadata={}, clock=SimClock()) as rec:
        rec.write("/a", 0, {"depth_m": 1.25, "q": [1.0, 0.0], "armed": True})
        rec.write("/a", 1_500_000_000, {"depth_m": 2.5, "q": [0.0, 1.0], "armed": False, "late": "x"})
    out = io.StringIO()
    assert export_csv(open_log(tmp_path / "f.mcap"), "/a", out) == 2
    rows = list(csv.reader(io.StringIO(out.getvalue())))
    assert rows == [
        ["t_s", "depth_m", "q.0", "q.1", "armed", "late"],
        ["0.000000000", "1.25", "1.0", "0.0", "1", ""],
        ["1.500000000", "2.5", "0.0", "1.0", "0", "x"],
    ]
    with pytest.raises(UserError, match="no topic '/b'; topics: /a"):
        export_csv(open_log(tmp_path / "f.mcap"), "/b", io.StringIO())


def test_cli_csv_export_writes_a_file(tmp_path, capsys):
    write_flight(tmp_path / "f.mcap", seconds=1.0)
    assert main(["log", "export", str(tmp_path / "f.mcap"), "--topic", "/plant/status", "--csv", str(tmp_path / "s.csv")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "s.csv")))
    assert len(rows) == 10 and rows[1]["mode"] == "HOLD" and float(rows[1]["t_s"]) == pytest.approx(0.1)
    assert main(["log", "export", str(tmp_path / "f.mcap")]) == 2
    assert "exactly one --topic" in capsys.readouterr().err


def _mavlink_flight(path) -> list[tuple[int, str]]:
    """Heartbeats and sys-status out, HIL_SENSOR in; one datagram holds two packets; one is garbage."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    expected = []
    with Recorder(path, metadata={}, clock=SimClock()) as rec:
        for i in range(20):
            t_ns = i * 50_000_000
            hb = mav.heartbeat_encode(12, 0, 0, 0, 4).pack(mav)
            status = mav.sys_status_encode(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0).pack(mav)
            rec.write_raw("/autopilot/gcs", t_ns, hb + status, protocol="mavlink", link="gcs", direction="tx")
            expected += [(t_ns, "HEARTBEAT"), (t_ns, "SYS_STATUS")]
            sensor = gcs.hil_sensor_encode(t_ns // 1000, 0, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1013.25, 0, 0, 20.0, 0x1FFF).pack(gcs)
            rec.write_raw("/plant/hil", t_ns + 1_000_000, sensor, protocol="mavlink", link="hil", direction="rx")
            expected.append((t_ns + 1_000_000, "HIL_SENSOR"))
        rec.write_raw("/plant/hil", 2_000_000_000, b"\x01\x02garbage", protocol="mavlink", link="hil", direction="rx")
        rec.write_raw("/esc/can", 0, b"\x00" * 8, protocol="can", link="can0", direction="tx", ids={"can_id": 1})
    return expected


def test_tlog_export_is_read_back_by_pymavlink_with_its_timestamps(tmp_path):
    """GIVEN logged MAVLink datagrams WHEN exported as a tlog THEN mavutil reads every packet at its time."""
    expected = _mavlink_flight(tmp_path / "f.mcap")
    log = open_log(tmp_path / "f.mcap")
    assert sum(official_counts(tmp_path / "f.mcap").values()) == 42
    report = export_tlog(log, tmp_path / "f.tlog", topics=["/autopilot/gcs", "/plant/hil"])
    assert report.packets == len(expected) and report.bad_datagrams == 1
    t0_us = start_wall_us(log)
    assert t0_us > 1_600_000_000 * 1_000_000  # a real epoch time, as QGC and MAVProxy expect
    conn = mavutil.mavlink_connection(str(tmp_path / "f.tlog"))
    got = []
    while (msg := conn.recv_match()) is not None:
        got.append((round(msg._timestamp * 1e6) - t0_us, msg.get_type()))
    assert [(t_ns // 1000, name) for t_ns, name in expected] == got


def test_tlog_export_by_cli_and_its_errors(tmp_path, capsys):
    _mavlink_flight(tmp_path / "f.mcap")
    assert main(["log", "export", str(tmp_path / "f.mcap"), "--tlog", str(tmp_path / "all.tlog")]) == 0
    assert "60 MAVLink packets" in capsys.readouterr().err  # /esc/can holds CAN bytes: skipped
    assert main(["log", "export", str(tmp_path / "f.mcap"), "--tlog", str(tmp_path / "x.tlog"), "--topic", "/nope"]) == 2
    assert "no raw MAVLink topic '/nope'" in capsys.readouterr().err
    write_flight(tmp_path / "plain.mcap", seconds=0.1)
    assert main(["log", "export", str(tmp_path / "plain.mcap"), "--tlog", str(tmp_path / "y.tlog"), "--topic", "/plant/truth"]) == 2

