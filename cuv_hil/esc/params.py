"""Parameters of the CAN bus, the ESC nodes, the motor model and the PWM→DroneCAN gateway.

Numbers live in ``configs/esc/default.yaml`` with their units and sources; the defaults
here are the same values so a model can be built without a file (tests, the C binding).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from cuv_hil.config import Model

N_ESC = 6  # ESC index 0 HL, 1 HR, 2 VFL, 3 VFR, 4 VBL, 5 VBR (DESIGN.md)


class BusParams(Model):
    """A python-can bus: any interface python-can knows (virtual, socketcan, udp_multicast, inproc, …).

    ``virtual`` is python-can's own in-process bus (the default); ``inproc`` is this package's
    (``cuv_hil/esc/inproc_bus.py``), the same semantics with one copy per frame instead of one per receiver.
    """

    interface: str = "virtual"
    channel: str = "cuv-hil"
    bitrate_bps: int | None = Field(default=None, gt=0)  # only for interfaces with a real bit rate


class EscNodeParams(Model):
    """One ESC node's firmware settings (docs/esc_node.md); integers, as the firmware has them."""

    ramp_rate_raw_per_s: int = Field(default=32764, gt=0, le=1 << 32)
    command_timeout_us: int = Field(default=500_000, gt=0)
    status_period_us: int = Field(default=100_000, gt=0)
    node_status_period_us: int = Field(default=1_000_000, gt=0)
    command_source_node_ids: tuple[int, ...] = ()  # empty: any source but the node itself

    @field_validator("command_source_node_ids")
    @classmethod
    def _node_ids(cls, ids: tuple[int, ...]) -> tuple[int, ...]:
        if any(not 1 <= i <= 127 for i in ids):
            raise ValueError("node IDs are 1…127")
        return ids


class MotorParams(Model):
    """The assumed motor/thruster electrical model (``cuv_hil/esc/motor.py``)."""

    battery_voltage_v: float = Field(default=14.8, gt=0)
    battery_resistance_ohm: float = Field(default=0.02, ge=0)
    full_thrust_current_a: float = Field(default=21.0, gt=0)
    idle_current_a: float = Field(default=0.1, ge=0)
    full_thrust_rpm: float = Field(default=3500.0, gt=0)
    winding_resistance_ohm: float = Field(default=0.08, ge=0)
    thermal_resistance_k_per_w: float = Field(default=0.5, ge=0)
    thermal_time_constant_s: float = Field(default=60.0, gt=0)
    ambient_temperature_k: float = Field(default=288.15, gt=0)


class EscBankParams(Model):
    """The six emulated ESC nodes on one bus."""

    node_ids: tuple[int, ...] = (21, 22, 23, 24, 25, 26)
    node: EscNodeParams = EscNodeParams()
    motor: MotorParams = MotorParams()

    @field_validator("node_ids")
    @classmethod
    def _six_distinct(cls, ids: tuple[int, ...]) -> tuple[int, ...]:
        if len(ids) != N_ESC or len(set(ids)) != N_ESC or any(not 1 <= i <= 127 for i in ids):
            raise ValueError(f"{N_ESC} distinct node IDs in 1…127, one per ESC index")
        return ids


class GatewayParams(Model):
    """PWM or normalised actuator values → one RawCommand per actuator update."""

    node_id: int = Field(default=10, ge=1, le=127)
    pwm_min_us: float = 1100.0
    pwm_neutral_us: float = 1500.0
    pwm_max_us: float = 1900.0
    channel_to_esc: tuple[int, ...] = (0, 1, 2, 3, 4, 5)  # PWM channel i drives ESC index channel_to_esc[i]
    reversed: tuple[bool, ...] = (False,) * N_ESC  # per channel: flip the sign of its duty

    @model_validator(mode="after")
    def _consistent(self) -> "GatewayParams":
        if not self.pwm_min_us < self.pwm_neutral_us < self.pwm_max_us:
            raise ValueError("pwm_min_us < pwm_neutral_us < pwm_max_us")
        if sorted(self.channel_to_esc) != list(range(N_ESC)):
            raise ValueError(f"channel_to_esc must map the {N_ESC} channels onto ESC indices 0…{N_ESC - 1}, each once")
        if len(self.reversed) != N_ESC:
            raise ValueError(f"reversed needs {N_ESC} entries, one per channel")
        return self


class EscParams(Model):
    """``configs/esc/default.yaml``: the bus, the ESC bank and the gateway."""

    backend: Literal["python", "firmware"] = "python"  # the ESC node implementation in the loop
    bus: BusParams = BusParams()
    bank: EscBankParams = EscBankParams()
    gateway: GatewayParams = GatewayParams()

    @model_validator(mode="after")
    def _gateway_not_an_esc(self) -> "EscParams":
        if self.gateway.node_id in self.bank.node_ids:
            raise ValueError(f"gateway node_id {self.gateway.node_id} is also an ESC's node ID")
        return self
