"""The plant's sensors: each measures the truth at its own rate, with its own noise stream.

``SensorSuite(params, seed).sample(truth)`` returns the samples of the sensors due
at ``truth.t_ns`` (in the fixed order IMU, magnetometer, pressure, DVL, GPS), or
an empty list, which costs one integer comparison: the plant calls it every
physics step.

Time: a sensor of rate f is due at the integer instants ``t0 + round(k * 1e9 / f)`` ns,
k = 0, 1, 2, ..., t0 the time of the first call (exact rational arithmetic, so 250 Hz
is exactly every 4 ms and 3 Hz never drifts). It samples at the first call with
``t_ns`` at or after its due instant; instants that pass between two calls (a caller
stepping slower than the sensor) are skipped and counted, never produced late in a burst.

Randomness: sensor i draws from ``SeedSequence(seed).spawn(...)[key_i]`` with a
fixed key per sensor (imu 0, mag 1, pressure 2, dvl 3, gps 4), so adding a
sensor, disabling one or faulting one never changes another's stream.

Frames: NED earth, FRD body, eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r).
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction
from typing import Callable

import numpy as np

from cuv_hil.errors import UserError
from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.plant.codegen import frozen_constructor
from cuv_hil.plant.noise import NormalBlocks
from cuv_hil.plant.samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample, Sample
from cuv_hil.plant.sensor_params import DvlParams, Fault, GpsParams, ImuParams, MagParams, PressureParams, SensorParams
from cuv_hil.plant.state import Truth

_PA_PER_HPA = 100.0
# the samples built without their dataclass __init__ (same objects, about half the cost: codegen.frozen_constructor)
_IMU, _MAG, _PRESSURE, _DVL, _GPS = map(frozen_constructor, (ImuSample, MagSample, PressureSample, DvlSample, GpsSample))
_NEVER_NS = 1 << 62  # ns, ~146 years: "never" (a suite with no sensor enabled) and "before anything"


class _Schedule:
    """Due instants t0 + round(k * period) ns, t0 the first sample's time, with an exact rational period."""

    __slots__ = ("_twice_num", "_den", "_twice_den", "_t0_ns", "_k", "_started", "skipped")

    def __init__(self, rate_hz: float) -> None:
        period_ns = Fraction(10**9) / Fraction(rate_hz)
        self._twice_num, self._den = 2 * period_ns.numerator, period_ns.denominator
        self._twice_den = 2 * self._den
        self._t0_ns = -_NEVER_NS  # until the first sample: every instant is due, so after() takes the slow path
        self._k = 0
        self._started = False
        self.skipped = 0  # due instants passed over between two calls

    def _instant(self, k: int) -> int:
        return self._t0_ns + (k * self._twice_num + self._den) // self._twice_den  # round half up, in integers

    def after(self, t_ns: int) -> int:
        """Sample at ``t_ns``; return the next due instant (> t_ns)."""
        k = self._k + 1
        due = self._t0_ns + (k * self._twice_num + self._den) // self._twice_den
        if due <= t_ns:
            return self._catch_up(t_ns)
        self._k = k
        return due

    def _catch_up(self, t_ns: int) -> int:
        if not self._started:
            self._started, self._t0_ns, self._k = True, t_ns, 0
            return self.after(t_ns)
        first = self._k + 1
        k = max(first, (t_ns - self._t0_ns) * self._twice_den // self._twice_num)  # floor(elapsed / period)
        while self._instant(k) <= t_ns:
            k += 1
        self.skipped += k - first
        self._k = k
        return self._instant(k)


class Sensor:
    """Rate, fault state and counters shared by every sensor; subclasses only measure.

    ``CHANNELS`` names the outputs a ``bias`` fault adds to, in order.
    """

    NAME = ""
    CHANNELS: tuple[str, ...] = ()
    NOISE_PER_SAMPLE = 1

    def __init__(self, rate_hz: float, rng: np.random.Generator) -> None:
        self.next_due_ns = 0
        self.produced = 0  # samples returned
        self._schedule = _Schedule(rate_hz)
        self._noise = NormalBlocks(rng, self.NOISE_PER_SAMPLE)
        self._scale = 1.0
        self._bias = (0.0,) * len(self.CHANNELS)
        self._fault: Fault | None = None
        self._fault_output: Callable[[Sensor, Sample], Sample | None] | None = None  # None: output as measured
        self._frozen: Sample | None = None  # what a stuck sensor repeats
        self._last: Sample | None = None

    def sample(self, truth: Truth) -> Sample | None:
        t_ns = truth.t_ns
        if t_ns < self.next_due_ns:
            return None
        self.next_due_ns = self._schedule.after(t_ns)
        out = self._measure(truth)  # measured even when faulted, so the noise stream stays aligned
        if out is None:
            return None
        if self._fault_output is not None:
            out = self._fault_output(self, out)
            if out is None:
                return None
        self._last = out
        self.produced += 1
        return out

    def set_fault(self, fault: Fault) -> None:
        bias = (0.0,) * len(self.CHANNELS)
        if fault.kind == "bias":
            value = fault.value
            if isinstance(value, tuple):
                if len(value) != len(self.CHANNELS):
                    raise UserError(
                        f"{self.NAME} bias {value!r}: needs one number or {len(self.CHANNELS)} "
                        f"({', '.join(self.CHANNELS)})"
                    )
                bias = tuple(float(v) for v in value)
            else:
                bias = (float(value),) * len(self.CHANNELS)
        self._bias = bias
        self._scale = float(fault.value) if fault.kind == "noise_scale" else 1.0
        self._frozen = self._last if fault.kind == "stuck" else None
        self._fault = fault
        self._fault_output = _FAULT_OUTPUT[fault.kind]

    def clear_fault(self) -> None:
        self._bias = (0.0,) * len(self.CHANNELS)
        self._scale = 1.0
        self._frozen = None
        self._fault = None
        self._fault_output = None

    def _stuck_output(self, out: Sample) -> Sample:
        if self._frozen is None:  # stuck before its first sample: it freezes on this one
            self._frozen = out
        return dataclasses.replace(self._frozen, t_ns=out.t_ns)

    @property
    def skipped(self) -> int:
        """Due instants passed over between two calls (a caller stepping slower than the sensor)."""
        return self._schedule.skipped

    @property
    def fault(self) -> Fault | None:
        return self._fault

    def _measure(self, truth: Truth) -> Sample | None:
        raise NotImplementedError


class Imu(Sensor):
    """Gyro and accelerometer at the centre of gravity (3DM-GX1 noise figures).

    The accelerometer reads specific force f = a - g in body axes, with a the
    acceleration of the body point: nu_dot plus omega x v (the transport term
    of differentiating a body-frame velocity). At rest and level f = (0, 0, -g).
    """

    NAME = "imu"
    CHANNELS = ("accel_x_mps2", "accel_y_mps2", "accel_z_mps2", "gyro_p_rads", "gyro_q_rads", "gyro_r_rads")
    NOISE_PER_SAMPLE = 6

    def __init__(self, params: ImuParams, gravity_mps2: float, rng: np.random.Generator) -> None:
        super().__init__(params.rate_hz, rng)
        self._accel_sigma = params.accel_sigma_mps2
        self._gyro_sigma = params.gyro_sigma_rads
        self._g = gravity_mps2

    def _measure(self, truth: Truth) -> ImuSample:
        phi, theta = truth.eta[3], truth.eta[4]
        u, v, w, p, q, r = truth.nu
        du, dv, dw = truth.nu_dot[0], truth.nu_dot[1], truth.nu_dot[2]
        g = self._g
        g_cos_theta = g * math.cos(theta)
        n0, n1, n2, n3, n4, n5 = self._noise.take()
        b0, b1, b2, b3, b4, b5 = self._bias
        sa = self._accel_sigma * self._scale
        sg = self._gyro_sigma * self._scale
        return _IMU(
            truth.t_ns,
            (
                du + q * w - r * v + g * math.sin(theta) + sa * n0 + b0,
                dv + r * u - p * w - g_cos_theta * math.sin(phi) + sa * n1 + b1,
                dw + p * v - q * u - g_cos_theta * math.cos(phi) + sa * n2 + b2,
            ),
            (p + sg * n3 + b3, q + sg * n4 + b4, r + sg * n5 + b5),
        )


class Magnetometer(Sensor):
    """The earth's field (fixed in NED) seen in body axes, with heading noise.

    The noise is a random rotation of the field about the vertical by
    N(0, heading_sigma), so ``geo.heading_from_mag(field, declination)`` of a level
    vehicle is psi + N(0, heading_sigma) exactly (the field's magnitude and dip are
    unchanged). A ``bias`` fault (rad) adds to that heading, like a misaligned compass.
    """

    NAME = "mag"
    CHANNELS = ("heading_rad",)

    def __init__(self, params: MagParams, rng: np.random.Generator) -> None:
        super().__init__(params.rate_hz, rng)
        inclination = math.radians(params.inclination_deg)
        self._horizontal_gauss = params.field_total_gauss * math.cos(inclination)
        self._down_gauss = params.field_total_gauss * math.sin(inclination)
        self._declination_rad = math.radians(params.declination_deg)
        self._sigma = params.heading_sigma_rad

    def _measure(self, truth: Truth) -> MagSample:
        _, _, _, phi, theta, psi = truth.eta
        (n0,) = self._noise.take()
        magnetic_heading = psi + self._sigma * self._scale * n0 + self._bias[0] - self._declination_rad
        # Field in the heading-aligned level frame, then through pitch and roll into the body.
        level_x = self._horizontal_gauss * math.cos(magnetic_heading)
        level_y = -self._horizontal_gauss * math.sin(magnetic_heading)
        down = self._down_gauss
        sin_t, cos_t = math.sin(theta), math.cos(theta)
        sin_p, cos_p = math.sin(phi), math.cos(phi)
        pitched_z = sin_t * level_x + cos_t * down
        return _MAG(
            truth.t_ns,
            (cos_t * level_x - sin_t * down, cos_p * level_y + sin_p * pitched_z, -sin_p * level_y + cos_p * pitched_z),
        )


class PressureSensor(Sensor):
    """Absolute pressure (hPa): atmosphere plus the water column above the sensor; water temperature."""

    NAME = "pressure"
    CHANNELS = ("pressure_hpa",)

    def __init__(self, params: PressureParams, gravity_mps2: float, rng: np.random.Generator) -> None:
        super().__init__(params.rate_hz, rng)
        self._atmosphere_hpa = params.atmosphere_hpa
        self._hpa_per_m = params.water_density_kgpm3 * gravity_mps2 / _PA_PER_HPA
        self._sigma = params.sigma_hpa
        self._temperature_degc = params.water_temperature_degc

    def _measure(self, truth: Truth) -> PressureSample:
        depth_m = truth.eta[2]
        column_hpa = self._hpa_per_m * depth_m if depth_m > 0.0 else 0.0  # above the surface: air only
        (n0,) = self._noise.take()
        return _PRESSURE(
            truth.t_ns,
            self._atmosphere_hpa + column_hpa + self._sigma * self._scale * n0 + self._bias[0],
            self._temperature_degc,
        )


class Dvl(Sensor):
    """Velocity over ground in body axes (the paper's velocity sensor)."""

    NAME = "dvl"
    CHANNELS = ("u_mps", "v_mps", "w_mps")
    NOISE_PER_SAMPLE = 3

    def __init__(self, params: DvlParams, rng: np.random.Generator) -> None:
        super().__init__(params.rate_hz, rng)
        self._sigma = params.sigma_mps

    def _measure(self, truth: Truth) -> DvlSample:
        u, v, w = truth.nu[0], truth.nu[1], truth.nu[2]
        n0, n1, n2 = self._noise.take()
        b0, b1, b2 = self._bias
        s = self._sigma * self._scale
        return _DVL(truth.t_ns, (u + s * n0 + b0, v + s * n1 + b1, w + s * n2 + b2))


class Gps(Sensor):
    """A fix only while the antenna is out of the water (depth < surface_depth_m).

    Position noise is added in local metres before conversion to latitude and
    longitude about the configured origin; ``eph_m`` reports the configured sigma
    (a faulted receiver does not know it is worse).
    """

    NAME = "gps"
    CHANNELS = ("north_m", "east_m")
    NOISE_PER_SAMPLE = 6

    def __init__(self, params: GpsParams, rng: np.random.Generator) -> None:
        super().__init__(params.rate_hz, rng)
        self._origin = GeoOrigin(params.origin.lat_deg, params.origin.lon_deg)
        self._surface_depth_m = params.surface_depth_m
        self._h_sigma = params.horizontal_sigma_m
        self._v_sigma = params.vertical_sigma_m
        self._vel_sigma = params.velocity_sigma_mps
        self._satellites = params.satellites

    def _measure(self, truth: Truth) -> GpsSample | None:
        north, east, down, phi, theta, psi = truth.eta
        if down >= self._surface_depth_m:
            return None
        n0, n1, n2, n3, n4, n5 = self._noise.take()
        scale = self._scale
        h = self._h_sigma * scale
        lat_deg, lon_deg = ned_to_lat_lon(north + h * n0 + self._bias[0], east + h * n1 + self._bias[1], self._origin)
        u, v, w = truth.nu[0], truth.nu[1], truth.nu[2]
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        sp, cp = math.sin(psi), math.cos(psi)
        s = self._vel_sigma * scale
        vel_ned = (
            cp * ct * u + (cp * st * sf - sp * cf) * v + (cp * st * cf + sp * sf) * w + s * n3,
            sp * ct * u + (sp * st * sf + cp * cf) * v + (sp * st * cf - cp * sf) * w + s * n4,
            -st * u + ct * sf * v + ct * cf * w + s * n5,
        )
        return _GPS(
            truth.t_ns, lat_deg, lon_deg, -down + self._v_sigma * scale * n2, vel_ned, self._h_sigma, self._satellites
        )


# What each fault does to a measured sample (bias and noise_scale act inside the measurement).
_FAULT_OUTPUT: dict[str, Callable[[Sensor, Sample], Sample | None] | None] = {
    "off": lambda sensor, out: None,
    "stuck": Sensor._stuck_output,
    "bias": None,
    "noise_scale": None,
}

# name, fixed seed key, how to build it. Append new sensors with new keys; never renumber.
_REGISTRY: tuple[tuple[str, int, Callable[[SensorParams, np.random.Generator], Sensor]], ...] = (
    ("imu", 0, lambda p, rng: Imu(p.imu, p.gravity_mps2, rng)),
    ("mag", 1, lambda p, rng: Magnetometer(p.mag, rng)),
    ("pressure", 2, lambda p, rng: PressureSensor(p.pressure, p.gravity_mps2, rng)),
    ("dvl", 3, lambda p, rng: Dvl(p.dvl, rng)),
    ("gps", 4, lambda p, rng: Gps(p.gps, rng)),
)


def sensor_rng(seed: int | np.random.SeedSequence, key: int) -> np.random.Generator:
    """The Generator of the sensor with seed key ``key``: child ``key`` of ``SeedSequence(seed).spawn``."""
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return np.random.default_rng(np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, key)))


class SensorSuite:
    """All enabled sensors of ``params``; ``sample(truth)`` returns those due, in a fixed order."""

    def __init__(self, params: SensorParams, seed: int | np.random.SeedSequence) -> None:
        self.params = params
        self._sensors: dict[str, Sensor] = {
            name: build(params, sensor_rng(seed, key))
            for name, key, build in _REGISTRY
            if getattr(params, name).enabled
        }
        self._ordered = tuple(self._sensors.values())
        self._next_due_ns = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._sensors)

    @property
    def next_due_ns(self) -> int:
        """The earliest instant at which ``sample`` can return anything."""
        return self._next_due_ns

    def sample(self, truth: Truth) -> list[Sample]:
        t_ns = truth.t_ns
        if t_ns < self._next_due_ns:
            return []
        out = []
        earliest = _NEVER_NS
        for sensor in self._ordered:
            if t_ns >= sensor.next_due_ns:
                measured = sensor.sample(truth)
                if measured is not None:
                    out.append(measured)
            if sensor.next_due_ns < earliest:
                earliest = sensor.next_due_ns
        self._next_due_ns = earliest
        return out

    def set_fault(self, name: str, fault: Fault) -> None:
        self._sensor(name).set_fault(fault)

    def clear_fault(self, name: str) -> None:
        self._sensor(name).clear_fault()

    def faults(self) -> dict[str, Fault]:
        return {name: s.fault for name, s in self._sensors.items() if s.fault is not None}

    def counters(self) -> dict[str, dict[str, int]]:
        """Per sensor: samples produced and due instants skipped (for the run summary)."""
        return {name: {"produced": s.produced, "skipped": s.skipped} for name, s in self._sensors.items()}

    def _sensor(self, name: str) -> Sensor:
        try:
            return self._sensors[name]
        except KeyError:
            known = ", ".join(self._sensors) or "none"
            raise UserError(f"sensor {name!r}: no such enabled sensor; enabled: {known}") from None
