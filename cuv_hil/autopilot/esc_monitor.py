"""The ESCs' telemetry as the autopilot hears it (ESC_STATUS on the HIL link): battery and dead ESCs.

Each ESC_STATUS carries four ESCs; a NaN voltage means the plant had no fresh esc.Status
from that ESC. An ESC is dead when its last fresh status is older than ``timeout_ns``
(or it never sent one after the first message arrived). The battery is what the ESCs
see: their mean bus voltage and the sum of their currents.
"""

from __future__ import annotations

import math

from cuv_hil.mavlink import hil
from cuv_hil.mavlink.gcs.vehicle import Battery

N_ESC = 6  # HL, HR, VFL, VFR, VBL, VBR


class EscMonitor:
    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = timeout_ns
        self._latest: list[hil.EscTelemetry | None] = [None] * N_ESC
        self._fresh_ns: list[int | None] = [None] * N_ESC
        self._first_ns: int | None = None
        self.messages = 0
        self.bad = 0  # ESC_STATUS whose index is not the first of a group of four of our ESCs: dropped

    def on_status(self, msg, t_ns: int) -> None:
        if msg.index % hil.ESCS_PER_MESSAGE or msg.index >= N_ESC:
            self.bad += 1
            return
        self.messages += 1
        if self._first_ns is None:
            self._first_ns = t_ns
        for esc in hil.parse_esc_status(msg, N_ESC):
            if math.isfinite(esc.voltage_v) and math.isfinite(esc.current_a):
                self._latest[esc.index] = esc
                self._fresh_ns[esc.index] = t_ns

    def dead(self, now_ns: int) -> tuple[int, ...]:
        """The ESCs with no fresh status for longer than the timeout (none before any message)."""
        if self._first_ns is None:
            return ()
        return tuple(
            i for i, seen in enumerate(self._fresh_ns)
            if now_ns - (seen if seen is not None else self._first_ns) > self.timeout_ns
        )

    def battery(self, now_ns: int) -> Battery | None:
        dead = set(self.dead(now_ns))
        alive = [e for i, e in enumerate(self._latest) if e is not None and i not in dead]
        if not alive:
            return None
        return Battery(
            voltage_v=sum(e.voltage_v for e in alive) / len(alive),
            current_a=sum(e.current_a for e in alive),
            remaining_pct=-1,  # the ESCs do not know the pack's charge
        )
