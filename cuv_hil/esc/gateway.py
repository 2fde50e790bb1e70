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
from cuv_hil.esc.port import port_of
from cuv_hil.esc.params import N_ESC, GatewayParams

ESC_STATUS_ID = ESC_STATUS.data_type_id
GATEWAY_COUNTERS = ("commands_sent", "clamped", "pwm_off", "rejected_non_finite", "send_errors", "bus_errors",
                    "statuses", "node_statuses", "status_bad_index")


class StatusReading(NamedTuple):
    t_ns: int  # when the gateway took it
    source_node_id: int
    status: EscStatus


_new_reading = tuple.__new__  # StatusReading(...) without its Python-level __new__: six per control step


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
        self._port = port_of(bus)
        self._raw_command_tx = Transmitter(params.node_id, FRAME_PRIORITY).publisher(RAW_COMMAND)
        self._rx = Receiver([ESC_STATUS, NODE_STATUS], own_node_id=params.node_id, known_type_ids=DATA_TYPES)
        self._counts = dict.fromkeys(GATEWAY_COUNTERS, 0)
        # per channel, in channel order: (the ESC index it drives, whether it is reversed)
        self._channels = tuple(zip(params.channel_to_esc, params.reversed))
        self.statuses: list[StatusReading | None] = [None] * N_ESC
        self.node_statuses: dict[int, NodeStatus] = {}
        self.tap = None  # sees every frame sent and taken: sent_frames(frames), received_frames(frames) of (can_id, data)

    @property
    def counters(self) -> dict[str, int]:
        return {**self._rx.counters, **self._counts}

    def send_pwm(self, pwm_us: Sequence[float], now_ns: int) -> tuple[int, ...] | None:
        """One RawCommand from six PWM widths (0 = channel off = neutral); the command sent, or None."""
        self._check_length(pwm_us)
        if not all(map(math.isfinite, pwm_us)):
            self._counts["rejected_non_finite"] += 1
            return None
        # pwm_to_fraction and fractions_to_command in one pass (the same arithmetic): this runs every step
        params = self.params
        low, neutral, high = params.pwm_min_us, params.pwm_neutral_us, params.pwm_max_us
        cmd = [0] * N_ESC
        off = clamped = 0
        for pwm, (esc, flip) in zip(pwm_us, self._channels):
            if pwm == 0:
                off += 1
                continue  # neutral: round(0.0 * DUTY_RAW_MAX) == 0
            if pwm < low:
                limited = low
            elif pwm > high:
                limited = high
            else:
                limited = pwm
            clamped += limited != pwm
            fraction = (limited - neutral) / (high - neutral) if limited >= neutral else (limited - neutral) / (neutral - low)
            value = round(fraction * DUTY_RAW_MAX)
            cmd[esc] = -value if flip else value
        self._counts["pwm_off"] += off
        self._counts["clamped"] += clamped
        return self._send(tuple(cmd))

    def send_normalized(self, values: Sequence[float], now_ns: int) -> tuple[int, ...] | None:
        """One RawCommand from six −1…1 values; the command sent, or None."""
        self._check_length(values)
        if not all(map(math.isfinite, values)):
            self._counts["rejected_non_finite"] += 1
            return None
        fractions = [-1.0 if v < -1.0 else 1.0 if v > 1.0 else v for v in values]
        self._counts["clamped"] += sum(f != v for f, v in zip(fractions, values))
        return self._send(fractions_to_command(fractions, self.params))

    def poll(self, now_ns: int) -> None:
        """Take every pending frame; keep the latest Status per ESC index and NodeStatus per node."""
        now_us = now_ns // 1000
        frames = self._port.receive(self._counts)
        if frames:
            tap = self.tap
            if tap is not None:
                tap.received_frames(frames)
            counts = self._counts
            statuses = self.statuses
            for transfer in self._rx.accept_frames(now_us, frames):
                if transfer.data_type_id == ESC_STATUS_ID:
                    status = decode_esc_status(transfer.payload)
                    if status.esc_index >= N_ESC:
                        counts["status_bad_index"] += 1
                        continue
                    statuses[status.esc_index] = _new_reading(StatusReading, (now_ns, transfer.source_node_id, status))
                    counts["statuses"] += 1
                else:
                    self.node_statuses[transfer.source_node_id] = decode_node_status(transfer.payload)
                    counts["node_statuses"] += 1
        self._rx.expire(now_us)

    def _check_length(self, values: Sequence[float]) -> None:
        if len(values) != N_ESC:
            raise ValueError(f"{N_ESC} actuator channels expected, got {len(values)}")

    def _send(self, cmd: tuple[int, ...]) -> tuple[int, ...]:
        sent = self._port.send(self._raw_command_tx.frames(encode_raw_command(cmd)), self._counts)
        tap = self.tap
        if tap is not None:
            tap.sent_frames(sent)
        self._counts["commands_sent"] += 1
        return cmd
