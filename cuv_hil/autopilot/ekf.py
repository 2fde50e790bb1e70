"""The paper's extended Kalman filter (§3) on filterpy, fed by every sensor at its own rate.

(filterpy's class is the base, its module imported at the first call into it: ``filterpy_base``.)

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
import struct
from dataclasses import dataclass

import numpy as np

from cuv_hil.autopilot.estimate import Health, NavEstimate, new_estimate, new_health
from cuv_hil.autopilot.filterpy_base import FilterpyEkf
from cuv_hil.autopilot.measurements import (
    DepthMeasurement,
    HeadingMeasurement,
    ImuMeasurement,
    Measurement,
    PositionFix,
    SensorSample,
    VelocityMeasurement,
    sample_measurements,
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
    half_dt2 = 0.5 * dt_s * dt_s
    _write_jacobian(F, math.cos(psi), math.sin(psi), dt_s * u + half_dt2 * u_dot, dt_s)


def _write_jacobian(F: np.ndarray, c: float, s: float, ds: float, dt_s: float) -> None:
    """The non-identity entries of eq. (25)'s Jacobian, from cos ψ, sin ψ and the distance run ``ds``."""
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


class _Floats:
    """A filterpy attribute kept as a flat list of Python floats by the hot path, a NumPy array when read.

    NumPy spends about a microsecond on each call into it for a 6×6 problem, which is most of the
    cost of a scalar update; plain floats do a unit-row update in a third of the time, with the very
    same IEEE operations (so the same bits). Reading the attribute builds the array once and hands
    it out as the value itself (in place changes, ``kf.x[0, 0] = …``, are seen by the next step);
    writing it stores the array. The filter's own steps then take it back as floats.
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape

    def __set_name__(self, owner: type, name: str) -> None:
        self.array, self.floats = f"_{name}_a", f"_{name}_l"

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        a = d.get(self.array)
        if a is None:
            a = np.array(d[self.floats], dtype=float).reshape(self.shape)
            d[self.array], d[self.floats] = a, None
        return a

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.array], obj.__dict__[self.floats] = value, None


class _OfUpdate:
    """A filterpy attribute of the last scalar update: ``x_post``, ``P_post``, ``K``, ``y``, ``S``, ``SI``,
    and filterpy's caches of the likelihoods (``_log_likelihood``, ``_likelihood``, ``_mahalanobis``).

    A scalar update stores one record, (x, P, K, y, S, 1/S) as floats, instead of nine attributes
    (three updates a tick made that a good part of an update). Reading an attribute builds its
    array from the newest record, once (kept while that record is the newest); a value written
    (filterpy's own ``update``, a user) stands until the next update's record replaces it, as
    filterpy's next update rebinds its attributes. The likelihood caches read None after an
    update: filterpy's properties then compute them from ``y`` and ``S``/``SI``, as after its own.
    """

    def __init__(self, field: int | None = None, shape: tuple[int, int] | None = None) -> None:
        self.field, self.shape = field, shape

    def __set_name__(self, owner: type, name: str) -> None:
        self.key = f"_{name}_of_update"

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        d = obj.__dict__
        record = d.get("_update")
        held = d.get(self.key)
        if held is not None and held[0] is record:
            return held[1]
        if self.field is None or record is None:
            return None
        value = record[self.field]
        a = np.array(value if type(value) is list else [value], dtype=float).reshape(self.shape)
        d[self.key] = (record, a)
        return a

    def __set__(self, obj, value) -> None:
        d = obj.__dict__
        d[self.key] = (d.get("_update"), value)


_RAW_6X6 = struct.Struct("36d")  # a 6×6 float64 array's buffer, row major (P into the prediction)
_cos, _sin, _remainder, _isfinite, _sqrt = math.cos, math.sin, math.remainder, math.isfinite, math.sqrt
_PI, _TAU = math.pi, math.tau
_dot, _add = np.dot, np.add


def unit_row_update(
    x: list[float], P: list[float], index: int, y: float, s: float
) -> tuple[list[float], list[float], list[float], float]:
    """(x, P, K, 1/s) after a scalar measurement of state ``index`` with residual ``y`` and innovation variance ``s``.

    ``x`` (6) and ``P`` (36, row major) as floats, not changed. K = P[:, i]/s (as col·(1/s)),
    x += K·y, P −= P[:, i]·Kᵀ: written out over the 36 entries because a loop or NumPy costs 2–4×
    more here; the same operations filterpy-style NumPy code does elementwise, so the same bits.
    The heading of the new state is wrapped when it is the state measured.
    """
    x0, x1, x2, x3, x4, x5 = x
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17,
     p18, p19, p20, p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35) = P
    inv = 1.0 / s
    c0, c1, c2, c3, c4, c5 = P[index::6]
    g0, g1, g2, g3, g4, g5 = gain = [c0 * inv, c1 * inv, c2 * inv, c3 * inv, c4 * inv, c5 * inv]
    if index == PSI:
        wrapped = _remainder(x0 + g0 * y, _TAU)  # wrap_pi
        x = [_PI if wrapped == -_PI else wrapped, x1 + g1 * y, x2 + g2 * y, x3 + g3 * y, x4 + g4 * y, x5 + g5 * y]
    else:
        x = [x0 + g0 * y, x1 + g1 * y, x2 + g2 * y, x3 + g3 * y, x4 + g4 * y, x5 + g5 * y]
    P = [p0 - c0 * g0, p1 - c0 * g1, p2 - c0 * g2, p3 - c0 * g3, p4 - c0 * g4, p5 - c0 * g5,
         p6 - c1 * g0, p7 - c1 * g1, p8 - c1 * g2, p9 - c1 * g3, p10 - c1 * g4, p11 - c1 * g5,
         p12 - c2 * g0, p13 - c2 * g1, p14 - c2 * g2, p15 - c2 * g3, p16 - c2 * g4, p17 - c2 * g5,
         p18 - c3 * g0, p19 - c3 * g1, p20 - c3 * g2, p21 - c3 * g3, p22 - c3 * g4, p23 - c3 * g5,
         p24 - c4 * g0, p25 - c4 * g1, p26 - c4 * g2, p27 - c4 * g3, p28 - c4 * g4, p29 - c4 * g5,
         p30 - c5 * g0, p31 - c5 * g1, p32 - c5 * g2, p33 - c5 * g3, p34 - c5 * g4, p35 - c5 * g5]
    return x, P, gain, inv


def _gated_rows_source(name: str, rows: tuple[int, ...], predict: bool = False) -> str:
    """Source of ``name(d, z₀, variance₀, gate₀, z₁, …)``: ``update_gated`` for each of ``rows`` in turn.

    ``d`` is the filter's ``__dict__``. The state stays in locals from one update to the next
    instead of the six- and 36-float lists each update builds and unpacks (a good part of a
    scalar update's cost), and only the last update's record is made. Each row is
    ``unit_row_update``'s very operations, in its order, so the same bits as the updates one by
    one (a row's own column entry is downdated last, so the others still read it as it was).
    Returns how many were folded in; fewer than the rows: the next one's gate turned it away.

    ``predict``: ``name(d, buffers, dt_s, z₀, …)`` first predicts ``dt_s`` ahead as ``propagate``
    does on the filter's own F and buffers (its very statements; x and P held as floats, Q built
    for ``dt_s``: the caller's to check), keeping the prior, and goes on from the locals.
    """
    xs = ", ".join(f"x{i}" for i in range(6))
    ps = ", ".join(f"p{i}" for i in range(36))
    params = ", ".join(f"z{k}, var{k}, gate{k}" for k in range(len(rows)))
    if predict:
        out = [f"def {name}(d, buffers, dt_s, {params}):",
               '    psi, psi_dot, north, east, u, u_dot = d["_x_l"]',
               "    c, s = _cos(psi), _sin(psi)",
               "    half_dt2 = 0.5 * dt_s * dt_s",
               "    ds = dt_s * u + half_dt2 * u_dot",
               "    F, FT, F_flat, P_in, FP, FPFT, FPFT_flat = buffers",
               '    d["_dt_s"] = dt_s',
               "    F_flat[1] = F_flat[29] = dt_s",
               "    F_flat[12], F_flat[16], F_flat[17] = -s * ds, dt_s * c, half_dt2 * c",
               "    F_flat[18], F_flat[22], F_flat[23] = c * ds, dt_s * s, half_dt2 * s",
               '    _pack_into(P_in, 0, *d["_P_l"])',
               "    _dot(F, P_in, FP)",
               "    _dot(FP, FT, FPFT)",
               '    _add(FPFT, d["Q"], FPFT)',
               "    P = FPFT_flat.tolist()",
               "    wrapped = _remainder(psi + dt_s * psi_dot, _TAU)",
               "    x = [_PI if wrapped == -_PI else wrapped, psi_dot, north + c * ds, east + s * ds, u + dt_s * u_dot,"
               " u_dot]",
               '    d["_x_prior_l"], d["_P_prior_l"] = x, P',
               '    d["_x_prior_a"] = d["_P_prior_a"] = None']
    else:
        out = [f"def {name}(d, {params}):",
               '    x, P = d["_x_l"], d["_P_l"]',
               "    if x is None:",
               '        x = d["_x_a"].ravel().tolist()',
               "    if P is None:",
               '        P = d["_P_a"].ravel().tolist()']
    out += [f"    {xs} = x", f"    {ps} = P"]

    def store(k: int) -> list[str]:  # the state after update k, and its record (update_gated's)
        return [f"    x, P = [{xs}], [{ps}]",
                '    d["_x_l"], d["_P_l"] = x, P',
                '    d["_x_a"] = d["_P_a"] = None',
                f'    d["_update"] = (x, P, [{", ".join(f"g{i}" for i in range(6))}], y{k}, s{k}, inv{k})']

    for k, index in enumerate(rows):
        out.append(f"    y{k} = z{k} - x{index}")
        if index == PSI:  # wrap_pi of the residual, as update_gated's angular=True
            out += [f"    y{k} = _remainder(y{k}, _TAU)", f"    if y{k} == -_PI:", f"        y{k} = _PI"]
        out += [f"    s{k} = p{index * 7} + var{k}", f"    if y{k} * y{k} > gate{k} * s{k}:"]
        if k:
            out += ["    " + line for line in store(k - 1)]
        elif predict:  # the prediction alone
            out += ['        d["_x_l"], d["_P_l"] = x, P', '        d["_x_a"] = d["_P_a"] = None']
        out += [f"        return {k}", f"    inv{k} = 1.0 / s{k}"]
        out += [f"    g{i} = p{i * 6 + index} * inv{k}" for i in range(6)]
        for i in range(6):
            if i == index == PSI:  # the heading wrapped when it is the state measured
                out += [f"    wrapped = _remainder(x0 + g0 * y{k}, _TAU)", "    x0 = _PI if wrapped == -_PI else wrapped"]
            else:
                out.append(f"    x{i} = x{i} + g{i} * y{k}")
        for r in range(6):
            own = r * 6 + index
            out += [f"    p{r * 6 + c} = p{r * 6 + c} - p{own} * g{c}" for c in range(6) if c != index]
            out.append(f"    p{own} = p{own} - p{own} * g{index}")
    out += store(len(rows) - 1) + [f"    return {len(rows)}"]
    return "\n".join(out) + "\n"


def _compile_gated_rows(name: str, rows: tuple[int, ...], predict: bool = False):
    namespace = {"_remainder": _remainder, "_TAU": _TAU, "_PI": _PI, "_cos": _cos, "_sin": _sin,
                 "_pack_into": _RAW_6X6.pack_into, "_dot": _dot, "_add": _add}
    exec(compile(_gated_rows_source(name, rows, predict), f"<ekf {name}>", "exec"), namespace)  # noqa: S102
    return namespace[name]


# A HIL_SENSOR tick's three scalars in the order the measurements come: gyro z, accel x (the IMU), heading.
rate_accel_heading_update = _compile_gated_rows("rate_accel_heading_update", (PSI_DOT, U_DOT, PSI))
predict_rate_accel_heading = _compile_gated_rows("predict_rate_accel_heading", (PSI_DOT, U_DOT, PSI), predict=True)


def _prediction_buffers(F: np.ndarray) -> tuple:
    """The prediction's own arrays, never handed out: F (filterpy's, C-contiguous), its transposed view
    and a flat memoryview of it (writing the Jacobian), P in, F·P, and F P Fᵀ + Q out (and flat)."""
    product = np.empty((6, 6))
    return F, F.T, memoryview(F).cast("B").cast("d"), np.empty((6, 6)), np.empty((6, 6)), product, product.reshape(36)


class SurgeYawEkf(FilterpyEkf):
    """filterpy's EKF with eq. (25) as a nonlinear predict and scalar (and 2-D) gated updates.

    ``propagate(dt_s)`` is filterpy's ``predict()`` with f(x) of eq. (25) for filterpy's linear
    F·x: F is set to the Jacobian at the current state and Q for ``dt_s``, then P = F P Fᵀ + Q
    (NumPy's ``dot``, as filterpy computes it). ``update_scalar`` is filterpy's update for H a
    unit row: PHᵀ is a column of P, so S = P[i, i] + r, K = PHᵀ/S needs one division and
    P −= PHᵀ·Kᵀ is a rank-1 downdate (no inverse, no I − KH product).

    filterpy's attributes stay what filterpy users read: after ``propagate``, ``x``, ``P``, ``F``,
    ``Q``, ``x_prior``, ``P_prior``; after ``update_scalar``, ``x``, ``P``, ``x_post``,
    ``P_post``, ``K`` (6×1), ``y``, ``S``, ``SI`` (1×1: the last scalar folded in) and
    ``log_likelihood``/``mahalanobis`` of it; ``R`` is eq. (27)'s diagonal for the four channels.
    They are held as floats and become arrays only when read (``_Floats``, ``_OfUpdate``); a step
    never changes an array it has handed out, it makes new values (as filterpy rebinds its arrays).
    """

    x = _Floats((6, 1))
    P = _Floats((6, 6))
    x_prior = _Floats((6, 1))
    P_prior = _Floats((6, 6))
    x_post = _OfUpdate(0, (6, 1))
    P_post = _OfUpdate(1, (6, 6))
    K = _OfUpdate(2, (6, 1))
    y = _OfUpdate(3, (1, 1))
    S = _OfUpdate(4, (1, 1))
    SI = _OfUpdate(5, (1, 1))
    _log_likelihood = _OfUpdate()
    _likelihood = _OfUpdate()
    _mahalanobis = _OfUpdate()

    def __init__(self, params: EkfParams) -> None:
        super().__init__(dim_x=6, dim_z=4)
        self.x = np.array(params.initial_state, dtype=float).reshape(6, 1)
        self.P = np.diag(np.array(params.initial_covariance_diag, dtype=float))
        self.set_noise(params)
        self._dt_s = 0.0
        self._buffers = _prediction_buffers(self.F)

    def __getstate__(self) -> dict:
        # a copy (copy.deepcopy, pickle) gets buffers of its own F: copied views would be views of nothing
        state = self.__dict__.copy()
        del state["_buffers"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        F = state["F"]
        own = type(F) is np.ndarray and F.shape == (6, 6) and F.dtype == np.float64 and F.flags.c_contiguous
        self._buffers = _prediction_buffers(F if own else np.eye(6))

    def set_noise(self, params: EkfParams) -> None:
        """R of eq. (27) and Q of eq. (28) (per second); Q is rebuilt at the next prediction."""
        self.R = np.diag([c.sigma**2 for c in (params.channels.heading, params.channels.yaw_rate,
                                              params.channels.surge_velocity, params.channels.surge_accel)])
        self._q_per_s = np.diag(np.array(params.process_noise_diag, dtype=float)) / params.process_noise_period_s
        self._q_dt_s = -1.0  # the dt the current self.Q was built for

    # ---- the state as floats (the hot path's view; an array handed out is read, not kept)

    def state(self) -> list[float]:
        """x as six floats (a new list or the filter's own: do not change it)."""
        xl = self._x_l
        return xl if xl is not None else self._x_a.ravel().tolist()

    def covariance(self) -> list[float]:
        """P as 36 floats, row major (a new list or the filter's own: do not change it)."""
        pl = self._P_l
        return pl if pl is not None else self._P_a.ravel().tolist()

    @property
    def held_as_floats(self) -> bool:
        """True while no array of x or P is out: nothing but the filter's own steps can change them."""
        return self._x_l is not None and self._P_l is not None

    # ---- predict

    def predict_x(self, u: object = 0) -> None:
        self.x = process_model(self.x, self._dt_s)

    def propagate(self, dt_s: float) -> None:
        """Predict ``dt_s`` seconds ahead: x = f(x), P = F P Fᵀ + Q·dt/period.

        f(x) and the Jacobian of ``process_model``/``fill_process_jacobian``, the same operations
        in the same order (tests hold them equal), sharing cos ψ, sin ψ and the distance run.
        P = F P Fᵀ + Q is NumPy's ``dot`` twice and an add, as filterpy's predict (BLAS fuses
        multiply-adds there, which Python floats cannot, so it stays NumPy's for the same bits);
        on the filter's own F and buffers, P going in as raw float64 (``struct``) and out as a list.
        """
        d = self.__dict__
        xl = d["_x_l"]
        psi, psi_dot, north, east, u, u_dot = xl if xl is not None else d["_x_a"].ravel().tolist()
        c, s = _cos(psi), _sin(psi)
        half_dt2 = 0.5 * dt_s * dt_s
        ds = dt_s * u + half_dt2 * u_dot
        own_F, own_FT, F_flat, P_in, FP, FPFT, FPFT_flat = self._buffers
        F = d["F"]
        if dt_s != d["_q_dt_s"]:
            self.Q = self._q_per_s * dt_s
            d["_q_dt_s"] = dt_s
        d["_dt_s"] = dt_s
        P_a = d["_P_a"]
        if F is own_F and P_a is None:
            # _write_jacobian's entries, through a flat memoryview of F (half the cost of NumPy's item writes)
            F_flat[1] = F_flat[29] = dt_s  # [PSI, PSI_DOT], [U, U_DOT]
            F_flat[12], F_flat[16], F_flat[17] = -s * ds, dt_s * c, half_dt2 * c  # row X
            F_flat[18], F_flat[22], F_flat[23] = c * ds, dt_s * s, half_dt2 * s  # row Y
            _RAW_6X6.pack_into(P_in, 0, *d["_P_l"])
            _dot(F, P_in, FP)
            _dot(FP, own_FT, FPFT)
            _add(FPFT, d["Q"], FPFT)
            P = FPFT_flat.tolist()
        else:  # an F or a P set from outside: filterpy's expression on them
            _write_jacobian(F, c, s, ds, dt_s)
            if P_a is None:
                _RAW_6X6.pack_into(P_in, 0, *d["_P_l"])
                P_a = P_in
            P = (np.dot(F, P_a).dot(F.T) + d["Q"]).ravel().tolist()
        wrapped = _remainder(psi + dt_s * psi_dot, _TAU)  # wrap_pi
        x = [_PI if wrapped == -_PI else wrapped, psi_dot, north + c * ds, east + s * ds, u + dt_s * u_dot, u_dot]
        d["_x_l"] = d["_x_prior_l"] = x
        d["_x_a"] = d["_x_prior_a"] = None
        d["_P_l"] = d["_P_prior_l"] = P
        d["_P_a"] = d["_P_prior_a"] = None

    # ---- update

    def innovation(self, index: int, z: float, variance: float, angular: bool) -> tuple[float, float]:
        """(residual, innovation variance) of a scalar measurement of state ``index``."""
        y = z - self.state()[index]
        return (wrap_pi(y) if angular else y), self.covariance()[index * 7] + variance

    def update_scalar(self, index: int, y: float, s: float) -> None:
        """Fold in a scalar measurement of state ``index`` with residual ``y`` and innovation variance ``s``."""
        self._store_update(*unit_row_update(self.state(), self.covariance(), index, y, s), y, s)

    def update_gated(self, index: int, z: float, variance: float, gate_chi2: float, angular: bool = False) -> bool:
        """``innovation`` then ``update_scalar`` unless y² > gate·S (then False, nothing changed): a tick's update."""
        d = self.__dict__
        x, P = d["_x_l"], d["_P_l"]
        if x is None:
            x = d["_x_a"].ravel().tolist()
        if P is None:
            P = d["_P_a"].ravel().tolist()
        y = z - x[index]
        if angular:
            y = _remainder(y, _TAU)  # wrap_pi
            if y == -_PI:
                y = _PI
        s = P[index * 7] + variance
        if y * y > gate_chi2 * s:
            return False
        x, P, gain, inv = unit_row_update(x, P, index, y, s)
        d["_x_l"], d["_P_l"] = x, P
        d["_x_a"] = d["_P_a"] = None
        d["_update"] = (x, P, gain, y, s, inv)
        return True

    def update_rate_accel_heading(self, rate: float, rate_variance: float, rate_gate_chi2: float, accel: float,
                                  accel_variance: float, accel_gate_chi2: float, heading: float,
                                  heading_variance: float, heading_gate_chi2: float) -> int:
        """``update_gated`` of ψ̇, u̇ and ψ (angular) in that order, a HIL_SENSOR tick's three, as one step.

        The same bits as the three calls (``rate_accel_heading_update``). Stops at the first one its
        gate turns away (nothing of it changed) and returns how many were folded in (3: all).
        """
        return rate_accel_heading_update(self.__dict__, rate, rate_variance, rate_gate_chi2, accel, accel_variance,
                                         accel_gate_chi2, heading, heading_variance, heading_gate_chi2)

    def predict_update_rate_accel_heading(self, dt_s: float, rate: float, rate_variance: float, rate_gate_chi2: float,
                                          accel: float, accel_variance: float, accel_gate_chi2: float, heading: float,
                                          heading_variance: float, heading_gate_chi2: float) -> int:
        """``propagate(dt_s)`` then ``update_rate_accel_heading``: a HIL_SENSOR tick's filter step, one call
        (``predict_rate_accel_heading``, the same statements) while F and the state are the filter's own."""
        d = self.__dict__
        buffers = self._buffers
        if d["F"] is not buffers[0] or d["_P_l"] is None or d["_x_l"] is None:
            self.propagate(dt_s)
            return rate_accel_heading_update(d, rate, rate_variance, rate_gate_chi2, accel, accel_variance,
                                             accel_gate_chi2, heading, heading_variance, heading_gate_chi2)
        if dt_s != d["_q_dt_s"]:  # as propagate
            self.Q = self._q_per_s * dt_s
            d["_q_dt_s"] = dt_s
        return predict_rate_accel_heading(d, buffers, dt_s, rate, rate_variance, rate_gate_chi2, accel, accel_variance,
                                          accel_gate_chi2, heading, heading_variance, heading_gate_chi2)

    def _store_update(self, x: list[float], P: list[float], gain: list[float], inv: float, y: float, s: float) -> None:
        d = self.__dict__
        d["_x_l"], d["_P_l"] = x, P
        d["_x_a"] = d["_P_a"] = None
        d["_update"] = (x, P, gain, y, s, inv)

    def position_innovation(self, north_m: float, east_m: float, variance: float) -> tuple[float, float, float]:
        """(north residual, east residual, squared Mahalanobis distance) of a 2-D fix (2×2 S inverted in closed form)."""
        x, P = self.state(), self.covariance()
        yn, ye = north_m - x[X], east_m - x[Y]
        a, b, d = P[X * 7] + variance, P[X * 6 + Y], P[Y * 7] + variance
        det = a * d - b * b
        return yn, ye, (d * yn * yn - 2.0 * b * yn * ye + a * ye * ye) / det

    def reset_states(self, indices: tuple[int, ...], values: tuple[float, ...], variance: float) -> None:
        """Re-initialise ``indices`` to ``values``, uncorrelated, with ``variance`` each."""
        x, P = list(self.state()), list(self.covariance())
        for i, v in zip(indices, values):
            x[i] = v
            P[i * 6:i * 6 + 6] = [0.0] * 6
            P[i::6] = [0.0] * 6
            P[i * 7] = variance
        self._x_l, self._P_l, self._x_a, self._P_a = x, P, None, None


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
        last = self.t_ns
        if last is None:
            self._initialise(t_ns, depth_m)
            return True
        dt = (t_ns - last) * 1e-9
        dt = dt if dt > 0.0 else 0.0  # max(0.0, dt)
        if t_ns > last:
            self.t_ns = t_ns
        q, p12_, p22_ = self._q, self._p12, self._p22
        depth = self.depth_m = self.depth_m + dt * self.rate_mps
        p11 = self._p11 + dt * (2.0 * p12_ + dt * p22_) + q * dt**3 / 3.0
        p12 = p12_ + dt * p22_ + q * dt * dt / 2.0
        p22 = p22_ + q * dt
        y = depth_m - depth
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
    gate_chi2: float  # params.gate_chi2, read at every update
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
        self._max_var = tuple(s * s for s in ekf.health.max_sigma)
        self._max_trace = ekf.health.max_trace
        ch = ekf.channels
        self._channels = {
            name: _Channel(c, c.sigma**2, c.gate_chi2)
            for name, c in (("heading", ch.heading), ("yaw_rate", ch.yaw_rate), ("surge_velocity", ch.surge_velocity),
                            ("surge_accel", ch.surge_accel), ("position", ch.position))
        }
        # the channels of the 250 Hz measurements, looked up once
        self._heading_ch, self._yaw_rate_ch = self._channels["heading"], self._channels["yaw_rate"]
        self._surge_accel_ch = self._channels["surge_accel"]
        self._depth_invalid = 0
        self._t_ns: int | None = None
        self._last_imu_ns: int | None = None
        self.late = 0  # measurements older than the filter's time: folded in without predicting back
        # The navigator asks for the estimate and health several times per control step: both are
        # kept until the next measurement (or a retune) while the filter holds its state as floats
        # (no array of it handed out that could be changed in place); the counters' dicts until a
        # counter moves (then the Health answered last is answered again while its content holds).
        self._version = 0  # bumped by every measurement and retune
        self._counts_version = 0  # bumped by every change of a rejection, reset or invalid counter
        self._estimate_at = -1
        self._estimate: NavEstimate | None = None
        self._state_problem_at = -1
        self._state_problem_text: str | None = None
        self._counts_at = -1
        self._counts: tuple[dict, dict, dict] = ({}, {}, {})
        self._health_key: tuple | None = None
        self._health: Health | None = None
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
            ch.gate_chi2 = ch.params.gate_chi2
        self.depth.retune(depth)
        self._depth_timeout_ns = int(depth.timeout_s * 1e9)
        self._imu_timeout_ns = int(ekf.health.imu_timeout_s * 1e9)
        self._max_var = tuple(s * s for s in ekf.health.max_sigma)
        self._max_trace = ekf.health.max_trace
        self._version += 1

    # ---- input

    def on_measurement(self, m: Measurement) -> None:
        self._version += 1
        self._handlers[type(m)](m)

    def on_sensor_sample(self, sample: SensorSample) -> int:
        """A HIL_SENSOR's IMU, heading and depth at once, as ``on_measurement`` of each in that order.

        The tick's usual case (IMU and heading, finite, newer than the filter) goes through one
        prediction and ``update_rate_accel_heading`` with no measurement objects and no dispatch;
        anything else (a field missing, a non-finite value, a late sample, a gate rejection from
        the rejected scalar on) takes the measurements' own paths. Returns how many it held.
        """
        t_ns, accel, gyro, heading, depth = sample
        last = self._t_ns
        if accel is None or heading is None or last is None or t_ns < last:
            return self._sample_by_parts(sample)
        rate, accel_x = gyro[2], accel[0]
        if (rate - rate) + (accel_x - accel_x) + (heading - heading) != 0.0:  # NaN unless all three are finite
            return self._sample_by_parts(sample)
        self._version += 1
        rc, ac, hc = self._yaw_rate_ch, self._surge_accel_ch, self._heading_ch
        if t_ns > last:
            dt_s = (t_ns - last) * 1e-9
            f = self.filter
            fd = f.__dict__
            buffers = fd["_buffers"]
            if fd["F"] is buffers[0] and fd["_P_l"] is not None and fd["_x_l"] is not None and dt_s == fd["_q_dt_s"]:
                # predict_update_rate_accel_heading's usual case without its call (a frame less per tick)
                done = predict_rate_accel_heading(fd, buffers, dt_s, rate, rc.variance, rc.gate_chi2, accel_x,
                                                  ac.variance, ac.gate_chi2, heading, hc.variance, hc.gate_chi2)
            else:
                done = f.predict_update_rate_accel_heading(dt_s, rate, rc.variance, rc.gate_chi2, accel_x,
                                                           ac.variance, ac.gate_chi2, heading, hc.variance,
                                                           hc.gate_chi2)
            self._t_ns = t_ns
        else:
            done = self.filter.update_rate_accel_heading(rate, rc.variance, rc.gate_chi2, accel_x, ac.variance,
                                                         ac.gate_chi2, heading, hc.variance, hc.gate_chi2)
        last_imu = self._last_imu_ns
        if last_imu is None or t_ns > last_imu:
            self._last_imu_ns = t_ns
        if done == 3:
            rc.in_a_row = ac.in_a_row = hc.in_a_row = 0
            rc.seen = ac.seen = hc.seen = True
        else:
            self._after_rejection(done, ((rc, PSI_DOT, rate), (ac, U_DOT, accel_x), (hc, PSI, heading)))
        if depth is None:
            return 2
        self._depth_reading(t_ns, depth)
        return 3

    def _sample_by_parts(self, sample: SensorSample) -> int:
        measurements = sample_measurements(sample)
        for m in measurements:
            self.on_measurement(m)
        return len(measurements)

    def _after_rejection(self, done: int, scalars: tuple[tuple[_Channel, int, float], ...]) -> None:
        """The fused updates stopped at ``scalars[done]``: those before it were folded in, it was turned
        away, and the rest go in one by one (as ``_on_imu`` and ``_on_heading`` would have done)."""
        for k, (ch, index, z) in enumerate(scalars):
            if k < done:
                ch.in_a_row = 0
                ch.seen = True
            elif k == done:
                self._rejected(ch, index, z)
            else:
                self._scalar(ch, index, z, index == PSI)

    def _advance(self, t_ns: int) -> None:
        last = self._t_ns
        if last is None:
            self._t_ns = t_ns
        elif t_ns > last:
            self.filter.propagate((t_ns - last) * 1e-9)
            self._t_ns = t_ns
        elif t_ns < last:
            self.late += 1

    def _scalar(self, ch: _Channel, index: int, z: float, angular: bool = False) -> None:
        if self.filter.update_gated(index, z, ch.variance, ch.gate_chi2, angular):
            ch.in_a_row = 0
            ch.seen = True
        else:
            self._rejected(ch, index, z)

    def _rejected(self, ch: _Channel, index: int, z: float) -> None:
        """A scalar the gate turned away: counted; a run of them re-initialises the state from it."""
        self._counts_version += 1
        ch.rejected += 1
        ch.in_a_row += 1
        if ch.in_a_row >= ch.params.reset_after_rejections:
            self.filter.reset_states((index,), (z,), ch.variance)
            ch.resets += 1
            ch.in_a_row = 0

    def _on_imu(self, m: ImuMeasurement) -> None:
        rate, accel = m.gyro_rads[2], m.accel_mps2[0]
        rate_ok, accel_ok = _isfinite(rate), _isfinite(accel)
        if not (rate_ok and accel_ok):
            self._counts_version += 1
            if not rate_ok:
                self._yaw_rate_ch.invalid += 1
            if not accel_ok:
                self._surge_accel_ch.invalid += 1
            if not (rate_ok or accel_ok):
                return
        # _advance and _scalar written out: two calls less per update at 750 updates a second
        t_ns, last = m.t_ns, self._t_ns
        if last is None:
            self._t_ns = t_ns
        elif t_ns > last:
            self.filter.propagate((t_ns - last) * 1e-9)
            self._t_ns = t_ns
        elif t_ns < last:
            self.late += 1
        last_imu = self._last_imu_ns
        self._last_imu_ns = t_ns if last_imu is None or t_ns > last_imu else last_imu  # the newest IMU time
        update = self.filter.update_gated
        if rate_ok:
            ch = self._yaw_rate_ch
            if update(PSI_DOT, rate, ch.variance, ch.gate_chi2):
                ch.in_a_row = 0
                ch.seen = True
            else:
                self._rejected(ch, PSI_DOT, rate)
        if accel_ok:
            ch = self._surge_accel_ch
            if update(U_DOT, accel, ch.variance, ch.gate_chi2):
                ch.in_a_row = 0
                ch.seen = True
            else:
                self._rejected(ch, U_DOT, accel)

    def _on_heading(self, m: HeadingMeasurement) -> None:
        heading = m.heading_rad
        if not _isfinite(heading):
            self._counts_version += 1
            self._heading_ch.invalid += 1
            return
        t_ns, last = m.t_ns, self._t_ns  # _advance and _scalar written out, as for the IMU
        if last is None:
            self._t_ns = t_ns
        elif t_ns > last:
            self.filter.propagate((t_ns - last) * 1e-9)
            self._t_ns = t_ns
        elif t_ns < last:
            self.late += 1
        ch = self._heading_ch
        if self.filter.update_gated(PSI, heading, ch.variance, ch.gate_chi2, True):
            ch.in_a_row = 0
            ch.seen = True
        else:
            self._rejected(ch, PSI, heading)

    def _on_velocity(self, m: VelocityMeasurement) -> None:
        u = m.velocity_body_mps[0]
        if not math.isfinite(u):
            self._counts_version += 1
            self._channels["surge_velocity"].invalid += 1
            return
        self._advance(m.t_ns)
        self._scalar(self._channels["surge_velocity"], U, u)

    def _on_position(self, m: PositionFix) -> None:
        ch = self._channels["position"]
        if not (math.isfinite(m.north_m) and math.isfinite(m.east_m) and math.isfinite(m.sigma_m)):
            self._counts_version += 1
            ch.invalid += 1
            return
        self._advance(m.t_ns)
        variance = max(ch.params.sigma, m.sigma_m) ** 2
        yn, ye, d2 = self.filter.position_innovation(m.north_m, m.east_m, variance)
        if d2 > ch.params.gate_chi2:
            self._counts_version += 1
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
        self.filter.update_scalar(X, yn, self.filter.covariance()[X * 7] + variance)
        y, s = self.filter.innovation(Y, m.east_m, variance, angular=False)
        self.filter.update_scalar(Y, y, s)

    def _on_depth(self, m: DepthMeasurement) -> None:
        self._depth_reading(m.t_ns, m.depth_m)

    def _depth_reading(self, t_ns: int, depth_m: float) -> None:
        if not _isfinite(depth_m):
            self._counts_version += 1
            self._depth_invalid += 1
            return
        if not self.depth.update(t_ns, depth_m):
            self._counts_version += 1

    # ---- output

    def estimate(self) -> NavEstimate | None:
        fd = self.filter.__dict__  # state(), covariance() and held_as_floats read straight (once a tick)
        xl, P = fd["_x_l"], fd["_P_l"]
        if self._estimate_at == self._version and xl is not None and P is not None:
            return self._estimate
        if not (self._heading_ch.seen and self._yaw_rate_ch.seen):  # _has_estimate
            est = None
        else:
            psi, psi_dot, north, east, u, u_dot = xl if xl is not None else fd["_x_a"].ravel().tolist()
            if P is None:
                P = fd["_P_a"].ravel().tolist()
            var_n, var_e = P[X * 7], P[Y * 7]
            var = var_e if var_e > var_n else var_n  # max(var_n, var_e, 0.0), in max's order
            var = 0.0 if 0.0 > var else var
            depth = self.depth
            have_depth = depth.t_ns is not None
            t_ns = self._t_ns
            est = new_estimate(  # NavEstimate's fields in order
                t_ns if t_ns is not None else 0, psi, psi_dot, north, east, u, u_dot,
                _sqrt(var),  # position_sigma_m
                depth.depth_m if have_depth else None,
                depth.rate_mps if have_depth else None,
            )
        self._estimate, self._estimate_at = est, self._version
        return est

    def pose(self) -> tuple[float, float, float] | None:
        """(north_m, east_m, heading_rad) of :meth:`estimate` without building it (None when it is
        None): what replay compares each tick, where nothing else may have asked for the estimate."""
        if not (self._heading_ch.seen and self._yaw_rate_ch.seen):  # _has_estimate
            return None
        x = self.filter.state()
        return x[X], x[Y], x[PSI]

    def _has_estimate(self) -> bool:
        return self._heading_ch.seen and self._yaw_rate_ch.seen

    def health(self, now_ns: int | None = None) -> Health:
        # _problem and _depth_problem written out (the navigator asks at every step)
        version = self._version
        if self._state_problem_at != version or not self.filter.held_as_floats:
            self._state_problem_text = self._state_problem()
            self._state_problem_at = version
        reason = self._state_problem_text
        last_imu = self._last_imu_ns
        if reason is None and now_ns is not None and last_imu is not None and now_ns - last_imu > self._imu_timeout_ns:
            reason = f"no IMU for {(now_ns - last_imu) * 1e-9:.3g} s"
        depth_t_ns = self.depth.t_ns
        if depth_t_ns is None:
            depth_reason: str | None = "no depth reading yet"
        elif now_ns is not None and now_ns - depth_t_ns > self._depth_timeout_ns:
            depth_reason = f"no depth reading for {(now_ns - depth_t_ns) * 1e-9:.3g} s"
        else:
            depth_reason = None
        # the same verdict and counters as the last answer: the same (immutable) answer
        key = (reason, depth_reason, self._counts_version)
        if key == self._health_key:
            return self._health
        if self._counts_at != self._counts_version:
            ch = self._channels
            self._counts = (
                {**{n: c.rejected for n, c in ch.items()}, "depth": self.depth.rejected},
                {**{n: c.resets for n, c in ch.items()}, "depth": self.depth.resets},
                {**{n: c.invalid for n, c in ch.items()}, "depth": self._depth_invalid},
            )
            self._counts_at = self._counts_version
        rejected, resets, invalid = self._counts  # shared by the Health objects until a counter moves
        self._health_key = key
        self._health = new_health(  # Health's fields in order
            reason is None, reason or "ok", depth_reason is None, depth_reason or "ok", rejected, resets, invalid
        )
        return self._health

    def _state_problem(self) -> str | None:
        """What is wrong with the filter whatever the time: no estimate, non-finite, covariance bounds."""
        if self._t_ns is None or not (self._heading_ch.seen and self._yaw_rate_ch.seen):  # _has_estimate
            return "no estimate yet (needs heading and IMU)"
        x, P = self.filter.state(), self.filter.covariance()
        # a sum is finite only if every term is (or an overflow of huge finite terms: then look closer)
        if not _isfinite(sum(x) + sum(P)) and not all(map(_isfinite, x + P)):
            return "EKF state or covariance is not finite"
        var = v0, v1, v2, v3, v4, v5 = P[::7]
        m0, m1, m2, m3, m4, m5 = self._max_var
        if v0 > m0 or v1 > m1 or v2 > m2 or v3 > m3 or v4 > m4 or v5 > m5:
            i, v, limit = next((i, v, m) for i, (v, m) in enumerate(zip(var, self._max_var)) if v > m)
            return f"EKF {STATE_NAMES[i]} sigma {math.sqrt(v):.3g} > {math.sqrt(limit):.3g}"
        trace = v0 + v1 + v2 + v3 + v4 + v5  # sum(var), in its order
        if trace > self._max_trace:
            return f"EKF covariance trace {trace:.4g} > {self._max_trace:.4g}"
        return None
