"""Parameters of the plant's bridge loop (the HIL link side of the plant process)."""

from __future__ import annotations

from pydantic import Field

from cuv_hil.config import Model


class BridgeParams(Model):
    link: str = "udpout:127.0.0.1:14560"  # pymavlink connection string to the autopilot
    system_id: int = Field(default=1, ge=1, le=254)  # the plant's MAVLink ids on the HIL link
    component_id: int = Field(default=51, ge=1, le=254)
    autopilot_system_id: int = Field(default=1, ge=1, le=254)  # only its actuator messages are accepted
    autopilot_component_id: int = Field(default=1, ge=1, le=254)
    tick_hz: float = Field(default=250.0, gt=0, le=1000)  # HIL_SENSOR rate; one lockstep exchange per tick
    send_truth: bool = True  # HIL_STATE_QUATERNION every tick
    # The actuator message's channels (1-based) that are the gateway's PWM channels 0..5, in that order.
    esc_channels: tuple[int, ...] = Field(default=(1, 2, 3, 4, 5, 6), min_length=6, max_length=6)
    pwm_min_us: int = Field(default=1000, ge=500, le=1500)
    pwm_max_us: int = Field(default=2000, ge=1500, le=2500)
    failsafe_timeout_s: float = Field(default=0.5, gt=0)  # simulated time without a usable command → zero thrust
    peer_timeout_s: float = Field(default=5.0, gt=0)  # wall time a lockstep tick waits for its answer
    startup_timeout_s: float = Field(default=30.0, gt=0)  # wall time for the first answer (peer starting up)
    spin_wait_s: float = Field(default=0.0, ge=0, le=0.1)  # busy-poll this long before sleeping on the link (0: never)
    esc_status_hz: float = Field(default=10.0, ge=0, le=100)  # ESC_STATUS forwarding rate (0: none)
    esc_status_max_age_s: float = Field(default=0.3, gt=0)  # an older esc.Status is forwarded as NaN (ESC silent)
    resend_s: float = Field(default=0.2, gt=0)  # wall time: a tick still unanswered after this is sent again

    @property
    def tick_ns(self) -> int:
        return round(1e9 / self.tick_hz)
