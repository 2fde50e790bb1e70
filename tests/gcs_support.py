"""Support for the GCS tests: a small real vehicle and parameter store behind the
GCS interfaces, a pymavlink ground-station client over UDP loopback, and a server
running in a bounded background thread."""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import cuv_hil.mavlink  # noqa: F401  (MAVLINK20 before mavutil)
from cuv_hil.autopilot.modes import Mode
from cuv_hil.clock import MonotonicClock
from cuv_hil.config import with_overrides
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.gcs_params import GcsParams
from cuv_hil.mavlink.gcs.server import GcsServer
from cuv_hil.mavlink.gcs.vehicle import (
    Attitude,
    Battery,
    GeoTarget,
    ManualInput,
    MissionItem,
    ModeInfo,
    Outcome,
    ParamDef,
    PositionEstimate,
    VehicleSnapshot,
)
from pymavlink import mavutil

assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "2.0", "the GCS tests speak MAVLink 2"

HIL_TIMEOUT_NS = 1_000_000_000


@dataclass
class SimpleVehicle:
    """A vehicle state with the autopilot's mode rules in miniature (armed = not DISARMED)."""

    mode: Mode = Mode.DISARMED
    estimator_healthy: bool = True
    hil_seen_ns: int | None = 0  # last HIL sensor message; None = never
    failsafe: str | None = None
    mission: tuple[MissionItem, ...] = ()
    mission_seq: int = 0
    reached: list[int] = field(default_factory=list)
    position: PositionEstimate = PositionEstimate(10.0, -5.0, 2.0, 0.5, 0.0, 0.1)
    target: GeoTarget | None = None
    speed_mps: float = 0.5
    manual: list[ManualInput] = field(default_factory=list)
    gcs_alive: bool = False
    hil_timeout_ns: int = HIL_TIMEOUT_NS

    def modes(self) -> Sequence[ModeInfo]:
        return [ModeInfo(m.name, int(m)) for m in Mode]

    def snapshot(self, now_ns: int) -> VehicleSnapshot:
        return VehicleSnapshot(
            armed=self.mode is not Mode.DISARMED,
            custom_mode=int(self.mode),
            estimator_healthy=self.estimator_healthy,
            failsafe=self.failsafe,
            position=self.position,
            attitude=Attitude(0.01, -0.02, math.radians(90.0), 0.0, 0.0, 0.05),
            speed_through_water_mps=0.4,
            throttle_pct=20,
            battery=Battery(15.8, 3.2, 87, 120.0),
            servo_pwm_us=(1500, 1520, 1480, 1500, 1500, 1500),
            mission_seq=self.mission_seq,
        )

    def _hil_alive(self, now_ns: int) -> bool:
        return self.hil_seen_ns is not None and now_ns - self.hil_seen_ns <= self.hil_timeout_ns

    def arm(self, force: bool, now_ns: int) -> Outcome:
        if self.mode is not Mode.DISARMED:
            return True, ""
        if not force:
            if not self.estimator_healthy:
                return False, "estimator not healthy"
            if not self._hil_alive(now_ns):
                return False, "HIL link silent"
        self.mode = Mode.MANUAL
        return True, ""

    def disarm(self, force: bool, now_ns: int) -> Outcome:
        self.mode = Mode.DISARMED
        return True, ""

    def set_mode(self, custom_mode: int, now_ns: int) -> Outcome:
        mode = Mode(custom_mode)
        if mode is Mode.DISARMED:
            return self.disarm(False, now_ns)
        if self.mode is Mode.DISARMED:
            return False, "arm first"
        if mode is Mode.AUTO and not self.mission:
            return False, "no mission loaded"
        self.mode = mode
        return True, ""

    def set_mission(self, items: tuple[MissionItem, ...]) -> Outcome:
        if self.mode is Mode.AUTO:
            return False, "mission running"
        self.mission = items
        self.mission_seq = 0
        return True, ""

    def start_mission(self, first_seq: int, last_seq: int, now_ns: int) -> Outcome:
        if not self.mission:
            return False, "no mission loaded"
        if self.mode is Mode.DISARMED:
            return False, "arm first"
        self.mode = Mode.AUTO
        self.mission_seq = first_seq
        return True, ""

    def set_current_item(self, seq: int) -> Outcome:
        if not 0 <= seq < len(self.mission):
            return False, f"no item {seq}"
        self.mission_seq = seq
        return True, ""

    def return_to_launch(self, now_ns: int) -> Outcome:
        if self.mode is Mode.DISARMED:
            return False, "not armed"
        self.mode = Mode.SURFACE
        return True, ""

    def reposition(self, target: GeoTarget, speed_mps: float | None, now_ns: int) -> Outcome:
        if self.mode is Mode.DISARMED:
            return False, "not armed"
        self.target = target
        self.speed_mps = speed_mps if speed_mps is not None else self.speed_mps
        self.mode = Mode.POSITION_HOLD
        return True, ""

    def change_speed(self, speed_mps: float | None) -> Outcome:
        if speed_mps is not None and speed_mps > 2.0:
            return False, "faster than 2 m/s"
        self.speed_mps = speed_mps
        return True, ""

    def manual_control(self, manual: ManualInput, now_ns: int) -> None:
        self.manual.append(manual)

    def reach(self, seq: int) -> None:
        """The guidance reached item ``seq``: report it and move on."""
        self.reached.append(seq)
        self.mission_seq = min(seq + 1, max(len(self.mission) - 1, 0))

    def take_reached_items(self) -> Sequence[int]:
        out, self.reached = self.reached, []
        return out

    def gcs_link(self, alive: bool, now_ns: int) -> None:
        self.gcs_alive = alive
        if not alive and self.mode is not Mode.DISARMED:
            self.failsafe = "GCS lost"
            self.mode = Mode.SURFACE


def default_defs(n: int = 12) -> list[ParamDef]:
    base = [
        ParamDef("DEPTH_KP", 2.0, 0.0, 50.0, "depth proportional gain"),
        ParamDef("DEPTH_KI", 0.1, 0.0, 10.0, "depth integral gain"),
        ParamDef("HDG_KP", 1.5, 0.0, 20.0, "heading gain"),
        ParamDef("EKF_Q_POS", 0.01, 1e-6, 10.0, "EKF position process noise"),
        ParamDef("FS_GCS_TIMEOUT", 5.0, 1.0, 60.0, "GCS loss failsafe after (s)"),
        ParamDef("WP_RADIUS_M", 1.0, 0.1, 20.0, "waypoint acceptance radius"),
    ]
    extra = [ParamDef(f"TUNE_{i:02d}", float(i), -100.0, 100.0, "spare tuning value") for i in range(max(0, n - len(base)))]
    return (base + extra)[:n]


class SimpleStore:
    """Values in a dict; EKF_* parameters are locked while armed (the store's own rule)."""

    def __init__(self, vehicle: SimpleVehicle, defs: list[ParamDef]) -> None:
        self._vehicle = vehicle
        self._defs = defs
        self.values = {d.name: d.default for d in defs}

    def definitions(self) -> Sequence[ParamDef]:
        return self._defs

    def get(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value: float) -> Outcome:
        if name.startswith("EKF_") and self._vehicle.mode is not Mode.DISARMED:
            return False, "locked while armed"
        self.values[name] = value
        return True, ""


class Client:
    """A pymavlink ground station on 127.0.0.1 (system 255, component 190)."""

    def __init__(self, system: int = 255, component: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=system, source_component=component, robust_parsing=True
        )
        self.port = self.conn.port.getsockname()[1]

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.conn.mav.send(msg)

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, kind: str | list[str], timeout_s: float = 2.0, cond=None):
        """The next message of ``kind`` (optionally satisfying ``cond``), or None at the timeout."""
        end = time.monotonic() + timeout_s
        kinds = [kind] if isinstance(kind, str) else kind
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=kinds, blocking=True, timeout=min(left, 0.05))
            if msg is not None and (cond is None or cond(msg)):
                return msg

    def connect(self, timeout_s: float = 3.0):
        hb = self.recv("HEARTBEAT", timeout_s)
        assert hb is not None, "no heartbeat from the vehicle"
        self.heartbeat()
        return hb

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = list(params) + [math.nan] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, confirmation, *p)

    def ack(self, command: int, timeout_s: float = 2.0):
        return self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)

    def drain(self, duration_s: float = 0.05) -> list:
        out = []
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            m = self.conn.recv_match(blocking=True, timeout=0.01)
            if m is not None:
                out.append(m)
        return out

    def close(self) -> None:
        self.conn.close()


def gcs_params(port: int, **overrides) -> GcsParams:
    return with_overrides(GcsParams(), {"connection": f"udpout:127.0.0.1:{port}", **overrides})


@contextlib.contextmanager
def running(server: GcsServer, lifetime_s: float = 30.0) -> Iterator[GcsServer]:
    """The server in a background thread with a real clock; stops on exit or after ``lifetime_s``."""
    clock = MonotonicClock()
    stop = threading.Event()
    thread = threading.Thread(
        target=server.run, args=(clock,), kwargs={"until_ns": int(lifetime_s * 1e9), "stop": stop}, daemon=True
    )
    thread.start()
    try:
        yield server
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()
        assert not thread.is_alive()
        assert server.counters.handler_errors == 0, "a GCS service raised (see the log)"


@contextlib.contextmanager
def vehicle_and_client(n_params: int = 12, **overrides) -> Iterator[tuple[SimpleVehicle, SimpleStore, Client, GcsServer]]:
    vehicle = SimpleVehicle()
    store = SimpleStore(vehicle, default_defs(n_params))
    client = Client()
    server = GcsServer(gcs_params(client.port, **overrides), vehicle, store)
    try:
        with running(server):
            client.connect()
            yield vehicle, store, client, server
    finally:
        client.close()
