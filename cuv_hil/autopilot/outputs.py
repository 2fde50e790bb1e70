"""Duty cycles → the actuator message of the HIL link (pure).

PWM: ``allocation.duty_pct_to_pwm_us`` (1100…1900 µs ↔ −100…+100 % with the shipped
map, sign flipped on reversed thrusters); HIL_ACTUATOR_CONTROLS: duty/100
in −1…1 with ``mode`` bit 128 set while armed. Thruster i goes to output channel
``channels[i]``; channels not driven are 0 (no pulse) / 0.0.
"""

from __future__ import annotations

from typing import Callable, Sequence

from cuv_hil.autopilot.allocation import duty_pct_to_pwm_us
from cuv_hil.autopilot.params import PwmMapParams
from cuv_hil.autopilot.process_params import OutputParams
from cuv_hil.mavlink import hil


def by_channel(values: Sequence, channels: Sequence[int], fill) -> list:
    out = [fill] * max(channels)
    for v, c in zip(values, channels):
        out[c - 1] = v
    return out


def _servo_output_raw(time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
    duty = duty_pct if armed else (0.0,) * 6
    values = [duty_pct_to_pwm_us(d, pwm, rev) for d, rev in zip(duty, pwm.reversed)]
    return hil.servo_output_raw(time_usec, by_channel(values, out.channels, 0))


def _hil_actuator_controls(time_usec: int, duty_pct: Sequence[float], armed: bool, out: OutputParams, pwm: PwmMapParams):
    controls = [(-d if rev else d) / 100.0 if armed else 0.0 for d, rev in zip(duty_pct, pwm.reversed)]
    return hil.hil_actuator_controls(
        time_usec, by_channel(controls, out.channels, 0.0), armed=armed, lockstep=out.lockstep_flag
    )


ENCODERS: dict[str, Callable] = {
    "servo_output_raw": _servo_output_raw,
    "hil_actuator_controls": _hil_actuator_controls,
}
