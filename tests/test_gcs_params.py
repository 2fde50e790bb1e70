"""The parameter protocol: list, read by index and by name, set with echo, refusals,
persistence across a restart, a corrupt file, pacing."""

from __future__ import annotations

import json
import math

import pytest
from gcs_support import Client, SimpleStore, SimpleVehicle, default_defs, gcs_params, running, vehicle_and_client

from cuv_hil.autopilot.modes import Mode
from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.params import ParameterService, ParamFile
from cuv_hil.mavlink.gcs.server import GcsServer
from cuv_hil.mavlink.gcs.vehicle import ParamDef

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def _fetch_all(client: Client, count: int) -> dict[int, object]:
    client.conn.mav.param_request_list_send(1, 1)
    got: dict[int, object] = {}
    while len(got) < count:
        msg = client.recv("PARAM_VALUE")
        assert msg is not None, f"only {len(got)} of {count} parameters arrived"
        got[msg.param_index] = msg
    return got


def _set(client: Client, name: str, value: float):
    client.conn.mav.param_set_send(1, 1, name.encode(), value, REAL32)
    return client.recv("PARAM_VALUE", cond=lambda m: m.param_id == name)


def test_list_has_every_parameter_once_real32_with_stable_count_and_index():
    with vehicle_and_client(n_params=30) as (_v, store, client, _srv):
        first = _fetch_all(client, 30)
        assert sorted(first) == list(range(30))
        assert {m.param_count for m in first.values()} == {30}
        assert {m.param_type for m in first.values()} == {REAL32}
        assert [first[i].param_id for i in range(30)] == [d.name for d in store.definitions()]
        again = _fetch_all(client, 30)  # a second list: same order, same count
        assert [again[i].param_id for i in range(30)] == [first[i].param_id for i in range(30)]


def test_read_by_index_and_by_name():
    with vehicle_and_client() as (_v, _store, client, server):
        client.conn.mav.param_request_read_send(1, 1, b"", 2)
        by_index = client.recv("PARAM_VALUE")
        assert (by_index.param_id, by_index.param_index) == ("HDG_KP", 2)
        client.conn.mav.param_request_read_send(1, 1, b"WP_RADIUS_M", -1)
        by_name = client.recv("PARAM_VALUE")
        assert (by_name.param_id, by_name.param_index, by_name.param_value) == ("WP_RADIUS_M", 5, 1.0)
        client.conn.mav.param_request_read_send(1, 1, b"NO_SUCH", -1)
        client.conn.mav.param_request_read_send(1, 1, b"", 99)
        assert client.recv("PARAM_VALUE", timeout_s=0.3) is None
        assert server.parameters.unknown_requests == 2


def test_set_is_echoed_and_refusals_echo_the_unchanged_value_with_a_reason():
    with vehicle_and_client() as (vehicle, store, client, server):
        ok = _set(client, "DEPTH_KP", 3.5)
        assert ok.param_value == 3.5 and store.values["DEPTH_KP"] == 3.5 and ok.param_index == 0
        # out of range: unchanged, explained
        refused = _set(client, "DEPTH_KP", 500.0)
        assert refused.param_value == 3.5 and store.values["DEPTH_KP"] == 3.5
        assert "outside" in client.recv("STATUSTEXT", cond=lambda m: "DEPTH_KP" in m.text).text
        # not a number
        assert _set(client, "DEPTH_KP", math.nan).param_value == 3.5
        # refused by the store (EKF tuning locked while armed)
        vehicle.mode = Mode.MANUAL
        assert _set(client, "EKF_Q_POS", 0.5).param_value == pytest.approx(0.01)
        assert "locked while armed" in client.recv("STATUSTEXT", cond=lambda m: "EKF_Q_POS" in m.text).text
        assert server.parameters.refused_sets == 3
        # an unknown name: no value to echo, a warning
        client.conn.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, REAL32)
        assert "No parameter NO_SUCH" in client.recv("STATUSTEXT", cond=lambda m: "NO_SUCH" in m.text).text


def test_values_persist_across_a_restart(tmp_path):
    path = tmp_path / "params.json"
    vehicle = SimpleVehicle()
    client = Client()
    try:
        server = GcsServer(gcs_params(client.port, **{"params.file": str(path)}), vehicle, SimpleStore(vehicle, default_defs()))
        with running(server):
            client.connect()
            assert _set(client, "HDG_KP", 4.25).param_value == 4.25
        assert json.loads(path.read_text())["HDG_KP"] == 4.25
        # WHEN the vehicle restarts with a fresh store THEN the persisted value is back
        store = SimpleStore(vehicle, default_defs())
        server = GcsServer(gcs_params(client.port, **{"params.file": str(path)}), vehicle, store)
        with running(server):
            client.drain(0.2)  # hear the new server, so the client knows its (new) address
            client.conn.mav.param_request_read_send(1, 1, b"HDG_KP", -1)
            assert client.recv("PARAM_VALUE").param_value == 4.25
        assert store.values["HDG_KP"] == 4.25
    finally:
        client.close()


@pytest.mark.parametrize(
    "content, match",
    [
        ("{not json", "corrupt"),
        ("[1, 2]", "JSON object"),
        ('{"HDG_KP": "fast"}', "finite number"),
        ('{"HDG_KP": 1e9}', "outside"),
    ],
)
def test_a_corrupt_parameter_file_stops_the_start_with_one_line(tmp_path, content, match):
    path = tmp_path / "params.json"
    path.write_text(content)
    vehicle = SimpleVehicle()
    with pytest.raises(ConfigError, match=match) as err:
        ParameterService(SimpleStore(vehicle, default_defs()), ParamFile(path), send_rate_hz=1000, burst=5)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_unknown_names_in_the_file_are_skipped_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    path.write_text('{"OLD_GAIN": 3.0, "HDG_KP": 2.5}')
    store = SimpleStore(SimpleVehicle(), default_defs())
    service = ParameterService(store, ParamFile(path), send_rate_hz=1000, burst=5)
    texts = [m.text for m in service.poll(0) if m.get_type() == "STATUSTEXT"]
    assert texts == ["params.json: unknown parameter OLD_GAIN ignored"] and store.values["HDG_KP"] == 2.5


def test_bad_definitions_are_refused():
    store = SimpleStore(SimpleVehicle(), [ParamDef("A_NAME_LONGER_THAN_16", 0.0, 0.0, 1.0)])
    with pytest.raises(ConfigError, match="1..16 characters"):
        ParameterService(store, None, send_rate_hz=1000, burst=5)


def test_a_list_is_paced_by_rate_and_burst():
    # GIVEN 50 parameters, 1000/s, bursts of 10, polled every 1 ms of simulated time
    store = SimpleStore(SimpleVehicle(), default_defs(50))
    service = ParameterService(store, None, send_rate_hz=1000.0, burst=10)
    req = mavlink.MAVLink_param_request_list_message(1, 1)
    service.handle(req, 0)
    per_poll = [len(service.poll(t * 1_000_000)) for t in range(60)]
    # THEN a first burst of 10, then one per millisecond, never more than the burst
    assert per_poll[0] == 10 and max(per_poll) == 10 and set(per_poll[1:41]) == {1} and sum(per_poll) == 50
