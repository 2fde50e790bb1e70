"""PWM (µs) or normalised (−1…1) actuator outputs → one DroneCAN RawCommand; ESC statuses back.

This is what sits between an autopilot's PWM outputs and CAN ESCs. Channel → ESC index
map and per-channel reversal come from config; out-of-range values are clamped and
counted, non-finite ones make the whole update rejected (nothing is sent, so the ESCs
keep the last command until their own timeout stops them).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import can

from cuv_hil.esc.bus import can_id_of, message_of, pending
from cuv_hil.esc.dronecan import Receiver, Transmitter
from cuv_hil.esc.messages import (
    DATA_TYPES,
    ESC_STATUS,
    NODE_STATUS,
    RAW_COMMAND,
    EscStatus,
    NodeStatus,
    decode_esc_status,
    decode_node_status,
    encode_raw_command,
)
from cuv_hil.esc.node import DUTY_RAW_MAX, FRAME_PRIORITY
from cuv_hil.esc.params import N_ESC, GatewayParams

GATEWAY_COUNTERS = ("commands_sent", "clamped", "pwm_off", "rejected_non_finite", "send_errors", "bus_errors",
                    "statuses", "node_statuses", "status_bad_index")


class StatusReading(NamedTuple):
    t_ns: int  # when the gateway took it
    source_node_id: int
    status: EscStatus


def pwm_to_fraction(pwm_us: float, params: GatewayParams) -> tuple[float, bool]:
    """PWM → −1…1 about the neutral (each side scaled on its own); whether it was clamped."""
    low, neutral, high = params.pwm_min_us, params.pwm_neutral_us, params.pwm_max_us
    clamped = low if pwm_us < low else high if pwm_us > high else pwm_us
    if clamped >= neutral:
        return (clamped - neutral) / (high - neutral), clamped != pwm_us
    return (clamped - neutral) / (neutral - low), clamped != pwm_us


def fractions_to_command(fractions: Sequence[float], params: GatewayParams) -> tuple[int, ...]:
    """Per-channel −1…1 → RawCommand values in ESC-index order (mapping and reversal applied)."""
    cmd = [0] * N_ESC
    for fraction, esc, flip in zip(fractions, params.channel_to_esc, params.reversed):
        value = round(fraction * DUTY_RAW_MAX)
        cmd[esc] = -value if flip else value
    return tuple(cmd)


class EscGateway:
    """Sends RawCommand as node ``params.node_id``; collects esc.Status and NodeStatus."""

    def __init__(self, params: GatewayParams, bus: can.BusABC) -> None:
        self.params = params
        self._bus = bus
        self._tx = Transmitter(params.node_id, FRAME_PRIORITY)
        self._rx = Receiver([ESC_STATUS, NODE_STATUS], own_node_id=params.node_id, known_type_ids=DATA_TYPES)
        self._counts = dict.fromkeys(GATEWAY_COUNTERS, 0)
        self.statuses: list[StatusReading | None] = [None] * N_ESC
        self.node_statuses: dict[int, NodeStatus] = {}
        self.tap = None  # sees every frame sent and taken: sent(can_id, data), received(can_id, data)

    @property
    def counters(self) -> dict[str, int]:
        return {**self._rx.counters, **self._counts}

    def send_pwm(self, pwm_us: Sequence[float], now_ns: int) -> tuple[int, ...] | None:
        """One RawCommand from six PWM widths (0 = channel off = neutral); the command sent, or None."""
        self._check_length(pwm_us)
        if not all(math.isfinite(p) for p in pwm_us):
            self._counts["rejected_non_finite"] += 1
            return None
        fractions = []
        for pwm in pwm_us:
            if pwm == 0:
                self._counts["pwm_off"] += 1
                fractions.append(0.0)
                continue
            fraction, clamped = pwm_to_fraction(pwm, self.params)
            self._counts["clamped"] += clamped
            fractions.append(fraction)
        return self._send(fractions)

    def send_normalized(self, values: Sequence[float], now_ns: int) -> tuple[int, ...] | None:
        """One RawCommand from six −1…1 values; the command sent, or None."""
        self._check_length(values)
        if not all(math.isfinite(v) for v in values):
            self._counts["rejected_non_finite"] += 1
            return None
        fractions = [min(max(v, -1.0), 1.0) for v in values]
        self._counts["clamped"] += sum(f != v for f, v in zip(fractions, values))
        return self._send(fractions)

    def poll(self, now_ns: int) -> None:
        """Take every pending frame; keep the latest Status per ESC index and NodeStatus per node."""
        now_us = now_ns // 1000
        for message in pending(self._bus, self._counts):
            can_id, data = can_id_of(message), bytes(message.data)
            if self.tap is not None:
                self.tap.received(can_id, data)
            transfer = self._rx.accept(now_us, can_id, data)
            if transfer is None:
                continue
            if transfer.data_type_id == ESC_STATUS.data_type_id:
                status = decode_esc_status(transfer.payload)
                if status.esc_index >= N_ESC:
                    self._counts["status_bad_index"] += 1
                    continue
                self.statuses[status.esc_index] = StatusReading(now_ns, transfer.source_node_id, status)
                self._counts["statuses"] += 1
            else:
                self.node_statuses[transfer.source_node_id] = decode_node_status(transfer.payload)
                self._counts["node_statuses"] += 1
        self._rx.expire(now_us)

    def _check_length(self, values: Sequence[float]) -> None:
        if len(values) != N_ESC:
            raise ValueError(f"{N_ESC} actuator channels expected, got {len(values)}")

    def _send(self, fractions: list[float]) -> tuple[int, ...]:
        cmd = fractions_to_command(fractions, self.params)
        for can_id, data in self._tx.frames(RAW_COMMAND, encode_raw_command(cmd)):
            try:
                self._bus.send(message_of(can_id, data))
            except can.CanError:
                self._counts["send_errors"] += 1
                continue
            if self.tap is not None:
                self.tap.sent(can_id, data)
        self._counts["commands_sent"] += 1
        return cmd
