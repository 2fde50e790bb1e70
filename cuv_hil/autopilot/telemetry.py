"""What the autopilot logs (topics in docs/logging.md), kept out of the process loop.

Per control step: the outputs (mode, thrusts, duties), the estimate with the EKF's state
vector and covariance, the navigation snapshot (setpoints, errors, controller outputs);
at 25 Hz the estimate as Foxglove pose and location fix; every mode change and event.
The HIL link's datagrams and messages are logged by a tap (``cuv_hil.log.link_tap``),
stamped for received datagrams with the time of the HIL_SENSOR they carry.

The per-step records (output, estimate, pose and fix) are *packed* (``cuv_hil.log.packed``):
one ``struct`` pack of their values each, expanded to the same JSON messages after the flight.
The EKF's state and covariance are read as the filter's own floats (``state()``,
``covariance()``), not as arrays: reading ``filter.x`` would make it build arrays each step.

:meth:`AutopilotTelemetry.step` runs in every control step of a logged flight, so it is
written out flat: the mode's name and bytes are kept per mode (``Mode.name`` is an enum
property, ~0.2 us), the estimator's kind is looked at once per estimator object, a None
among the estimate's values is found by the pack refusing it (no scan), and the pose and
fix come from a countdown. What it logs, and in which order, is as before.
"""

from __future__ import annotations

import math
import struct
from dataclasses import fields
from operator import attrgetter
from typing import Callable, Sequence

from cuv_hil.autopilot.estimate import NavEstimate
from cuv_hil.autopilot.modes import Mode
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.log import schemas
from cuv_hil.log.link_tap import MavlinkTap, RecorderLike
from cuv_hil.log.packed import Layout, check_packer, declare_packed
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
_ESTIMATE_VALUES = attrgetter(*_ESTIMATE_FIELDS)
_NAN = float("nan")
_UNSEEN = object()
_NED = b"ned"
_OUTPUT = struct.Struct("<32p6d6d")  # mode, thrust_n, duty_pct
_POSE = struct.Struct("<qq32p7d")  # timestamp, frame_id, position, orientation (x, y, z, w)
_FIX = struct.Struct("<qq32p3d9dq")  # timestamp, frame_id, latitude, longitude, altitude, covariance, its type
SNAPSHOT_SCHEMA = {
    "type": "object",
    "title": "cuv_hil.NavigationSnapshot",
    "description": "setpoints, errors and controller outputs of the mode being served; keys depend on the mode",
    "additionalProperties": _SCALAR,
}


_UNSERVED = (Mode.DISARMED, Mode.MANUAL)  # modes the navigator does not steer: no snapshot
_ID_HIL_SENSOR = hil.ID_HIL_SENSOR


def hil_sensor_time_ns(msgs: Sequence) -> int | None:
    """The simulated time a datagram brings: that of its (last) HIL_SENSOR."""
    # from the end: the plant sends a tick's measurements first and its HIL_SENSOR last
    # (the header's id, and usec_to_t_ns inlined: this runs on every received datagram)
    for msg in reversed(msgs):
        if msg._header.msgId == _ID_HIL_SENSOR:
            return msg.time_usec * 1000
    return None


class AutopilotTelemetry:
    def __init__(self, recorder: RecorderLike, origin: GeoOrigin, now: Callable[[], int]) -> None:
        self._rec = recorder
        self._origin = origin
        self._now = now
        self._pose_in = 0  # steps until the next pose and fix (the first step has them)
        self._append_many = recorder.append_many
        self._mode: Mode | None = None  # the mode of the last step, and of it:
        self._mode_name = ""
        self._mode_bytes = b""
        self._served = False  # the navigator steers in it: its snapshot is logged
        self._output_id: int | None = None
        self._estimate: tuple | None = None  # (channel id, packers: base, with x and P_diag, with P too, n)
        self._estimator: object = _UNSEEN  # the estimator last seen, and whether its filter has floats:
        self._ekf_floats = False
        self._pose_id: int | None = None
        self._fix_id: int | None = None
        recorder.channel("/autopilot/navigation", SNAPSHOT_SCHEMA["title"], SNAPSHOT_SCHEMA)

    def attach(self, link) -> None:
        link.tap = MavlinkTap(self._rec, "/autopilot/link/hil", "hil", self._now, rx_time=hil_sensor_time_ns)

    def attach_gcs(self, link) -> None:
        link.tap = MavlinkTap(self._rec, "/autopilot/link/gcs", "gcs", self._now)

    def step(self, t_ns: int, mode: Mode, thrust_n: Sequence[float], duty_pct: Sequence[float], navigator) -> None:
        """A control step's records: the outputs in ``mode``, the estimate (pose and fix at 25 Hz),
        and in a mode the navigator steers its snapshot (``navigator.last_snapshot``)."""
        if mode is not self._mode:
            self._mode, self._served = mode, mode not in _UNSERVED
            self._mode_name = mode.name
            self._mode_bytes = self._mode_name.encode()
        data = _OUTPUT.pack(self._mode_bytes, *thrust_n, *duty_pct)
        if self._output_id is None:
            self._output_id = declare_packed(self._rec, "/autopilot/output",
                                             {"mode": self._mode_name, "thrust_n": thrust_n, "duty_pct": duty_pct}, data)
        records = [(self._output_id, t_ns, data, 0)]  # the step's records, appended at once
        pose_step = self._pose_in == 0
        self._pose_in = _POSE_EVERY_STEPS - 1 if pose_step else self._pose_in - 1
        estimator = getattr(navigator, "estimator", None)
        estimate = estimator.estimate() if estimator is not None else None
        if estimate is not None:
            if estimator is not self._estimator:
                self._estimator = estimator
                self._ekf_floats = hasattr(getattr(estimator, "filter", None), "covariance")
            if self._ekf_floats:  # the filter's own floats: no arrays built
                ekf = estimator.filter
                x, p = ekf.state(), ekf.covariance()
            else:
                ekf = getattr(estimator, "filter", None)
                x, p = (None, None) if ekf is None else (ekf.x.ravel().tolist(), ekf.P.ravel().tolist())
            known = self._estimate
            if known is None:
                known = self._estimate = self._declare_estimate(t_ns, estimate, x, p)
            channel_id, base, with_x, with_all, n = known
            if x is None:
                packer, tail = base, ()
            elif pose_step:  # the whole covariance at 25 Hz
                packer, tail = with_all, x + p[:: n + 1] + p
            else:
                packer, tail = with_x, x + p[:: n + 1]
            values = _ESTIMATE_VALUES(estimate)
            try:
                data = packer.pack(*values, *tail)
            except struct.error:  # a None (no depth estimate): JSON null, as orjson writes NaN
                data = packer.pack(*[_NAN if v is None else v for v in values], *tail)
            records.append((channel_id, t_ns, data, 0))
            if pose_step:
                records += self._pose(t_ns, estimate)
        self._append_many(records)
        if self._served:
            snapshot = getattr(navigator, "last_snapshot", None)
            if snapshot:
                self._rec.write("/autopilot/navigation", t_ns, snapshot)

    def _declare_estimate(self, t_ns: int, estimate: NavEstimate, x, p) -> tuple:
        """The estimate's packed channel (its schema as declared), with a layout per shape the
        record takes: without a filter, with the filter's state and variances, and with its
        covariance too; checked against the message this step would have written."""
        n = len(x) if x is not None else 0
        base = [(name, "q" if name == "t_ns" else "d", 0) for name in _ESTIMATE_FIELDS]
        layouts = [Layout(base)]
        if n:
            layouts += [Layout(base + [("x", "d", n), ("P_diag", "d", n)]),
                        Layout(base + [("x", "d", n), ("P_diag", "d", n), ("P", "d", [n, n])])]
        channel_id = self._rec.packed_channel("/autopilot/estimate", ESTIMATE_SCHEMA["title"], ESTIMATE_SCHEMA, layouts)
        structs = [layout.struct for layout in layouts] + [None, None]
        message = {name: getattr(estimate, name) for name in _ESTIMATE_FIELDS}
        values = tuple(_NAN if v is None else v for v in message.values())
        if n:
            message["x"], message["P_diag"] = list(x), list(p[:: n + 1])
            check_packer("/autopilot/estimate", layouts[1], message, structs[1].pack(*values, *x, *p[:: n + 1]))
        else:
            check_packer("/autopilot/estimate", layouts[0], message, structs[0].pack(*values))
        return channel_id, structs[0], structs[1], structs[2], n

    def _pose(self, t_ns: int, est) -> list[tuple[int, int, bytes, int]]:
        depth_m = est.depth_m if est.depth_m is not None else 0.0
        q = hil.quaternion_from_euler(0.0, 0.0, est.heading_rad)  # the EKF estimates heading only
        sec, nsec = divmod(t_ns, 1_000_000_000)
        data = _POSE.pack(sec, nsec, _NED, est.north_m, est.east_m, depth_m, q[1], q[2], q[3], q[0])
        if self._pose_id is None:
            self._pose_id = declare_packed(
                self._rec, "/autopilot/pose", schemas.pose_in_frame(t_ns, "ned", (est.north_m, est.east_m, depth_m), q),
                data, schema_name=schemas.POSE_IN_FRAME)
        pose = (self._pose_id, t_ns, data, 0)
        lat, lon = ned_to_lat_lon(est.north_m, est.east_m, self._origin)
        var = est.position_sigma_m**2 if math.isfinite(est.position_sigma_m) else 0.0
        data = _FIX.pack(sec, nsec, _NED, lat, lon, -depth_m, var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 0.0,
                         schemas.COVARIANCE_APPROXIMATED)
        if self._fix_id is None:
            self._fix_id = declare_packed(
                self._rec, "/autopilot/fix",
                schemas.location_fix(t_ns, "ned", lat, lon, -depth_m, (var, 0, 0, 0, var, 0, 0, 0, 0),
                                     schemas.COVARIANCE_APPROXIMATED),
                data, schema_name=schemas.LOCATION_FIX)
        return [pose, (self._fix_id, t_ns, data, 0)]

    def mode(self, t_ns: int, previous: str, mode: str) -> None:
        self._rec.write("/autopilot/mode", t_ns, {"mode": mode, "previous": previous})

    def event(self, t_ns: int, text: str) -> None:
        self._rec.write("/autopilot/events", t_ns, {"event": text})
