"""The paper's "without EKF" (Fig. 6/7): the controller is fed the raw, noisy measurements.

Exactly:
- heading        = the last raw magnetometer heading (``HeadingMeasurement``), unfiltered;
- yaw rate       = the last raw gyro z (``ImuMeasurement.gyro_rads[2]``);
- surge speed    = the last raw DVL body x (``VelocityMeasurement.velocity_body_mps[0]``);
- surge accel.   = the last raw accelerometer x (specific force, level-vehicle approximation);
- position       = dead reckoning: at every heading measurement the position advances by
                   last raw DVL surge speed × time since the previous heading measurement,
                   along the raw heading just measured (rectangle rule; surge only, the
                   same no-sway kinematics as eq. 25, so the comparison is about filtering,
                   not about the model); a GPS fix replaces the position outright;
- depth          = the last raw pressure depth; depth rate = the difference of the last two.

No gating and no covariance (``position_sigma_m`` is 0.0: not known), and the health is "ok" once heading and rate have arrived (only staleness, with a
time given, makes it unhealthy). Non-finite readings are dropped and counted, as in the EKF.
"""

from __future__ import annotations

import math

from cuv_hil.autopilot.estimate import Health, NavEstimate, new_estimate, new_health
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    Measurement,
    PositionFix,
    VelocityMeasurement,
)

_CHANNELS = ("heading", "yaw_rate", "surge_velocity", "surge_accel", "position", "depth")


class RawEstimator:
    """Raw measurements and dead reckoning behind the ``estimate.Estimator`` interface."""

    def __init__(self, imu_timeout_s: float, depth_timeout_s: float) -> None:
        self._imu_timeout_ns = int(imu_timeout_s * 1e9)
        self._depth_timeout_ns = int(depth_timeout_s * 1e9)
        self._t_ns: int | None = None
        self._heading_t_ns: int | None = None
        self._imu_t_ns: int | None = None
        self._depth_t_ns: int | None = None
        self._heading = 0.0
        self._rate = 0.0
        self._accel = 0.0
        self._surge = 0.0
        self._north = 0.0
        self._east = 0.0
        self._depth: float | None = None
        self._depth_rate: float | None = None
        self._invalid = dict.fromkeys(_CHANNELS, 0)
        self._invalid_changes = 0  # bumped with every invalid count: the Health answered last holds until then
        self._health_key: tuple | None = None
        self._health: Health | None = None
        self._handlers = {
            ImuMeasurement: self._on_imu,
            HeadingMeasurement: self._on_heading,
            VelocityMeasurement: self._on_velocity,
            PositionFix: self._on_position,
            DepthMeasurement: self._on_depth,
        }

    def on_measurement(self, m: Measurement) -> None:
        self._handlers[type(m)](m)

    def _count_invalid(self, channel: str) -> None:
        self._invalid[channel] += 1
        self._invalid_changes += 1

    def _seen(self, t_ns: int) -> None:
        self._t_ns = t_ns if self._t_ns is None else max(self._t_ns, t_ns)

    def _on_imu(self, m: ImuMeasurement) -> None:
        rate, accel = m.gyro_rads[2], m.accel_mps2[0]
        if math.isfinite(rate):
            self._rate = rate
            self._imu_t_ns = m.t_ns
            self._seen(m.t_ns)
        else:
            self._count_invalid("yaw_rate")
        if math.isfinite(accel):
            self._accel = accel
        else:
            self._count_invalid("surge_accel")

    def _on_heading(self, m: HeadingMeasurement) -> None:
        if not math.isfinite(m.heading_rad):
            self._count_invalid("heading")
            return
        if self._heading_t_ns is not None and m.t_ns > self._heading_t_ns:
            dt = (m.t_ns - self._heading_t_ns) * 1e-9
            self._north += self._surge * dt * math.cos(m.heading_rad)
            self._east += self._surge * dt * math.sin(m.heading_rad)
        self._heading = m.heading_rad
        self._heading_t_ns = m.t_ns
        self._seen(m.t_ns)

    def _on_velocity(self, m: VelocityMeasurement) -> None:
        u = m.velocity_body_mps[0]
        if not math.isfinite(u):
            self._count_invalid("surge_velocity")
            return
        self._surge = u
        self._seen(m.t_ns)

    def _on_position(self, m: PositionFix) -> None:
        if not (math.isfinite(m.north_m) and math.isfinite(m.east_m)):
            self._count_invalid("position")
            return
        self._north, self._east = m.north_m, m.east_m
        self._seen(m.t_ns)

    def _on_depth(self, m: DepthMeasurement) -> None:
        if not math.isfinite(m.depth_m):
            self._count_invalid("depth")
            return
        if self._depth is not None and self._depth_t_ns is not None and m.t_ns > self._depth_t_ns:
            self._depth_rate = (m.depth_m - self._depth) / ((m.t_ns - self._depth_t_ns) * 1e-9)
        elif self._depth_rate is None:
            self._depth_rate = 0.0
        self._depth, self._depth_t_ns = m.depth_m, m.t_ns

    def estimate(self) -> NavEstimate | None:
        if self._heading_t_ns is None or self._imu_t_ns is None:
            return None
        return new_estimate(  # NavEstimate's fields in order (position_sigma_m 0.0: not known)
            self._t_ns if self._t_ns is not None else 0,
            self._heading, self._rate, self._north, self._east, self._surge, self._accel, 0.0,
            self._depth, self._depth_rate,
        )

    def health(self, now_ns: int | None = None) -> Health:
        if self._heading_t_ns is None or self._imu_t_ns is None:
            reason: str | None = "no estimate yet (needs heading and IMU)"
        elif now_ns is not None and self._imu_t_ns is not None and now_ns - self._imu_t_ns > self._imu_timeout_ns:
            reason = f"no IMU for {(now_ns - self._imu_t_ns) * 1e-9:.3g} s"
        else:
            reason = None
        if self._depth_t_ns is None:
            depth_reason: str | None = "no depth reading yet"
        elif now_ns is not None and now_ns - self._depth_t_ns > self._depth_timeout_ns:
            depth_reason = f"no depth reading for {(now_ns - self._depth_t_ns) * 1e-9:.3g} s"
        else:
            depth_reason = None
        key = (reason, depth_reason, self._invalid_changes)
        if key != self._health_key:  # else the same verdict and counts: the same (immutable) answer
            zeros = dict.fromkeys(_CHANNELS, 0)
            self._health_key = key
            self._health = new_health(  # Health's fields in order
                reason is None, reason or "ok", depth_reason is None, depth_reason or "ok",
                zeros, dict(zeros), dict(self._invalid),
            )
        return self._health
