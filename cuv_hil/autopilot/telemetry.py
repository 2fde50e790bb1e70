"""What the autopilot logs (topics in docs/logging.md), kept out of the process loop.

Per control step: the outputs (mode, thrusts, duties), the estimate with the EKF's state
vector and covariance, the navigation snapshot (setpoints, errors, controller outputs);
at 25 Hz the estimate as Foxglove pose and location fix; every mode change and event.
The HIL link's datagrams and messages are logged by a tap (``cuv_hil.log.link_tap``),
stamped for received datagrams with the time of the HIL_SENSOR they carry.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Callable, Sequence

from cuv_hil.autopilot.estimate import NavEstimate
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.log import schemas
from cuv_hil.log.link_tap import MavlinkTap, RecorderLike
from cuv_hil.mavlink import hil

_POSE_EVERY_STEPS = 10  # 25 Hz at the 250 Hz HIL rate
_SCALAR = {"type": ["number", "integer", "string", "boolean", "null"]}
_NUMBER_OR_NULL = {"type": ["number", "null"]}
_MATRIX = {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}

ESTIMATE_SCHEMA = {
    "type": "object",
    "title": "cuv_hil.Estimate",
    "properties": {
        "t_ns": {"type": "integer"},
        "heading_rad": {"type": "number"}, "yaw_rate_rads": {"type": "number"},
        "north_m": {"type": "number"}, "east_m": {"type": "number"},
        "surge_mps": {"type": "number"}, "surge_accel_mps2": {"type": "number"},
        "position_sigma_m": {"type": "number"},
        "depth_m": _NUMBER_OR_NULL, "depth_rate_mps": _NUMBER_OR_NULL,
        # the EKF's state of eq. (25), its variances every step, the whole covariance at 25 Hz;
        # absent for the raw estimator
        "x": {"type": "array", "items": {"type": "number"}},
        "P_diag": {"type": "array", "items": {"type": "number"}},
        "P": _MATRIX,
    },
    "required": ["t_ns", "heading_rad", "north_m", "east_m"],
}
_ESTIMATE_FIELDS = tuple(f.name for f in fields(NavEstimate))
SNAPSHOT_SCHEMA = {
    "type": "object",
    "title": "cuv_hil.NavigationSnapshot",
    "description": "setpoints, errors and controller outputs of the mode being served; keys depend on the mode",
    "additionalProperties": _SCALAR,
}


def hil_sensor_time_ns(msgs: Sequence) -> int | None:
    """The simulated time a datagram brings: that of its (last) HIL_SENSOR."""
    t_ns = None
    for msg in msgs:
        if msg.get_msgId() == hil.ID_HIL_SENSOR:
            t_ns = hil.usec_to_t_ns(msg.time_usec)
    return t_ns


class AutopilotTelemetry:
    def __init__(self, recorder: RecorderLike, origin: GeoOrigin, now: Callable[[], int]) -> None:
        self._rec = recorder
        self._origin = origin
        self._now = now
        self._steps = 0
        recorder.channel("/autopilot/estimate", ESTIMATE_SCHEMA["title"], ESTIMATE_SCHEMA)
        recorder.channel("/autopilot/navigation", SNAPSHOT_SCHEMA["title"], SNAPSHOT_SCHEMA)

    def attach(self, link) -> None:
        link.tap = MavlinkTap(self._rec, "/autopilot/link/hil", "hil", self._now, rx_time=hil_sensor_time_ns)

    def attach_gcs(self, link) -> None:
        link.tap = MavlinkTap(self._rec, "/autopilot/link/gcs", "gcs", self._now)

    def step(self, t_ns: int, mode_name: str, thrust_n: Sequence[float], duty_pct: Sequence[float],
             navigator, snapshot: dict | None) -> None:
        rec = self._rec
        rec.write("/autopilot/output", t_ns, {"mode": mode_name, "thrust_n": thrust_n, "duty_pct": duty_pct})
        estimator = getattr(navigator, "estimator", None)
        estimate = estimator.estimate() if estimator is not None else None
        if estimate is not None:
            record = {name: getattr(estimate, name) for name in _ESTIMATE_FIELDS}
            ekf = getattr(estimator, "filter", None)
            pose_step = self._steps % _POSE_EVERY_STEPS == 0
            if ekf is not None:
                record["x"] = ekf.x.ravel()
                record["P_diag"] = ekf.P.diagonal().copy()
                if pose_step:
                    record["P"] = ekf.P
            rec.write("/autopilot/estimate", t_ns, record)
            if pose_step:
                self._pose(t_ns, estimate)
        if snapshot:
            rec.write("/autopilot/navigation", t_ns, snapshot)
        self._steps += 1

    def _pose(self, t_ns: int, est) -> None:
        depth_m = est.depth_m if est.depth_m is not None else 0.0
        q = hil.quaternion_from_euler(0.0, 0.0, est.heading_rad)  # the EKF estimates heading only
        self._rec.write("/autopilot/pose", t_ns, schemas.pose_in_frame(t_ns, "ned", (est.north_m, est.east_m, depth_m), q),
                        schema_name=schemas.POSE_IN_FRAME)
        lat, lon = ned_to_lat_lon(est.north_m, est.east_m, self._origin)
        var = est.position_sigma_m**2 if math.isfinite(est.position_sigma_m) else 0.0
        self._rec.write(
            "/autopilot/fix", t_ns,
            schemas.location_fix(t_ns, "ned", lat, lon, -depth_m, (var, 0, 0, 0, var, 0, 0, 0, 0),
                                 schemas.COVARIANCE_APPROXIMATED),
            schema_name=schemas.LOCATION_FIX,
        )

    def mode(self, t_ns: int, previous: str, mode: str) -> None:
        self._rec.write("/autopilot/mode", t_ns, {"mode": mode, "previous": previous})

    def event(self, t_ns: int, text: str) -> None:
        self._rec.write("/autopilot/events", t_ns, {"event": text})
