"""Thrust allocation: forces and moments → thruster thrusts → duty cycles.

(Written by the HIL-loop integrator ahead of the navigation stack, which owns this
file: only the inverse thruster fit the process loop needs.)
"""

from __future__ import annotations

from cuv_hil.autopilot.params import ThrusterFitParams


def thrust_to_duty_pct(thrust_n: float, fit: ThrusterFitParams) -> float:
    """Inverse of §2.8's τ = sign(D)·max(0, slope·|D| − offset), saturated at ±max_duty.

    A demand smaller than ``fit.min_thrust_n`` gives 0 % (not the dead-band edge), so
    noise around zero does not switch the thruster on and off.
    """
    magnitude = abs(thrust_n)
    if magnitude < fit.min_thrust_n:
        return 0.0
    duty = min((magnitude + fit.offset_n) / fit.slope_n_per_pct, fit.max_duty_pct)
    return duty if thrust_n > 0 else -duty
