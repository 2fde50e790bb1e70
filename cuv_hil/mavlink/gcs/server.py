"""GcsServer: owns the ground-station connection and routes messages to the services.

``step(now_ns)`` reads everything pending, hands each message to its service, polls
every service (timeouts, streams) and writes what they produced. ``run`` repeats
that with a real clock until a deadline or a stop event. The host (the autopilot
process) may instead call ``step`` from its own loop.

The transport is :class:`cuv_hil.mavlink.connection.Link` (the HIL link's too).
Peers' garbage never raises: frames that do not parse are counted (``link.counters.bad``,
which also holds frames refused by signing, detailed in ``signing.counters``), and
messages addressed to another system or component are counted (``not_for_us``) and
dropped.
"""

from __future__ import annotations

import ipaddress
import logging
import threading
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Protocol, Sequence

from cuv_hil.clock import wall_time_ns
from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.connection import Link
from cuv_hil.mavlink.gcs.commands import CommandService
from cuv_hil.mavlink.gcs.dialect import MAVLINK_MSG_ID_PROTOCOL_VERSION, Message, mavlink
from cuv_hil.mavlink.gcs.ftp import FtpService
from cuv_hil.mavlink.gcs.gcs_params import GcsParams
from cuv_hil.mavlink.gcs.heartbeat import HeartbeatService
from cuv_hil.mavlink.gcs.identity import autopilot_version, available_modes, protocol_version
from cuv_hil.mavlink.gcs.missions import MissionService
from cuv_hil.mavlink.gcs.params import ParameterService, ParamFile
from cuv_hil.mavlink.gcs.signing import SigningGuard, load_key, timestamp_10us
from cuv_hil.mavlink.gcs.status import StatusMonitor
from cuv_hil.mavlink.gcs.telemetry import TelemetryService
from cuv_hil.mavlink.gcs.vehicle import ManualInput, ModeInfo, ParamStore, VehicleInterface, VehicleSnapshot

_log = logging.getLogger(__name__)
_MESSAGES_PER_WRITE = 16  # a tick's messages in datagrams of ~1 kB (well under a typical MTU)


class Service(Protocol):
    def handle(self, msg: Message, now_ns: int) -> list[Message]: ...

    def poll(self, now_ns: int) -> list[Message]: ...


@dataclass
class ServerCounters:
    """Routing counters; the link's own (sent, received, bad: garbage, CRC, truncated, and
    frames refused by signing, detailed in the signing counters) are in ``link.counters``."""

    not_for_us: int = 0  # addressed to another system/component
    unhandled: int = 0  # message types no service takes
    handler_errors: int = 0  # a service raised on a message (a bug): logged, the link keeps serving

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def check_loopback(connection: str, allow_non_loopback: bool) -> None:
    """Refuse a network connection string off 127.0.0.0/8 (or ::1) unless explicitly allowed."""
    scheme, _, rest = connection.partition(":")
    if scheme not in ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin"):
        return  # a serial device: no network exposure
    host = rest.rpartition(":")[0].strip("[]")
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False  # a name or garbage: cannot be shown to be loopback
    if not loopback and not allow_non_loopback:
        raise ConfigError(
            f"gcs.connection = {connection!r}: {host or '(no host)'} is not a loopback address; "
            "set gcs.allow_non_loopback: true to expose the vehicle on a network"
        )


class GcsServer:
    def __init__(
        self,
        params: GcsParams,
        vehicle: VehicleInterface,
        store: ParamStore,
        *,
        wall_clock_ns: Callable[[], int] = wall_time_ns,
    ) -> None:
        check_loopback(params.connection, params.allow_non_loopback)
        self.params = params
        self._vehicle = vehicle
        vehicle = self._view = _SnapshotPerStep(vehicle)  # what the services see
        self.counters = ServerCounters()
        self.signing: SigningGuard | None = None
        if params.signing.passphrase_file is not None:
            self.signing = SigningGuard(
                load_key(params.signing.passphrase_file),
                link_id=params.signing.link_id,
                unsigned_allowed=params.signing.unsigned_allowed,
                initial_timestamp=timestamp_10us(wall_clock_ns()),
            )

        self.heartbeat = HeartbeatService(
            vehicle, period_ns=int(1e9 / params.heartbeat_hz), gcs_timeout_ns=int(params.gcs_timeout_s * 1e9)
        )
        self.missions = MissionService(vehicle, params.mission)
        self.telemetry = TelemetryService(
            vehicle,
            params.rates,
            params.origin,
            extra={mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: lambda snap, now_ns: self.missions.mission_current(now_ns)},
        )
        self.commands = CommandService(
            vehicle,
            self.telemetry,
            params.origin,
            {
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda p2, t: [autopilot_version(params.system_id)],
                MAVLINK_MSG_ID_PROTOCOL_VERSION: lambda p2, t: [protocol_version()],
                mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES: lambda p2, t: available_modes(tuple(vehicle.modes()), int(p2)),
            },
            dedupe_ns=int(params.command_dedupe_s * 1e9),
        )
        param_file = ParamFile(Path(params.params.file)) if params.params.file else None
        self.parameters = ParameterService(
            store, param_file, send_rate_hz=params.params.send_rate_hz, burst=params.params.burst
        )
        self.ftp = FtpService()
        self._status = StatusMonitor(vehicle)
        self._routes: dict[str, Service] = {"HEARTBEAT": self.heartbeat, "FILE_TRANSFER_PROTOCOL": self.ftp}
        for name in ("COMMAND_LONG", "COMMAND_INT"):
            self._routes[name] = self.commands
        for name in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._routes[name] = self.parameters
        for name in (
            "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
            "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_ACK",
        ):  # fmt: skip
            self._routes[name] = self.missions
        self._pollers: tuple[Service, ...] = (self.heartbeat, self.commands, self.parameters, self.missions, self.telemetry)
        # Opened last: a config or parameter-file error above leaves no socket behind.
        self.link = Link(
            params.connection, name="gcs", source_system=params.system_id, source_component=params.component_id
        )
        if self.signing is not None:
            self.signing.install(self.link.mav)

    # --------------------------------------------------------------- the loop

    def step(self, now_ns: int) -> None:
        out: list[Message] = []
        view = self._view
        view.invalidate()  # the autopilot's loop ran since the last step
        for msg in self.link.receive():
            out += self._route(msg, now_ns)
            view.invalidate()  # a handler may have changed what a snapshot shows (a PARAM_SET, ...)
        for service in self._pollers:
            out += service.poll(now_ns)
        out += self._status.poll(now_ns)
        self._send(out)

    def run(self, clock: "_Clock", *, until_ns: int | None = None, stop: threading.Event | None = None) -> None:
        """Serve until ``until_ns`` of ``clock`` or until ``stop`` is set; waits on the socket in between."""
        while (stop is None or not stop.is_set()) and (until_ns is None or clock.now_ns() < until_ns):
            self.step(clock.now_ns())
            self.link.wait(0.001)

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> "GcsServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def all_counters(self) -> dict[str, dict[str, int]]:
        out = {
            "link": self.link.counters.as_dict(),
            "routing": self.counters.as_dict(),
            "missions": asdict(self.missions.counters),
            "commands": {"retries_answered": self.commands.retries_answered, "unsupported": self.commands.unsupported},
            "params": {"refused_sets": self.parameters.refused_sets, "unknown_requests": self.parameters.unknown_requests},
            "ftp": {"naks": self.ftp.naks},
        }
        if self.signing is not None:
            out["signing"] = self.signing.counters.as_dict()
        return out

    # ----------------------------------------------------------------- routing

    def _route(self, msg: Message, now_ns: int) -> list[Message]:
        kind = msg.get_type()
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        if target_system not in (0, self.params.system_id) or target_component not in (0, self.params.component_id):
            self.counters.not_for_us += 1
            return []
        if kind == "MANUAL_CONTROL":  # its target field is called "target"
            m = msg
            if m.target not in (0, self.params.system_id):
                self.counters.not_for_us += 1
                return []
            self._vehicle.manual_control(ManualInput(m.x / 1000, m.y / 1000, m.z / 1000, m.r / 1000, m.buttons), now_ns)
            return []
        service = self._routes.get(kind)
        if service is None:
            self.counters.unhandled += 1
            return []
        try:
            return service.handle(msg, now_ns)
        except Exception:
            self.counters.handler_errors += 1
            _log.exception("GCS service failed on %s", kind)
            return []

    def _send(self, msgs: list[Message]) -> None:
        for start in range(0, len(msgs), _MESSAGES_PER_WRITE):
            self.link.send_many(msgs[start : start + _MESSAGES_PER_WRITE])

    @property
    def local_port(self) -> int | None:
        """The UDP port we send from / listen on (for tests that talk to a udpout server)."""
        return self.link.local_port


class _Clock(Protocol):
    def now_ns(self) -> int: ...


class _SnapshotPerStep:
    """The vehicle as the services see it: one snapshot per step, not one per service.

    The mission service and the status monitor ask for ``snapshot(now_ns)`` in every step,
    the heartbeat and the telemetry streams when due; the autopilot's adapter builds it from the EKF
    estimate, ESC battery and outputs (~20 us each time). Built once, it is kept until the
    vehicle is asked to do anything (arm, a mode, a mission, sticks, the GCS link's state)
    or the server invalidates it (each step's start, after each message handled): every
    service still sees the vehicle as a fresh snapshot would show it.
    """

    def __init__(self, vehicle: VehicleInterface) -> None:
        self._vehicle = vehicle
        self._snapshot: VehicleSnapshot | None = None
        self._at_ns = 0

    def invalidate(self) -> None:
        self._snapshot = None

    def snapshot(self, now_ns: int) -> VehicleSnapshot:
        if self._snapshot is None or self._at_ns != now_ns:
            self._snapshot = self._vehicle.snapshot(now_ns)
            self._at_ns = now_ns
        return self._snapshot

    def modes(self) -> Sequence[ModeInfo]:
        return self._vehicle.modes()

    def take_reached_items(self) -> Sequence[int]:
        return self._vehicle.take_reached_items()  # progress already made: a query, it changes no snapshot

    def __getattr__(self, name: str):
        """Every other VehicleInterface method: called through, after dropping the snapshot."""
        method = getattr(self._vehicle, name)

        def call(*args, **kwargs):
            self._snapshot = None
            return method(*args, **kwargs)

        return call
