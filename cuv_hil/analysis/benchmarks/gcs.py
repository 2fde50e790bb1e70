"""GCS link: how fast a QGroundControl-like client gets from the first heartbeat to a
complete parameter list and mission download (target: under 1 s on loopback).

The client follows QGroundControl's connect sequence (its ``InitialConnectStateMachine``
then ``ParameterManager`` and ``PlanManager``) with QGroundControl's timeouts, and
counts every retry it needed: a healthy link needs none.
"""

from __future__ import annotations

import argparse
import math
import statistics
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from typing import Callable, Sequence

from cuv_hil.analysis.benchmarks import Progress, Row
from cuv_hil.autopilot.modes import Mode
from cuv_hil.clock import MonotonicClock
from cuv_hil.config import with_overrides
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.gcs_params import GcsParams
from cuv_hil.mavlink.gcs.server import GcsServer
from cuv_hil.mavlink.gcs.vehicle import GeoTarget, ManualInput, MissionItem, ModeInfo, Outcome, ParamDef, VehicleSnapshot
from pymavlink import mavutil

HELP = "QGroundControl-like connect: heartbeat -> full parameter list + mission download (target < 1 s)"

COMMAND_TIMEOUT_S = 3.0  # QGC: 3 s ack timeout, 3 retries
COMMAND_RETRIES = 3
PARAM_LIST_TIMEOUT_S = 5.0  # QGC re-requests the list after 5 s, then missing indices
MISSION_TIMEOUT_S = 1.5  # QGC PlanManager: 1500 ms for count/ack, 250 ms per item, 5 retries
MISSION_ITEM_TIMEOUT_S = 0.25
MISSION_RETRIES = 5
OPTIONAL_MESSAGES = (mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 397)  # 397: COMPONENT_METADATA


@dataclass
class Step:
    name: str
    seconds: float
    retries: int


@dataclass
class ConnectReport:
    steps: list[Step] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    mission: list = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)  # mission_type -> items reported
    protocol_version: int = 0
    capabilities: int = 0

    @property
    def retries(self) -> int:
        return sum(s.retries for s in self.steps)

    @property
    def total_s(self) -> float:
        return sum(s.seconds for s in self.steps)


class StepFailed(RuntimeError):
    pass


class QgcLikeClient:
    """A pymavlink ground station (system 255, component 190) on 127.0.0.1 that connects
    to a vehicle the way QGroundControl does."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190, robust_parsing=True
        )
        self.port: int = self.conn.port.getsockname()[1]
        self._last_hb = 0.0

    def close(self) -> None:
        self.conn.close()

    # --------------------------------------------------------------- plumbing

    def _heartbeat_due(self) -> None:
        now = time.monotonic()
        if now - self._last_hb >= 1.0:
            self._last_hb = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _await(self, kinds: Sequence[str], timeout_s: float, cond=lambda m: True):
        end = time.monotonic() + timeout_s
        while True:
            self._heartbeat_due()
            left = end - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=list(kinds), blocking=True, timeout=min(left, 0.02))
            if msg is not None and msg.get_srcComponent() == 1 and cond(msg):
                return msg

    def _command(self, command: int, *params: float) -> tuple[int, int]:
        """Send with QGC's retries; returns (result, retries)."""
        p = list(params) + [math.nan] * (7 - len(params))
        for attempt in range(COMMAND_RETRIES + 1):
            self.conn.mav.command_long_send(1, 1, command, attempt, *p)
            ack = self._await(["COMMAND_ACK"], COMMAND_TIMEOUT_S, lambda m: m.command == command)
            if ack is not None:
                if (ack.target_system, ack.target_component) != (255, 190):
                    raise StepFailed(f"COMMAND_ACK for {command} addressed to {ack.target_system}/{ack.target_component}")
                return ack.result, attempt
        raise StepFailed(f"no COMMAND_ACK for command {command}")

    def _timed(self, report: ConnectReport, name: str, fn) -> None:
        t0 = time.perf_counter()
        retries = fn()
        report.steps.append(Step(name, time.perf_counter() - t0, retries))

    # ------------------------------------------------------------- the steps

    def connect(self) -> ConnectReport:
        report = ConnectReport()
        self._timed(report, "heartbeat", self._wait_heartbeat)
        self._timed(report, "AUTOPILOT_VERSION", lambda: self._request(148, "AUTOPILOT_VERSION", report))
        self._timed(report, "PROTOCOL_VERSION", lambda: self._request(300, "PROTOCOL_VERSION", report))
        self._timed(report, "modes+metadata", self._optional)
        self._timed(report, "parameters", lambda: self._params(report))
        for name, kind in (("mission", 0), ("fence", 1), ("rally", 2)):
            self._timed(report, name, lambda kind=kind: self._download(kind, report))
        return report

    def _wait_heartbeat(self) -> int:
        if self._await(["HEARTBEAT"], 5.0, lambda m: m.type != mavlink.MAV_TYPE_GCS) is None:
            raise StepFailed("no vehicle heartbeat")
        return 0

    def _request(self, msg_id: int, name: str, report: ConnectReport) -> int:
        retries = 0
        for _ in range(COMMAND_RETRIES + 1):
            result, r = self._command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
            retries += r
            if result != mavlink.MAV_RESULT_ACCEPTED:
                raise StepFailed(f"REQUEST_MESSAGE {name}: result {result}")
            msg = self._await([name], COMMAND_TIMEOUT_S)
            if msg is not None:
                if name == "AUTOPILOT_VERSION":
                    report.capabilities = msg.capabilities
                else:
                    report.protocol_version = msg.max_version
                return retries
            retries += 1
        raise StepFailed(f"{name} never arrived")

    def _optional(self) -> int:
        retries = 0
        for msg_id in OPTIONAL_MESSAGES:
            _result, r = self._command(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
            retries += r
        return retries

    def _params(self, report: ConnectReport) -> int:
        self.conn.mav.param_request_list_send(1, 1)
        values: dict[int, tuple[str, float]] = {}
        count: int | None = None
        retries = 0
        while count is None or len(values) < count:
            msg = self._await(["PARAM_VALUE"], PARAM_LIST_TIMEOUT_S)
            if msg is None:
                retries += 1
                if retries > 5:
                    raise StepFailed(f"parameters: {len(values)} of {count}")
                missing = [i for i in range(count or 0) if i not in values]
                if count is None:
                    self.conn.mav.param_request_list_send(1, 1)
                for i in missing:
                    self.conn.mav.param_request_read_send(1, 1, b"", i)
                continue
            if msg.param_type != mavlink.MAV_PARAM_TYPE_REAL32:
                raise StepFailed(f"{msg.param_id}: type {msg.param_type}, not REAL32")
            if count is not None and msg.param_count != count:
                raise StepFailed(f"param_count changed from {count} to {msg.param_count}")
            count = msg.param_count
            values[msg.param_index] = (msg.param_id, msg.param_value)
        report.params = dict(values.values())
        return retries

    def _download(self, mission_type: int, report: ConnectReport) -> int:
        retries = 0
        for _ in range(MISSION_RETRIES + 1):
            self.conn.mav.mission_request_list_send(1, 1, mission_type)
            count = self._await(["MISSION_COUNT"], MISSION_TIMEOUT_S, lambda m: m.mission_type == mission_type)
            if count is not None:
                break
            retries += 1
        else:
            raise StepFailed(f"no MISSION_COUNT for type {mission_type}")
        report.counts[mission_type] = count.count
        items = []
        for seq in range(count.count):
            for _ in range(MISSION_RETRIES + 1):
                self.conn.mav.mission_request_int_send(1, 1, seq, mission_type)
                item = self._await(
                    ["MISSION_ITEM_INT"], MISSION_ITEM_TIMEOUT_S, lambda m: m.seq == seq and m.mission_type == mission_type
                )
                if item is not None:
                    items.append(item)
                    break
                retries += 1
            else:
                raise StepFailed(f"mission item {seq} never arrived")
        self.conn.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        if mission_type == 0:
            report.mission = items
        return retries

    def await_vehicle(self) -> None:
        self._wait_heartbeat()

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def upload(self, items: Sequence[mavlink.MAVLink_mission_item_int_message]) -> int:
        """Upload a mission (setup for the download measurement); returns the ACK result."""
        self.conn.mav.mission_count_send(1, 1, len(items), 0)
        while True:
            msg = self._await(["MISSION_REQUEST_INT", "MISSION_ACK"], MISSION_TIMEOUT_S)
            if msg is None:
                raise StepFailed("upload stalled")
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            self.conn.mav.send(items[msg.seq])


# ------------------------------------------------------------------ the benchmark


class BenchVehicle:
    """A parked, disarmed vehicle that keeps what it is given: enough for the GCS link alone."""

    def __init__(self) -> None:
        self.mission: tuple[MissionItem, ...] = ()

    def modes(self) -> Sequence[ModeInfo]:
        return [ModeInfo(m.name, int(m)) for m in Mode]

    def snapshot(self, now_ns: int) -> VehicleSnapshot:
        return VehicleSnapshot(armed=False, custom_mode=int(Mode.DISARMED), estimator_healthy=True)

    def arm(self, force: bool, now_ns: int) -> Outcome:
        return False, "benchmark vehicle stays disarmed"

    disarm = arm

    def set_mode(self, custom_mode: int, now_ns: int) -> Outcome:
        return False, "benchmark vehicle stays disarmed"

    def set_mission(self, items: tuple[MissionItem, ...]) -> Outcome:
        self.mission = items
        return True, ""

    def start_mission(self, first_seq: int, last_seq: int, now_ns: int) -> Outcome:
        return False, "benchmark vehicle stays disarmed"

    def set_current_item(self, seq: int) -> Outcome:
        return True, ""

    def return_to_launch(self, now_ns: int) -> Outcome:
        return False, "benchmark vehicle stays disarmed"

    def reposition(self, target: GeoTarget, speed_mps: float | None, now_ns: int) -> Outcome:
        return False, "benchmark vehicle stays disarmed"

    def change_speed(self, speed_mps: float) -> Outcome:
        return True, ""

    def manual_control(self, manual: ManualInput, now_ns: int) -> None:
        pass

    def take_reached_items(self) -> Sequence[int]:
        return ()

    def gcs_link(self, alive: bool, now_ns: int) -> None:
        pass


class BenchStore:
    def __init__(self, n: int) -> None:
        self._defs = [ParamDef(f"BENCH_P{i:03d}", float(i), -1e6, 1e6, "benchmark parameter") for i in range(n)]
        self._values = {d.name: d.default for d in self._defs}

    def definitions(self) -> Sequence[ParamDef]:
        return self._defs

    def get(self, name: str) -> float:
        return self._values[name]

    def set(self, name: str, value: float) -> Outcome:
        self._values[name] = value
        return True, ""


def mission_items(n: int) -> list[mavlink.MAVLink_mission_item_int_message]:
    return [
        mavlink.MAVLink_mission_item_int_message(
            1, 1, i, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
            0.0, 1.0, 0.0, math.nan, -435225000 + 100 * i, 1725808000 + 100 * i, -2.0 - 0.1 * i, 0,
        )  # fmt: skip
        for i in range(n)
    ]


def connect_once(n_params: int, n_items: int) -> ConnectReport:
    """One fresh vehicle (server thread, real clock) and one QGC-like connect."""
    client = QgcLikeClient()
    server = GcsServer(
        with_overrides(GcsParams(), {"connection": f"udpout:127.0.0.1:{client.port}"}), BenchVehicle(), BenchStore(n_params)
    )
    stop = threading.Event()
    serve = partial(server.run, MonotonicClock(), until_ns=60 * 10**9, stop=stop)
    return _connect(client, n_items, serve, stop, server.close)


def connect_autopilot_once(n_items: int) -> tuple[ConnectReport, int]:
    """The same against the real autopilot process (``build_autopilot`` of the shipped config, its
    loop in a thread, no plant: parked and disarmed); the report and its parameter count."""
    from cuv_hil.launch import with_free_port
    from cuv_hil.system import build_autopilot, close_all, load_run_config

    client = QgcLikeClient()
    config = with_free_port(
        with_overrides(load_run_config(), {"autopilot.gcs.connection": f"udpout:127.0.0.1:{client.port}"})
    )
    process, closers = build_autopilot(config)
    stop = threading.Event()
    count = process.gcs.parameters.count
    return _connect(client, n_items, partial(process.run, stop.is_set), stop, partial(close_all, closers)), count


def _connect(client: QgcLikeClient, n_items: int, serve: Callable[[], object], stop: threading.Event,
             close: Callable[[], None]) -> ConnectReport:  # fmt: skip
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        # Setup, untimed: the same socket uploads the mission, then drops what it has heard,
        # so the measured connect starts from a fresh heartbeat like a new QGroundControl.
        client.await_vehicle()
        if client.upload(mission_items(n_items)) != mavlink.MAV_MISSION_ACCEPTED:
            raise StepFailed("setup upload refused")
        client.drain()
        return client.connect()
    finally:
        stop.set()
        thread.join(timeout=5)
        close()
        client.close()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", type=int, default=50, help="parameters on the vehicle (default 50)")
    p.add_argument("--items", type=int, default=20, help="mission items on the vehicle (default 20)")
    p.add_argument("--runs", type=int, default=5, help="fresh connects to measure (default 5)")


def run(args: argparse.Namespace, progress: Progress) -> list[Row]:
    n_params, n_items, runs = getattr(args, "params", 50), getattr(args, "items", 20), getattr(args, "runs", 5)
    reports = []
    for i in range(runs):
        progress(f"connect {i + 1}/{runs}: {n_params} params, {n_items} mission items")
        reports.append(connect_once(n_params, n_items))
    totals = [r.total_s - r.steps[0].seconds for r in reports]  # from the first heartbeat on
    rows = [
        Row(
            f"heartbeat -> {n_params} params + {n_items}-item mission + fence + rally (median of {runs})",
            statistics.median(totals) * 1e3, "ms", "< 1000 ms", statistics.median(totals) < 1.0,
            f"best {min(totals) * 1e3:.1f} ms, worst {max(totals) * 1e3:.1f} ms",
        ),  # fmt: skip
        Row("retries needed (all runs)", sum(r.retries for r in reports), "count", "== 0",
            all(r.retries == 0 for r in reports)),  # fmt: skip
    ]
    for name in ("AUTOPILOT_VERSION", "PROTOCOL_VERSION", "modes+metadata", "parameters", "mission", "fence", "rally"):
        values = [s.seconds for r in reports for s in r.steps if s.name == name]
        rows.append(Row(f"  step {name} (median)", statistics.median(values) * 1e3, "ms"))
    complete = all(len(r.params) == n_params and len(r.mission) == n_items for r in reports)
    rows.append(Row("every run got all params and items", float(complete), "bool", "== 1", complete))
    real = []
    for i in range(runs):
        progress(f"real autopilot connect {i + 1}/{runs}: its parameters, {n_items} mission items")
        real.append(connect_autopilot_once(n_items))
    real_totals = [r.total_s - r.steps[0].seconds for r, _ in real]
    n_real = real[0][1]
    ok = all(len(r.params) == n and len(r.mission) == n_items and r.retries == 0 for r, n in real)
    rows.append(Row(
        f"real autopilot: heartbeat -> its {n_real} params + {n_items}-item mission (median of {runs})",
        statistics.median(real_totals) * 1e3, "ms", "< 1000 ms", ok and statistics.median(real_totals) < 1.0,
        f"best {min(real_totals) * 1e3:.1f} ms, worst {max(real_totals) * 1e3:.1f} ms, retries {sum(r.retries for r, _ in real)}",
    ))  # fmt: skip
    return rows
