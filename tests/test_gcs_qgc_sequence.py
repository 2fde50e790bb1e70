"""QGroundControl's first minute, step by step, over real UDP: heartbeat ->
AUTOPILOT_VERSION -> PROTOCOL_VERSION -> AVAILABLE_MODES / component metadata ->
parameter list -> mission -> fence -> rally, with QGroundControl's timeouts; no step
may need a retry."""

from __future__ import annotations

import math

from gcs_support import SimpleStore, SimpleVehicle, default_defs, gcs_params, running

from cuv_hil.analysis.benchmarks.gcs import QgcLikeClient, mission_items
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.server import GcsServer


def test_qgroundcontrol_like_connect_needs_no_retry():
    # GIVEN a vehicle with 40 parameters and a 12-item mission
    vehicle = SimpleVehicle()
    store = SimpleStore(vehicle, default_defs(40))
    client = QgcLikeClient()
    try:
        server = GcsServer(gcs_params(client.port), vehicle, store)
        with running(server):
            client.await_vehicle()
            assert client.upload(mission_items(12)) == mavlink.MAV_MISSION_ACCEPTED
            client.drain()
            # WHEN a QGroundControl-like client connects
            report = client.connect()
        # THEN every step finished without a single retry
        assert [s.name for s in report.steps] == [
            "heartbeat", "AUTOPILOT_VERSION", "PROTOCOL_VERSION", "modes+metadata",
            "parameters", "mission", "fence", "rally",
        ]  # fmt: skip
        assert {s.name: s.retries for s in report.steps} == {s.name: 0 for s in report.steps}
        # AND it learned what QGroundControl needs
        assert report.protocol_version == 200
        assert report.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert not report.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        assert report.params.keys() == store.values.keys()
        assert all(math.isclose(report.params[k], v, rel_tol=1e-6) for k, v in store.values.items())  # float32
        assert [m.seq for m in report.mission] == list(range(12))
        assert report.counts == {0: 12, 1: 0, 2: 0}
        assert server.missions.counters.rerequests == 0 and server.link.counters.bad == 0
    finally:
        client.close()


def test_the_benchmark_runs_end_to_end_and_reports_complete_transfers():
    from argparse import Namespace

    from cuv_hil.analysis.benchmarks import gcs

    rows = {r.name: r for r in gcs.run(Namespace(params=8, items=3, runs=1), lambda text: None)}
    assert rows["retries needed (all runs)"].value == 0
    assert rows["every run got all params and items"].ok is True
