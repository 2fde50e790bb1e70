"""What an estimator tells the guidance and control: the navigation estimate and its health.

Two estimators share this interface, chosen by the object handed to the ``Navigator``:
``ekf.EkfEstimator`` (the paper's §3 filter plus a heave filter) and
``raw_estimator.RawEstimator`` (the paper's "without EKF": raw measurements, dead reckoning).
An estimator may also take a HIL_SENSOR tick whole, ``on_sensor_sample(sample) -> int`` (the EKF
does; the navigator feeds the others the sample's measurements one by one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

from cuv_hil.autopilot.frozen import fast_constructor
from cuv_hil.autopilot.measurements import Measurement


@dataclass(frozen=True, slots=True)
class NavEstimate:
    t_ns: int  # time of the newest measurement folded in
    heading_rad: float  # ψ, wrapped to (-pi, pi]
    yaw_rate_rads: float  # ψ̇ (= r for a level vehicle)
    north_m: float  # x of eq. (25)
    east_m: float  # y of eq. (25)
    surge_mps: float  # u
    surge_accel_mps2: float  # u̇
    position_sigma_m: float  # 1-sigma radius of the horizontal position (sqrt of the larger variance)
    depth_m: float | None  # None: no depth estimate (no reading yet, or readings stopped)
    depth_rate_mps: float | None


@dataclass(frozen=True, slots=True)
class Health:
    healthy: bool  # the horizontal estimate (heading, rate, position, surge)
    reason: str  # "ok" or what is wrong, one line for the mode machine and the GCS
    depth_ok: bool  # the heave channel, judged apart: a 2-D run has no depth and needs none
    depth_reason: str
    rejected: dict[str, int] = field(default_factory=dict)  # innovation-gate rejections per channel
    resets: dict[str, int] = field(default_factory=dict)  # channel re-initialisations after rejections in a row
    invalid: dict[str, int] = field(default_factory=dict)  # non-finite measurements dropped per channel


new_estimate: Callable[..., NavEstimate] = fast_constructor(NavEstimate)  # NavEstimate(...), fields in order
new_health: Callable[..., Health] = fast_constructor(Health)  # Health(...), fields in order


class Estimator(Protocol):
    def on_measurement(self, m: Measurement) -> None:
        """Fold one measurement in (predicting to its time stamp first where the estimator predicts)."""

    def estimate(self) -> NavEstimate | None:
        """The current estimate, or None before heading and rate have been measured."""

    def health(self, now_ns: int | None = None) -> Health:
        """Whether the estimate can be trusted; with ``now_ns`` also whether its inputs are fresh."""
