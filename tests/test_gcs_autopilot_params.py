"""The autopilot's parameters on the GCS link: the list (names, bounds from the config's Field
constraints, all REAL32), a set that retunes the live Navigator and EKF, refused sets that
echo the old value, and persistence across a restart. The loop runs in the test's process."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
from gcs_loop import station, statustext

from cuv_hil.autopilot.ekf import process_jacobian
from cuv_hil.autopilot.param_store import FLT_MAX, PARAMETERS
from cuv_hil.mavlink.gcs.dialect import mavlink


def _values(msgs, name=None):
    return [m for m in msgs if m.get_type() == "PARAM_VALUE" and (name is None or m.param_id == name)]


def _set(s, name: str, value: float):
    msgs = s.exchange(lambda: s.conn.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
    (answer,) = _values(msgs, name)
    return answer.param_value, statustext(msgs)


def test_the_parameter_list_is_the_config_with_its_bounds():
    with station() as s:
        defs = {d.name: d for d in s.loop.store.definitions()}
        assert len(defs) == len(PARAMETERS) + 1 and all(1 <= len(n) <= 16 for n in defs)
        # bounds come from the pydantic Field constraints
        assert (defs["SURGE_KP"].min, defs["SURGE_KP"].max) == (0.0, FLT_MAX)  # ge=0
        assert defs["EKF_HDG_SIG"].min == 0.0  # gt=0: the bound itself is refused on set
        assert (defs["FS_GCS_ACTION"].min, defs["FS_GCS_ACTION"].max) == (0.0, 1.0)
        assert all(d.description for d in defs.values())
        # the whole list over the link: each once, REAL32, the config's values
        msgs = s.exchange(lambda: s.conn.mav.param_request_list_send(1, 1), 0.5)
        got = {m.param_id: m for m in _values(msgs)}
        assert got.keys() == defs.keys()
        assert {m.param_type for m in got.values()} == {mavlink.MAV_PARAM_TYPE_REAL32}
        assert {m.param_count for m in got.values()} == {len(defs)}
        nav = s.loop.config.autopilot.navigation
        assert math.isclose(got["SURGE_KP"].param_value, nav.control.surge.kp)
        assert math.isclose(got["EKF_Q_X"].param_value, nav.ekf.process_noise_diag[2], rel_tol=1e-6)
        assert got["FS_GCS_ACTION"].param_value == 1.0  # surface


def test_a_set_retunes_the_live_navigator_and_refusals_echo_the_old_value():
    with station() as s:
        value, _ = _set(s, "SURGE_KP", 25.0)
        assert value == 25.0
        assert s.loop.process.navigator.params.control.surge.kp == 25.0
        assert s.loop.process.params.navigation.control.surge.kp == 25.0
        # out of the Field's bounds: refused by the parameter service, old value echoed
        value, texts = _set(s, "SURGE_KP", -1.0)
        assert value == 25.0 and "outside" in texts
        # at a strict bound (gt=0): refused by the config's own validation, with its reason
        old = s.loop.config.autopilot.navigation.ekf.channels.heading.sigma
        value, texts = _set(s, "EKF_HDG_SIG", 0.0)
        assert math.isclose(value, old, rel_tol=1e-6) and "must be > 0" in texts
        # the failsafe action is 0 or 1, nothing between
        value, texts = _set(s, "FS_GCS_ACTION", 0.5)
        assert value == 1.0 and "0 (continue) or 1 (surface)" in texts
        value, _ = _set(s, "FS_GCS_ACTION", 0.0)
        assert value == 0.0 and s.loop.process.params.gcs_loss_action == "continue"


def test_an_ekf_noise_set_changes_the_filters_next_covariance_step():
    with station() as s:
        s.run(1.0)
        ekf = s.loop.process.navigator.estimator.filter
        period = s.loop.config.autopilot.navigation.ekf.process_noise_period_s
        dt = 0.004

        def q_added() -> np.ndarray:
            """What one prediction of dt adds to P beyond F P F^T: Q (on a copy of the live filter)."""
            f = copy.deepcopy(ekf)
            F = process_jacobian(f.x, dt)
            before = F @ f.P @ F.T
            f.propagate(dt)
            return f.P - before

        assert math.isclose(q_added()[2, 2], 1e-3 * dt / period, rel_tol=1e-6)  # ekf_paper.yaml
        x_before = ekf.x.copy()
        value, _ = _set(s, "EKF_Q_X", 0.25)
        assert value == 0.25
        assert math.isclose(q_added()[2, 2], 0.25 * dt / period, rel_tol=1e-6)
        assert math.isclose(q_added()[3, 3], 1e-3 * dt / period, rel_tol=1e-6)  # the others unchanged
        # the filter kept its state: retuned, not rebuilt
        assert s.loop.process.navigator.estimator.filter is ekf
        assert np.all(np.isfinite(ekf.x)) and ekf.x.shape == x_before.shape


def test_parameters_survive_a_restart(tmp_path):
    path = tmp_path / "params.json"
    with station(**{"autopilot.gcs.params.file": str(path)}) as s:
        _set(s, "DEPTH_KP", 75.0)
        _set(s, "EKF_POS_SIG", 0.5)
        _set(s, "DEPTH_KP", -3.0)  # refused: not persisted
    saved = json.loads(path.read_text())
    assert saved["DEPTH_KP"] == 75.0 and saved["EKF_POS_SIG"] == 0.5
    with station(**{"autopilot.gcs.params.file": str(path)}) as s:
        assert s.loop.store.get("DEPTH_KP") == 75.0
        nav = s.loop.process.navigator
        assert nav.params.control.depth.kp == 75.0 and nav.estimator._channels["position"].params.sigma == 0.5
        msgs = s.exchange(lambda: s.conn.mav.param_request_read_send(1, 1, b"DEPTH_KP", -1))
        assert _values(msgs, "DEPTH_KP")[0].param_value == 75.0


def test_a_qgroundcontrol_like_connect_to_the_real_autopilot_needs_no_retry():
    from cuv_hil.analysis.benchmarks.gcs import connect_autopilot_once

    report, count = connect_autopilot_once(n_items=5)
    assert count == len(PARAMETERS) + 1 and len(report.params) == count
    assert len(report.mission) == 5 and report.retries == 0
