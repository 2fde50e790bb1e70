"""The paper's extended Kalman filter (§3) on filterpy, fed by every sensor at its own rate.

State x = [ψ, ψ̇, x, y, u, u̇] (rad, rad/s, m north, m east, m/s, m/s²), process model
eq. (25) (kinematic, no sway), measurement rows of eq. (26), R of eq. (27), Q of eq. (28),
x̂₀ and P₀ of §3 — all from ``EkfParams``.

Fusion. Each measurement first predicts the filter to its own time stamp (eq. 25's Δt is
the time since the previous measurement, i.e. the sensor period), then is folded in by
SEQUENTIAL SCALAR updates, one per row of eq. (26), each with its own diagonal entry of R:

| measurement          | row(s) of H        | rate (plant default) |
|----------------------|--------------------|----------------------|
| HeadingMeasurement   | ψ                  | 250 Hz (magnetometer)|
| ImuMeasurement       | ψ̇ = gyro z; u̇ = accel x | 250 Hz          |
| VelocityMeasurement  | u = DVL body x     | 10 Hz                |
| PositionFix          | x, y (one 2-D gate)| 5 Hz, surfaced only  |

With a diagonal R, sequential scalar updates give the same posterior as one vector update
and need no matrix inverse. The accelerometer reads specific force in body FRD; for a
level vehicle its x component is u̇ − v·r + w·q (no gravity along x at zero pitch), and
the decoupled model of §2.8 has v = w = 0, so u̇ ≈ accel_x. A pitch θ would leak g·sin θ
into it; the vehicle is "stable in roll and pitch" (§2.8), so that is ignored.

Heave is not in the paper's filter (§4 leaves it out): ``DepthFilter`` below is a separate
two-state filter [depth, depth rate] on the pressure depth, so the EKF stays eq. (25).

Health: every scalar update passes a χ² innovation gate (rejections counted per channel;
a run of rejections in a row re-initialises that channel's states from the measurement,
counted as a reset — a surfacing after a long dive must be able to pull the position back);
non-finite measurements are dropped and counted; the covariance is bounded (per-state
sigma and trace limits) and the state checked for NaN; ``health()`` says why not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from cuv_hil.autopilot.estimate import Health, NavEstimate
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    Measurement,
    PositionFix,
    VelocityMeasurement,
)
from cuv_hil.autopilot.params import ChannelParams, DepthFilterParams, EkfParams
from cuv_hil.geo import wrap_pi

PSI, PSI_DOT, X, Y, U, U_DOT = range(6)
STATE_NAMES = ("heading_rad", "yaw_rate_rads", "north_m", "east_m", "surge_mps", "surge_accel_mps2")


# --------------------------------------------------------------------------- eq. (25)


def process_model(x: np.ndarray, dt_s: float) -> np.ndarray:
    """f(x) of eq. (25) without noise; ``x`` of shape (6, 1); returns a new array, ψ wrapped."""
    psi, psi_dot, north, east, u, u_dot = x.ravel().tolist()
    c, s = math.cos(psi), math.sin(psi)
    ds = dt_s * u + 0.5 * dt_s * dt_s * u_dot  # distance travelled along the heading
    return np.array(
        [wrap_pi(psi + dt_s * psi_dot), psi_dot, north + c * ds, east + s * ds, u + dt_s * u_dot, u_dot]
    )[:, None]


def fill_process_jacobian(F: np.ndarray, x: np.ndarray, dt_s: float) -> None:
    """Write ∂f/∂x of eq. (25) at ``x`` into ``F`` (6×6, identity outside the entries set here)."""
    psi, _, _, _, u, u_dot = x.ravel().tolist()
    c, s = math.cos(psi), math.sin(psi)
    ds = dt_s * u + 0.5 * dt_s * dt_s * u_dot
    half_dt2 = 0.5 * dt_s * dt_s
    F[PSI, PSI_DOT] = dt_s
    F[X, PSI] = -s * ds
    F[X, U] = dt_s * c
    F[X, U_DOT] = half_dt2 * c
    F[Y, PSI] = c * ds
    F[Y, U] = dt_s * s
    F[Y, U_DOT] = half_dt2 * s
    F[U, U_DOT] = dt_s


def process_jacobian(x: np.ndarray, dt_s: float) -> np.ndarray:
    """∂f/∂x of eq. (25) at ``x`` as a new 6×6 array."""
    F = np.eye(6)
    fill_process_jacobian(F, x, dt_s)
    return F


# --------------------------------------------------------------------------- the filter


class SurgeYawEkf(ExtendedKalmanFilter):
    """filterpy's EKF with eq. (25) as a nonlinear predict and scalar (and 2-D) gated updates.

    ``propagate(dt_s)`` sets ``F`` to the Jacobian at the current state and ``Q`` for ``dt_s``,
    then runs filterpy's own ``predict()``, whose ``predict_x`` is overridden with f(x) (filterpy's
    is linear, F·x). ``x_prior``/``P_prior`` are kept by filterpy's predict; the scalar updates
    do not maintain ``x_post``/``P_post``/``K``/``S`` (read ``x`` and ``P``).
    """

    def __init__(self, params: EkfParams) -> None:
        super().__init__(dim_x=6, dim_z=4)
        self.x = np.array(params.initial_state, dtype=float).reshape(6, 1)
        self.P = np.diag(np.array(params.initial_covariance_diag, dtype=float))
        self.set_noise(params)
        self._dt_s = 0.0
        self._col, self._gain, self._outer = np.empty(6), np.empty(6), np.empty((6, 6))

    def set_noise(self, params: EkfParams) -> None:
        """R of eq. (27) and Q of eq. (28) (per second); Q is rebuilt at the next prediction."""
        self.R = np.diag([c.sigma**2 for c in (params.channels.heading, params.channels.yaw_rate,
                                              params.channels.surge_velocity, params.channels.surge_accel)])
        self._q_per_s = np.diag(np.array(params.process_noise_diag, dtype=float)) / params.process_noise_period_s
        self._q_dt_s = -1.0  # the dt the current self.Q was built for

    def predict_x(self, u: object = 0) -> None:
        self.x = process_model(self.x, self._dt_s)

    def propagate(self, dt_s: float) -> None:
        """Predict ``dt_s`` seconds ahead: x = f(x), P = F P Fᵀ + Q·dt/period."""
        fill_process_jacobian(self.F, self.x, dt_s)
        if dt_s != self._q_dt_s:
            self.Q = self._q_per_s * dt_s
            self._q_dt_s = dt_s
        self._dt_s = dt_s
        self.predict()

    def innovation(self, index: int, z: float, variance: float, angular: bool) -> tuple[float, float]:
        """(residual, innovation variance) of a scalar measurement of state ``index``."""
        y = z - self.x[index, 0]
        return (wrap_pi(y) if angular else y), self.P[index, index] + variance

    def update_scalar(self, index: int, y: float, s: float) -> None:
        """Fold in a scalar measurement of state ``index`` with residual ``y`` and innovation variance ``s``.

        H is a unit row, so PHᵀ is a column of P and the gain K = PHᵀ/s needs one division;
        P −= PHᵀ·Kᵀ keeps P symmetric (its outer product is of one column with itself, scaled).
        The filter's own work buffers are reused: no allocation but the tiny K·y.
        """
        col, gain, outer = self._col, self._gain, self._outer
        np.copyto(col, self.P[:, index])
        np.multiply(col, 1.0 / s, out=gain)
        self.x[:, 0] += gain * y
        np.multiply.outer(col, gain, out=outer)
        np.subtract(self.P, outer, out=self.P)
        if index == PSI:
            self.x[PSI, 0] = wrap_pi(self.x[PSI, 0])

    def position_innovation(self, north_m: float, east_m: float, variance: float) -> tuple[float, float, float]:
        """(north residual, east residual, squared Mahalanobis distance) of a 2-D fix (2×2 S inverted in closed form)."""
        P = self.P
        yn, ye = north_m - self.x[X, 0], east_m - self.x[Y, 0]
        a, b, d = P[X, X] + variance, P[X, Y], P[Y, Y] + variance
        det = a * d - b * b
        return yn, ye, (d * yn * yn - 2.0 * b * yn * ye + a * ye * ye) / det

    def reset_states(self, indices: tuple[int, ...], values: tuple[float, ...], variance: float) -> None:
        """Re-initialise ``indices`` to ``values``, uncorrelated, with ``variance`` each."""
        for i, v in zip(indices, values):
            self.x[i, 0] = v
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
            self.P[i, i] = variance


# --------------------------------------------------------------------------- heave


class DepthFilter:
    """Two-state Kalman filter [depth_m, depth_rate_mps] (constant velocity, white acceleration).

    Initialised from the first depth reading (rate 0); predicts to each reading's time stamp.
    Plain floats: a 2×2 problem needs no matrices.
    """

    def __init__(self, params: DepthFilterParams) -> None:
        self._p = params
        self._r = params.depth_sigma_m**2
        self._q = params.accel_noise_mps2**2
        self.t_ns: int | None = None
        self.depth_m = 0.0
        self.rate_mps = 0.0
        self._p11 = self._p12 = self._p22 = 0.0
        self.rejected = 0
        self.resets = 0
        self._in_a_row = 0

    def retune(self, params: DepthFilterParams) -> None:
        """New noise and gate from the next reading on; the estimate and its covariance kept."""
        self._p = params
        self._r = params.depth_sigma_m**2
        self._q = params.accel_noise_mps2**2

    def _initialise(self, t_ns: int, depth_m: float) -> None:
        self.t_ns = t_ns
        self.depth_m, self.rate_mps = depth_m, 0.0
        self._p11, self._p12, self._p22 = self._r, 0.0, self._p.initial_rate_sigma_mps**2

    def update(self, t_ns: int, depth_m: float) -> bool:
        """Predict to ``t_ns`` and fold in ``depth_m``; False when the gate rejected it."""
        if self.t_ns is None:
            self._initialise(t_ns, depth_m)
            return True
        dt = max(0.0, (t_ns - self.t_ns) * 1e-9)
        self.t_ns = max(self.t_ns, t_ns)
        q = self._q
        self.depth_m += dt * self.rate_mps
        p11 = self._p11 + dt * (2.0 * self._p12 + dt * self._p22) + q * dt**3 / 3.0
        p12 = self._p12 + dt * self._p22 + q * dt * dt / 2.0
        p22 = self._p22 + q * dt
        y = depth_m - self.depth_m
        s = p11 + self._r
        if y * y / s > self._p.gate_chi2:
            self._p11, self._p12, self._p22 = p11, p12, p22
            self.rejected += 1
            self._in_a_row += 1
            if self._in_a_row >= self._p.reset_after_rejections:
                self._initialise(t_ns, depth_m)
                self.resets += 1
                self._in_a_row = 0
            return False
        self._in_a_row = 0
        k1, k2 = p11 / s, p12 / s
        self.depth_m += k1 * y
        self.rate_mps += k2 * y
        self._p11, self._p12, self._p22 = p11 - k1 * p11, p12 - k1 * p12, p22 - k2 * p12
        return True

    def sigma_m(self) -> float:
        return math.sqrt(self._p11)


# --------------------------------------------------------------------------- the estimator


@dataclass(slots=True)
class _Channel:
    """One measurement channel's noise, gate and counters."""

    params: ChannelParams
    variance: float
    rejected: int = 0
    in_a_row: int = 0
    resets: int = 0
    invalid: int = 0
    seen: bool = False


class EkfEstimator:
    """The EKF with heave: measurements in, ``NavEstimate`` and ``Health`` out (``estimate.Estimator``)."""

    def __init__(self, ekf: EkfParams, depth: DepthFilterParams) -> None:
        self._params = ekf
        self.filter = SurgeYawEkf(ekf)
        self.depth = DepthFilter(depth)
        self._depth_timeout_ns = int(depth.timeout_s * 1e9)
        self._imu_timeout_ns = int(ekf.health.imu_timeout_s * 1e9)
        self._max_var = np.array(ekf.health.max_sigma) ** 2
        ch = ekf.channels
        self._channels = {
            name: _Channel(c, c.sigma**2)
            for name, c in (("heading", ch.heading), ("yaw_rate", ch.yaw_rate), ("surge_velocity", ch.surge_velocity),
                            ("surge_accel", ch.surge_accel), ("position", ch.position))
        }
        self._depth_invalid = 0
        self._t_ns: int | None = None
        self._last_imu_ns: int | None = None
        self.late = 0  # measurements older than the filter's time: folded in without predicting back
        self._handlers = {
            ImuMeasurement: self._on_imu,
            HeadingMeasurement: self._on_heading,
            VelocityMeasurement: self._on_velocity,
            PositionFix: self._on_position,
            DepthMeasurement: self._on_depth,
        }

    def retune(self, ekf: EkfParams, depth: DepthFilterParams) -> None:
        """New noise (R, Q), gates and health limits from the next measurement on; state, P and counters kept.

        ``initial_state``/``initial_covariance_diag`` only matter at the start and are not re-applied.
        """
        self._params = ekf
        self.filter.set_noise(ekf)
        for name, ch in self._channels.items():
            ch.params = getattr(ekf.channels, name)
            ch.variance = ch.params.sigma**2
        self.depth.retune(depth)
        self._depth_timeout_ns = int(depth.timeout_s * 1e9)
        self._imu_timeout_ns = int(ekf.health.imu_timeout_s * 1e9)
        self._max_var = np.array(ekf.health.max_sigma) ** 2

    # ---- input

    def on_measurement(self, m: Measurement) -> None:
        self._handlers[type(m)](m)

    def _advance(self, t_ns: int) -> None:
        if self._t_ns is None:
            self._t_ns = t_ns
            return
        if t_ns > self._t_ns:
            self.filter.propagate((t_ns - self._t_ns) * 1e-9)
            self._t_ns = t_ns
        elif t_ns < self._t_ns:
            self.late += 1

    def _scalar(self, name: str, index: int, z: float, angular: bool = False) -> None:
        ch = self._channels[name]
        y, s = self.filter.innovation(index, z, ch.variance, angular)
        if y * y > ch.params.gate_chi2 * s:
            ch.rejected += 1
            ch.in_a_row += 1
            if ch.in_a_row >= ch.params.reset_after_rejections:
                self.filter.reset_states((index,), (z,), ch.variance)
                ch.resets += 1
                ch.in_a_row = 0
            return
        ch.in_a_row = 0
        ch.seen = True
        self.filter.update_scalar(index, y, s)

    def _on_imu(self, m: ImuMeasurement) -> None:
        rate, accel = m.gyro_rads[2], m.accel_mps2[0]
        rate_ok, accel_ok = math.isfinite(rate), math.isfinite(accel)
        if not rate_ok:
            self._channels["yaw_rate"].invalid += 1
        if not accel_ok:
            self._channels["surge_accel"].invalid += 1
        if not (rate_ok or accel_ok):
            return
        self._advance(m.t_ns)
        self._last_imu_ns = m.t_ns if self._last_imu_ns is None else max(self._last_imu_ns, m.t_ns)
        if rate_ok:
            self._scalar("yaw_rate", PSI_DOT, rate)
        if accel_ok:
            self._scalar("surge_accel", U_DOT, accel)

    def _on_heading(self, m: HeadingMeasurement) -> None:
        if not math.isfinite(m.heading_rad):
            self._channels["heading"].invalid += 1
            return
        self._advance(m.t_ns)
        self._scalar("heading", PSI, m.heading_rad, angular=True)

    def _on_velocity(self, m: VelocityMeasurement) -> None:
        u = m.velocity_body_mps[0]
        if not math.isfinite(u):
            self._channels["surge_velocity"].invalid += 1
            return
        self._advance(m.t_ns)
        self._scalar("surge_velocity", U, u)

    def _on_position(self, m: PositionFix) -> None:
        ch = self._channels["position"]
        if not (math.isfinite(m.north_m) and math.isfinite(m.east_m) and math.isfinite(m.sigma_m)):
            ch.invalid += 1
            return
        self._advance(m.t_ns)
        variance = max(ch.params.sigma, m.sigma_m) ** 2
        yn, ye, d2 = self.filter.position_innovation(m.north_m, m.east_m, variance)
        if d2 > ch.params.gate_chi2:
            ch.rejected += 1
            ch.in_a_row += 1
            if ch.in_a_row >= ch.params.reset_after_rejections:
                self.filter.reset_states((X, Y), (m.north_m, m.east_m), variance)
                ch.resets += 1
                ch.in_a_row = 0
            return
        ch.in_a_row = 0
        ch.seen = True
        # sequential: the east residual is taken again after the north update moved x, y
        self.filter.update_scalar(X, yn, self.filter.P[X, X] + variance)
        y, s = self.filter.innovation(Y, m.east_m, variance, angular=False)
        self.filter.update_scalar(Y, y, s)

    def _on_depth(self, m: DepthMeasurement) -> None:
        if not math.isfinite(m.depth_m):
            self._depth_invalid += 1
            return
        self.depth.update(m.t_ns, m.depth_m)

    # ---- output

    def estimate(self) -> NavEstimate | None:
        if not (self._channels["heading"].seen and self._channels["yaw_rate"].seen):
            return None
        x = self.filter.x[:, 0].tolist()
        P = self.filter.P
        have_depth = self.depth.t_ns is not None
        return NavEstimate(
            t_ns=self._t_ns if self._t_ns is not None else 0,
            heading_rad=x[PSI],
            yaw_rate_rads=x[PSI_DOT],
            north_m=x[X],
            east_m=x[Y],
            surge_mps=x[U],
            surge_accel_mps2=x[U_DOT],
            position_sigma_m=math.sqrt(max(P[X, X], P[Y, Y], 0.0)),
            depth_m=self.depth.depth_m if have_depth else None,
            depth_rate_mps=self.depth.rate_mps if have_depth else None,
        )

    def health(self, now_ns: int | None = None) -> Health:
        reason = self._problem(now_ns)
        depth_reason = self._depth_problem(now_ns)
        return Health(
            healthy=reason is None,
            reason=reason or "ok",
            rejected={**{n: c.rejected for n, c in self._channels.items()}, "depth": self.depth.rejected},
            resets={**{n: c.resets for n, c in self._channels.items()}, "depth": self.depth.resets},
            invalid={**{n: c.invalid for n, c in self._channels.items()}, "depth": self._depth_invalid},
            depth_ok=depth_reason is None,
            depth_reason=depth_reason or "ok",
        )

    def _problem(self, now_ns: int | None) -> str | None:
        if self._t_ns is None or self.estimate() is None:
            return "no estimate yet (needs heading and IMU)"
        x, P = self.filter.x, self.filter.P
        if not (np.isfinite(x).all() and np.isfinite(P).all()):
            return "EKF state or covariance is not finite"
        var = np.diagonal(P)
        over = np.flatnonzero(var > self._max_var)
        if over.size:
            i = int(over[0])
            return f"EKF {STATE_NAMES[i]} sigma {math.sqrt(var[i]):.3g} > {math.sqrt(self._max_var[i]):.3g}"
        trace = float(var.sum())
        if trace > self._params.health.max_trace:
            return f"EKF covariance trace {trace:.4g} > {self._params.health.max_trace:.4g}"
        if now_ns is not None and self._last_imu_ns is not None and now_ns - self._last_imu_ns > self._imu_timeout_ns:
            return f"no IMU for {(now_ns - self._last_imu_ns) * 1e-9:.3g} s"
        return None

    def _depth_problem(self, now_ns: int | None) -> str | None:
        if self.depth.t_ns is None:
            return "no depth reading yet"
        if now_ns is not None and now_ns - self.depth.t_ns > self._depth_timeout_ns:
            return f"no depth reading for {(now_ns - self.depth.t_ns) * 1e-9:.3g} s"
        return None
