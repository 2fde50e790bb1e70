"""The six emulated ESC nodes on one CAN bus, their motors and the faults injected into them.

The bank owns the bus side (frames in and out), the motor model (telemetry) and the
faults; the node behaviour comes from a backend (Python or the C firmware) chosen from a
registry. The plant hands in its thruster map ``duty_to_thrust_n(duty_pct) -> N``, so
this package imports nothing of ``cuv_hil.plant``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

import can

from cuv_hil.errors import UserError
from cuv_hil.esc import motor
from cuv_hil.esc.dronecan import Receiver, accept_frames_each
from cuv_hil.esc.messages import decode_raw_command
from cuv_hil.esc.node import DUTY_RAW_MAX, EscNode, EscNodeBackend, EscNodeFactory, ReadTelemetry
from cuv_hil.esc.params import N_ESC, EscBankParams
from cuv_hil.esc.port import port_of

DutyToThrust = Callable[[float], float]  # duty_pct -> thrust_n


def _python_backend() -> EscNodeFactory:
    return EscNode


def _firmware_backend() -> EscNodeFactory:
    try:
        firmware = importlib.import_module("cuv_hil.esc.firmware")
        return firmware.FirmwareEscNode
    except (ImportError, OSError, AttributeError) as exc:
        raise UserError(f"ESC backend firmware is unavailable ({exc}); build it with `make -C firmware_proto`") from None


BACKENDS: dict[str, Callable[[], EscNodeFactory]] = {"python": _python_backend, "firmware": _firmware_backend}


def backend_factory(name: str) -> EscNodeFactory:
    try:
        loader = BACKENDS[name]
    except KeyError:
        raise UserError(f"ESC backend {name!r} unknown; choose one of {', '.join(BACKENDS)}") from None
    return loader()


@dataclass(frozen=True)
class EscFault:
    """What is wrong with one ESC; the default is nothing."""

    dead: bool = False  # no frames in or out, the motor sees duty 0
    stuck_duty_raw: int | None = None  # the motor sees this duty whatever the node does
    thrust_scale: float = 1.0  # thrust multiplied by this (fouled or damaged propeller)

    def __post_init__(self) -> None:
        if self.stuck_duty_raw is not None and abs(self.stuck_duty_raw) > DUTY_RAW_MAX:
            raise ValueError(f"stuck_duty_raw {self.stuck_duty_raw} outside ±{DUTY_RAW_MAX}")
        if not self.thrust_scale >= 0.0:
            raise ValueError(f"thrust_scale {self.thrust_scale} must be >= 0")


NO_FAULT = EscFault()


def duty_pct_of(duty_raw: int) -> float:
    return duty_raw * 100.0 / DUTY_RAW_MAX


class EscBank:
    """Six ESC nodes; ``poll(now_ns)`` is the only thing that moves them."""

    def __init__(
        self,
        params: EscBankParams,
        bus: can.BusABC,
        duty_to_thrust_n: DutyToThrust,
        backend: str = "python",
        *,
        start_ns: int = 0,
    ) -> None:
        factory = backend_factory(backend)
        self.params = params
        self.backend = backend
        self._bus = bus
        self._port = port_of(bus)
        self._thrust_of = duty_to_thrust_n
        self._full_thrust_n = max(abs(duty_to_thrust_n(100.0)), abs(duty_to_thrust_n(-100.0)))
        if not self._full_thrust_n > 0:
            raise ValueError("the thruster map gives no thrust at ±100 % duty")
        self._faults = [NO_FAULT] * N_ESC
        self._any_fault = False  # then the motors see the nodes' duties as they are
        # What the motors do changes only when a duty or a fault changes: computed then, not per read.
        self._duties: tuple[int, ...] = (0,) * N_ESC
        self._duty_pct_of: tuple[int, ...] | None = None  # the duties self._duty_pct was computed from
        self._duty_pct: tuple[float, ...] = ()
        self._thrusts_n: tuple[float, ...] = (0.0,) * N_ESC
        self._currents_a: tuple[float, ...] = (0.0,) * N_ESC
        self._total_current_a = 0.0
        self._temperature_k = [params.motor.ambient_temperature_k] * N_ESC
        self._thermal_ns = start_ns  # the temperatures are integrated up to here
        self._now_ns = start_ns
        start_us = start_ns // 1000
        self.nodes: list[EscNodeBackend] = [
            factory(params.node, index, node_id, self._telemetry_reader(index), start_us)
            for index, node_id in enumerate(params.node_ids)
        ]
        # The Python nodes take frames together (their reassembly shared while they agree); nodes whose
        # class offers a batch (the C firmware's: one ctypes call for all) go through it; others one by one.
        self._shared_rx = all(type(node) is EscNode for node in self.nodes)
        kinds = {type(node) for node in self.nodes}
        batch = getattr(next(iter(kinds)), "batch", None) if len(kinds) == 1 else None
        self._batch = None if self._shared_rx or batch is None else batch(self.nodes)
        self._set_live()
        self.counters = {"frames_in": 0, "frames_out": 0, "send_errors": 0, "bus_errors": 0}
        self._update_motors(force=True)

    # ------------------------------------------------------------------ faults

    def inject_fault(self, index: int, fault: EscFault) -> None:
        self._faults[index] = fault
        self._any_fault = any(f != NO_FAULT for f in self._faults)
        self._set_live()
        self._update_motors(force=True)

    def _set_live(self) -> None:
        """Which nodes take frames (the dead do not): their indices, and the Python nodes' receivers."""
        self._live = tuple(i for i, f in enumerate(self._faults) if not f.dead)
        self._live_receivers = [self.nodes[i].receiver for i in self._live] if self._shared_rx else []

    def clear_fault(self, index: int) -> None:
        self.inject_fault(index, NO_FAULT)

    # ------------------------------------------------------------------ what the motors do

    def _motor_duty_raw(self, index: int, node_duty_raw: int) -> int:
        fault = self._faults[index]
        if fault.dead:
            return 0
        return node_duty_raw if fault.stuck_duty_raw is None else fault.stuck_duty_raw

    def _thrust(self, index: int, duty_raw: int) -> float:
        return self._thrust_of(duty_pct_of(duty_raw)) * self._faults[index].thrust_scale

    @property
    def duty_raw(self) -> tuple[int, ...]:
        """The duty each motor sees (after faults), as of the last poll."""
        return self._duties

    @property
    def duty_pct(self) -> tuple[float, ...]:
        # read every tick by the flight log, while the duties change only with a command: kept
        # for the duties it was computed from (built here, so a run without a log never builds it)
        if self._duty_pct_of is not self._duties:
            self._duty_pct = tuple([duty_pct_of(d) for d in self._duties])
            self._duty_pct_of = self._duties
        return self._duty_pct

    @property
    def thrust_n(self) -> tuple[float, ...]:
        return self._thrusts_n

    @property
    def current_a(self) -> tuple[float, ...]:
        return self._currents_a

    @property
    def rpm(self) -> tuple[int, ...]:
        return tuple(motor.rpm(t, d, self._full_thrust_n, self.params.motor) for t, d in zip(self._thrusts_n, self._duties))

    def _update_motors(self, force: bool = False, node_duties: tuple[int, ...] | None = None) -> None:
        """Re-read the duties the motors see (or take ``node_duties``, the nodes' as a batch poll gave them);
        recompute thrust and current if any changed (or a fault)."""
        if node_duties is None:
            node_duties = tuple([node.duty_raw for node in self.nodes])
        if self._any_fault:
            duties = tuple([self._motor_duty_raw(i, duty) for i, duty in enumerate(node_duties)])
        else:
            duties = node_duties
        if duties == self._duties and not force:
            return
        self._integrate_temperatures(self._now_ns)  # the old currents flowed until now
        self._duties = duties
        self._thrusts_n = tuple(self._thrust(i, d) for i, d in enumerate(duties))
        self._currents_a = tuple(motor.current_a(t, self._full_thrust_n, self.params.motor) for t in self._thrusts_n)
        self._total_current_a = total = sum(self._currents_a)
        # the telemetry of each motor at these duties (what a Status reads, unless its node's duty moved since)
        self._steady = tuple(
            (motor.pack_voltage_v(total - current + current, self.params.motor), current,
             motor.rpm(thrust, duty, self._full_thrust_n, self.params.motor))
            for duty, thrust, current in zip(duties, self._thrusts_n, self._currents_a)
        )

    def _integrate_temperatures(self, now_ns: int) -> None:
        dt_s = (now_ns - self._thermal_ns) * 1e-9
        if dt_s <= 0:
            return
        self._thermal_ns = now_ns
        self._temperature_k[:] = motor.winding_temperatures_k(self._temperature_k, self._currents_a, dt_s,
                                                              self.params.motor)

    def _telemetry_reader(self, index: int) -> ReadTelemetry:
        def read(duty_raw: int) -> tuple[float, float, float, int]:
            seen = self._motor_duty_raw(index, duty_raw) if self._any_fault else duty_raw
            if seen == self._duties[index]:  # as the motors were last updated (the common case): computed then
                voltage, current, rpm = self._steady[index]
            else:
                thrust = self._thrust(index, seen)
                current = motor.current_a(thrust, self._full_thrust_n, self.params.motor)
                # the other motors' currents as they were when this poll began
                voltage = motor.pack_voltage_v(self._total_current_a - self._currents_a[index] + current, self.params.motor)
                rpm = motor.rpm(thrust, seen, self._full_thrust_n, self.params.motor)
            if self._now_ns > self._thermal_ns:
                self._integrate_temperatures(self._now_ns)
            return voltage, current, self._temperature_k[index], rpm

        return read

    # ------------------------------------------------------------------ the loop

    def poll(self, now_ns: int) -> None:
        """Take every pending frame, advance the nodes to ``now_ns``, send what they publish."""
        now_us = now_ns // 1000
        self._now_ns = now_ns
        counters = self.counters
        port = self._port
        frames = port.receive(counters)
        batch = self._batch
        if frames:
            counters["frames_in"] += len(frames)
            if self._shared_rx:
                self._deliver_shared(now_us, frames, [self.nodes[i] for i in self._live], self._live_receivers)
            elif batch is not None:
                if self._live:
                    batch.on_frames(now_us, frames, self._live)
            else:
                live = [self.nodes[i] for i in self._live]
                for can_id, data in frames:
                    for node in live:
                        node.on_frame(now_us, can_id, data)
        outgoing = []  # every node's frames, in node order, sent in one batch
        if batch is not None:
            per_node, node_duties = batch.poll(now_us)
        else:
            per_node, node_duties = [node.poll(now_us) for node in self.nodes], None
        for out, fault in zip(per_node, self._faults):
            if out and not fault.dead:
                outgoing += out
        if outgoing:
            counters["frames_out"] += len(port.send(outgoing, counters))
        self._update_motors(node_duties=node_duties)

    def _deliver_shared(self, now_us: int, frames: list[tuple[int, bytes]], live: list[EscNode],
                        receivers: list[Receiver]) -> None:
        """Every frame to every live Python node, as ``on_frame`` would, the common work done once.

        The nodes' receivers reassemble together (``accept_frames_each``: a transfer whose frames
        come in a row once for all that agree on it, each receiver keeping its own state and
        counters) and a RawCommand is decoded once for all. A node sees its transfers in order;
        what one node does with them touches no other node.
        """
        decoded = cmd = None
        for node, transfers in zip(live, accept_frames_each(receivers, now_us, frames)):
            for transfer in transfers:
                if transfer is not decoded:
                    decoded, cmd = transfer, decode_raw_command(transfer.payload).cmd
                node.on_raw_command(now_us, transfer.source_node_id, cmd)
