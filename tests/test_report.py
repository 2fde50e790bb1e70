"""cuv-hil report: plots, figures and an HTML page from a flight log; bad files are one-line errors."""

from __future__ import annotations

import json

import pytest

from cuv_hil.analysis.report import figures, read_flight, write_report
from cuv_hil.cli import main
from cuv_hil.config import with_overrides
from cuv_hil.errors import UserError
from cuv_hil.launch import run_single_process
from cuv_hil.log import open_log
from cuv_hil.system import load_run_config

pytestmark = pytest.mark.timeout(120)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    # GIVEN 12 s of the demo profile: dive from 2 s, cruise from 8 s
    log = tmp_path_factory.mktemp("report") / "flight.mcap"
    config = with_overrides(load_run_config(), {"duration_s": 12.0})
    assert run_single_process(config, should_stop=lambda: False, log_path=str(log))["ok"]
    return log


def test_report_writes_every_plot_and_a_page_with_the_flights_figures(flight, tmp_path):
    figs = write_report(flight, tmp_path / "out")
    page = (tmp_path / "out" / "index.html").read_text()
    assert len(figs["plots"]) == 7
    for png in figs["plots"]:
        assert open(png, "rb").read(8) == PNG
        assert f"src='{png.rsplit('/', 1)[1]}'" in page
    # THEN the figures are physical: 12 s, it moved ahead in the cruise, it dived, no failsafe
    assert figs["duration_s"] == pytest.approx(12.0, abs=0.01)
    assert 0.5 < figs["distance_m"] < 12 * 2.0  # m; below 2 m/s, far above the vehicle's speed
    assert figs["max_depth_m"] > 0.05 and figs["failsafes"] == 0
    assert 0 <= figs["position_error_rms_m"] <= figs["position_error_max_m"]
    assert figs["thrust_squared_n2s"] > 0 and figs["thrust_work_j"] > 0
    assert figs["messages_in_log"] == open_log(flight).message_count
    assert "RMS position error" in page and figs["damaged"] is None
    # the run summary's link counters and the log's messages, side by side (single process: one file)
    for side in ("plant", "autopilot"):
        c = figs["mavlink"][side]
        assert c["sent"] == c["logged_sent"] > 0 and c["received"] == c["logged_received"] > 0


def test_position_error_is_estimate_minus_truth(flight):
    data = read_flight(open_log(flight))
    # the estimate and truth at each step are both logged; the error's RMS matches the table's
    import numpy as np
    from cuv_hil.analysis.report import position_error

    err = np.hypot(*position_error(data).T)
    assert figures(data)["position_error_rms_m"] == pytest.approx(float(np.sqrt(np.mean(err**2))))
    assert len(data.est_t_s) == len(data.t_s)  # one estimate per tick in this flight


def test_cli_report_json(flight, tmp_path, capsys):
    assert main(["report", str(flight), "--out", str(tmp_path / "r"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["html"].endswith("index.html")


def test_truncated_log_gives_a_report_of_the_readable_part_then_exit_2(flight, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    data = flight.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert main(["report", str(cut), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "damaged" in err
    assert (tmp_path / "r" / "index.html").exists() and "damaged" in (tmp_path / "r" / "index.html").read_text()


def test_garbage_foreign_and_missing_files_are_one_line_errors(tmp_path, capsys):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    assert main(["report", str(garbage), "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    from cuv_hil.clock import SimClock
    from cuv_hil.log import Recorder

    other = tmp_path / "other.mcap"
    with Recorder(other, metadata={"segment": "x"}, clock=SimClock()) as rec:
        rec.write("/something/else", 0, {"a": 1})
    with pytest.raises(UserError, match="not a cuv-hil flight log"):
        write_report(other, tmp_path / "r2")
    assert main(["report", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "r3")]) == 2
