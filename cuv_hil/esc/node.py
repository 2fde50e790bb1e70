"""One ESC node's firmware behaviour in Python, exactly as ``docs/esc_node.md`` defines it.

The C firmware (``cuv_hil.esc.firmware.FirmwareEscNode``) keeps the same interface,
:class:`EscNodeBackend`, and must give the same frames and duties for the same inputs.
"""

from __future__ import annotations

from typing import Callable, Protocol

from cuv_hil.esc.dronecan import DEFAULT_PRIORITY, Receiver, Transmitter
from cuv_hil.esc.messages import (
    DATA_TYPES,
    ESC_STATUS,
    HEALTH_OK,
    HEALTH_WARNING,
    INT18_MAX,
    INT18_MIN,
    MODE_OPERATIONAL,
    NODE_STATUS,
    RAW_COMMAND,
    NodeStatus,
    decode_raw_command,
    encode_esc_status_fields,
    encode_node_status,
)
from cuv_hil.esc.params import EscNodeParams

DUTY_RAW_MAX = 8191
FRAME_PRIORITY = DEFAULT_PRIORITY  # docs/esc_node.md: every frame of the node
NODE_COUNTERS = ("commands", "unexpected_source", "short_command", "out_of_range", "timeouts")

# read_telemetry(duty_raw) -> (voltage_v, current_a, temperature_k, rpm)
ReadTelemetry = Callable[[int], tuple[float, float, float, int]]
Frame = tuple[int, bytes]  # (can_id with CAN_EFF_FLAG, data)


class EscNodeBackend(Protocol):
    """What the ESC bank needs of a node, Python or C."""

    @property
    def duty_raw(self) -> int: ...

    @property
    def counters(self) -> dict[str, int]: ...

    def on_frame(self, now_us: int, can_id: int, data: bytes) -> None: ...

    def poll(self, now_us: int) -> list[Frame]: ...


class EscNodeFactory(Protocol):
    """The constructor both backends share."""

    def __call__(
        self, config: EscNodeParams, esc_index: int, node_id: int, read_telemetry: ReadTelemetry, start_us: int
    ) -> EscNodeBackend: ...


class EscNode:
    """The Python backend."""

    def __init__(
        self, config: EscNodeParams, esc_index: int, node_id: int, read_telemetry: ReadTelemetry, start_us: int
    ) -> None:
        self._config = config
        self._esc_index = esc_index
        self._sources = frozenset(config.command_source_node_ids)
        self._read_telemetry = read_telemetry
        self._start_us = start_us
        self._rx = Receiver([RAW_COMMAND], own_node_id=node_id, known_type_ids=DATA_TYPES)
        tx = Transmitter(node_id, FRAME_PRIORITY)
        self._status_tx = tx.publisher(ESC_STATUS)
        self._node_status_tx = tx.publisher(NODE_STATUS)
        # read on every poll: plain attributes
        self._command_timeout_us = config.command_timeout_us
        self._ramp_rate_raw_per_s = config.ramp_rate_raw_per_s
        self._status_period_us = config.status_period_us
        self._counts = dict.fromkeys(NODE_COUNTERS, 0)
        self._duty_raw = 0
        self._target_raw = 0
        self._armed = False
        self._warning = False  # disarmed by a timeout and not armed since
        self._acc = 0
        self._last_poll_us: int | None = None
        self._last_command_us = start_us
        self._next_status_us = start_us
        self._next_node_status_us = start_us

    @property
    def duty_raw(self) -> int:
        return self._duty_raw

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def counters(self) -> dict[str, int]:
        return {**self._rx.counters, **self._counts}

    @property
    def receiver(self) -> Receiver:
        """The node's frame reassembler (the bank feeds its six nodes' at once: ``accept_each``)."""
        return self._rx

    def on_frame(self, now_us: int, can_id: int, data: bytes) -> None:
        transfer = self._rx.accept(now_us, can_id, data)
        if transfer is not None:
            self.on_raw_command(now_us, transfer.source_node_id, decode_raw_command(transfer.payload).cmd)

    def on_raw_command(self, now_us: int, source_node_id: int, cmd: tuple[int, ...]) -> None:
        """A RawCommand transfer this node's receiver delivered (the receiver checked its length)."""
        if self._sources and source_node_id not in self._sources:
            self._counts["unexpected_source"] += 1
            return
        if len(cmd) <= self._esc_index:
            self._counts["short_command"] += 1
            return
        value = cmd[self._esc_index]
        if value < -DUTY_RAW_MAX:
            self._counts["out_of_range"] += 1
            value = -DUTY_RAW_MAX
        self._counts["commands"] += 1
        self._last_command_us = now_us
        if not self._armed:
            if value == 0:
                return
            self._armed = True
            self._warning = False
        self._target_raw = value

    def poll(self, now_us: int) -> list[Frame]:
        self._rx.expire(now_us)
        if self._armed and now_us - self._last_command_us >= self._command_timeout_us:
            self._armed = False
            self._warning = True
            self._target_raw = self._duty_raw = self._acc = 0
            self._counts["timeouts"] += 1
        # the ramp (docs/esc_node.md), here rather than in a method: every node runs it every step
        dt_us = 0 if self._last_poll_us is None else max(0, now_us - self._last_poll_us)
        self._last_poll_us = now_us
        duty, target = self._duty_raw, self._target_raw
        if duty == target:  # the accumulator is 0 then, and stays 0
            self._acc = 0
        else:
            step, self._acc = divmod(self._acc + self._ramp_rate_raw_per_s * dt_us, 1_000_000)
            delta = target - duty
            if abs(delta) <= step:
                self._duty_raw = target
                self._acc = 0
            else:
                self._duty_raw = duty + step if delta > 0 else duty - step
        if now_us < self._next_status_us and now_us < self._next_node_status_us:
            return []
        return self._publish(now_us)

    def _publish(self, now_us: int) -> list[Frame]:
        frames: list[Frame] = []
        if now_us >= self._next_status_us:
            self._next_status_us += self._status_period_us
            duty = self._duty_raw
            voltage_v, current_a, temperature_k, rpm = self._read_telemetry(duty)
            rpm = int(rpm)
            payload = encode_esc_status_fields(  # the fields of EscStatus, in order
                self._counts["timeouts"],  # error_count
                voltage_v,
                current_a,
                temperature_k,
                INT18_MIN if rpm < INT18_MIN else INT18_MAX if rpm > INT18_MAX else rpm,
                ((duty if duty >= 0 else -duty) * 100 + DUTY_RAW_MAX // 2) // DUTY_RAW_MAX,  # power_rating_pct
                self._esc_index,
            )
            frames = self._status_tx.frames(payload)
        if now_us >= self._next_node_status_us:
            self._next_node_status_us += self._config.node_status_period_us
            node_status = NodeStatus(
                uptime_sec=(now_us - self._start_us) // 1_000_000,
                health=HEALTH_WARNING if self._warning else HEALTH_OK,
                mode=MODE_OPERATIONAL,
                sub_mode=0,
                vendor_specific_status_code=0,
            )
            frames += self._node_status_tx.frames(encode_node_status(node_status))
        return frames
