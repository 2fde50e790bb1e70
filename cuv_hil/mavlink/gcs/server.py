"""GcsServer: owns the ground-station connection and routes messages to the services.

``step(now_ns)`` reads everything pending, hands each message to its service, polls
every service (timeouts, streams) and writes what they produced. ``run`` repeats
that with a real clock until a deadline or a stop event. The host (the autopilot
process) may instead call ``step`` from its own loop.

Peers' garbage never raises: frames that do not parse are counted (``bad``),
messages addressed to another system or component are counted (``not_for_us``)
and dropped, and so are unsigned or wrongly signed ones when signing is on.
"""

from __future__ import annotations

import ipaddress
import logging
import select
import threading
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Protocol

from cuv_hil.clock import wall_time_ns
from cuv_hil.errors import ConfigError, UserError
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
from cuv_hil.mavlink.gcs.vehicle import ManualInput, ParamStore, VehicleInterface

from pymavlink import mavutil

_log = logging.getLogger(__name__)
_DATAGRAM_BYTES = 1400  # one write per datagram below a typical MTU


class Service(Protocol):
    def handle(self, msg: Message, now_ns: int) -> list[Message]: ...

    def poll(self, now_ns: int) -> list[Message]: ...


@dataclass
class ServerCounters:
    received: int = 0
    sent: int = 0
    bad: int = 0  # bytes that are no MAVLink frame (garbage, CRC, truncated)
    signature_rejected: int = 0  # frames refused by signing (details in the signing counters)
    not_for_us: int = 0  # addressed to another system/component
    unhandled: int = 0  # message types no service takes
    send_errors: int = 0
    handler_errors: int = 0  # a service raised on a message (a bug): logged, the link keeps serving

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def check_loopback(connection: str, allow_non_loopback: bool) -> None:
    """Refuse a network connection string off 127.0.0.0/8 unless explicitly allowed."""
    parts = connection.split(":")
    if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout", "udpbcast", "tcp", "tcpin"):
        return  # a serial device: no network exposure
    host = parts[1]
    if host == "localhost":
        return
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback and not allow_non_loopback:
        raise ConfigError(
            f"gcs.connection = {connection!r}: {host} is not a loopback address; "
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
        self.counters = ServerCounters()
        self._mav = mavlink.MAVLink(None, srcSystem=params.system_id, srcComponent=params.component_id)
        self._mav.robust_parsing = True
        self.signing: SigningGuard | None = None
        if params.signing.passphrase_file is not None:
            self.signing = SigningGuard(
                load_key(params.signing.passphrase_file),
                link_id=params.signing.link_id,
                unsigned_allowed=params.signing.unsigned_allowed,
                initial_timestamp=timestamp_10us(wall_clock_ns()),
            )
            self.signing.install(self._mav)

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

        try:
            self._conn = mavutil.mavlink_connection(
                params.connection, source_system=params.system_id, source_component=params.component_id, retries=0
            )
        except (OSError, ValueError) as exc:
            raise UserError(f"gcs.connection = {params.connection!r}: cannot open: {exc}") from None
        self._datagrams = isinstance(self._conn, mavutil.mavudp)

    # --------------------------------------------------------------- the loop

    def step(self, now_ns: int) -> None:
        out: list[Message] = []
        for msg in self._receive():
            out += self._route(msg, now_ns)
        for service in self._pollers:
            out += service.poll(now_ns)
        out += self._status.poll(now_ns)
        self._send(out)

    def run(self, clock: "_Clock", *, until_ns: int | None = None, stop: threading.Event | None = None) -> None:
        """Serve until ``until_ns`` of ``clock`` or until ``stop`` is set; waits on the socket in between."""
        while (stop is None or not stop.is_set()) and (until_ns is None or clock.now_ns() < until_ns):
            self.step(clock.now_ns())
            self._wait(0.001)

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> "GcsServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def all_counters(self) -> dict[str, dict[str, int]]:
        out = {
            "link": self.counters.as_dict(),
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
        if kind == "MANUAL_CONTROL":
            m = msg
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

    # ---------------------------------------------------------------- transport

    def _receive(self) -> list[Message]:
        msgs: list[Message] = []
        while True:
            try:
                data = self._conn.recv(65536)
            except OSError:
                break
            if not data:
                break
            self._parse(bytes(data), msgs)
        return msgs

    def _parse(self, data: bytes, out: list[Message]) -> None:
        try:
            parsed = self._mav.parse_buffer(data) or ()
        except Exception:  # pymavlink raises on some malformed headers even when robust
            parsed = ()
            self.counters.bad += 1
            self._reset_parser()
        if self._datagrams and self._mav.buf_len() > 0:
            self.counters.bad += 1  # a datagram is whole or lost: a cut frame never completes
            self._reset_parser()
        for msg in parsed:
            if isinstance(msg, mavlink.MAVLink_bad_data):
                if msg.reason == "Invalid signature":
                    self.counters.signature_rejected += 1
                else:
                    self.counters.bad += 1
            elif isinstance(msg, mavlink.MAVLink_unknown):
                self.counters.bad += 1
            else:
                self.counters.received += 1
                out.append(msg)

    def _reset_parser(self) -> None:
        self._mav.buf = bytearray()
        self._mav.buf_index = 0
        self._mav.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _send(self, msgs: list[Message]) -> None:
        if not msgs:
            return
        chunk = bytearray()
        for msg in msgs:
            frame = msg.pack(self._mav)
            self._mav.seq = (self._mav.seq + 1) & 0xFF
            if chunk and len(chunk) + len(frame) > _DATAGRAM_BYTES:
                self._write(bytes(chunk))
                chunk = bytearray()
            chunk += frame
            self.counters.sent += 1
        self._write(bytes(chunk))

    def _write(self, data: bytes) -> None:
        try:
            self._conn.write(data)
        except OSError:
            self.counters.send_errors += 1

    def _wait(self, timeout_s: float) -> None:
        fd = getattr(self._conn, "fd", None)
        if fd is None:
            threading.Event().wait(timeout_s)
            return
        try:
            select.select([fd], [], [], timeout_s)
        except (OSError, ValueError):
            pass

    @property
    def local_port(self) -> int | None:
        """The UDP port we send from / listen on (for tests that talk to a udpout server)."""
        port = getattr(self._conn, "port", None)
        try:
            return port.getsockname()[1] if port is not None else None
        except OSError:
            return None


class _Clock(Protocol):
    def now_ns(self) -> int: ...
