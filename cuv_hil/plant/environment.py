"""The water around the vehicle: an ocean current in NED, constant plus Gauss-Markov variation.

Each axis i: c_i(t) = mean_i + b_i(t), with db/dt = -b/T + white noise scaled so that b
has the stationary standard deviation sigma_i. It is stepped with the exact discrete
form b <- b·e^(-dt/T) + sigma·sqrt(1 - e^(-2dt/T))·n, n ~ N(0, 1), so the statistics
do not depend on the step. b starts from its stationary distribution (a run begins in
a typical current, not in the mean). The Generator is passed in: same seed, same
current, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from cuv_hil.plant.noise import NormalBlocks
from cuv_hil.plant.params import EnvironmentParams

Vec3 = tuple[float, float, float]


class Environment:
    """``current_ned_mps`` now; ``advance(dt_s)`` moves the current on by dt."""

    __slots__ = ("params", "_mean", "_sigma", "_tau_s", "_varies", "_b", "_noise", "_dt_s", "_decay", "_gain", "current_ned_mps",
                 "varies")

    def __init__(self, params: EnvironmentParams, rng: np.random.Generator) -> None:
        self.params = params
        c = params.current
        self._mean = c.mean_ned_mps
        self._sigma = c.sigma_ned_mps
        self._tau_s = c.time_constant_s
        self._varies = any(self._sigma)
        self.varies = self._varies  # read-only by convention: False means advance() never changes anything
        self._noise = NormalBlocks(rng, 3)
        self._b = (0.0, 0.0, 0.0)
        if self._varies:
            n = self._noise.take()
            self._b = (self._sigma[0] * n[0], self._sigma[1] * n[1], self._sigma[2] * n[2])
        self._dt_s = -1.0
        self._decay = 0.0
        self._gain = (0.0, 0.0, 0.0)
        self.current_ned_mps: Vec3 = self._total()

    @property
    def has_current(self) -> bool:
        """False for still water: no mean current and no variation, ever."""
        return self._varies or any(self._mean)

    def set_mean_ned_mps(self, mean_ned_mps: Vec3) -> None:
        """A new mean current from now on (a scripted event); the variation about it goes on."""
        self._mean = tuple(float(v) for v in mean_ned_mps)
        self.current_ned_mps = self._total()

    def advance(self, dt_s: float) -> None:
        if not self._varies:
            return
        if dt_s != self._dt_s:  # the vehicle steps with one dt: factors computed once
            decay = math.exp(-dt_s / self._tau_s)
            gain = math.sqrt(1.0 - decay * decay)
            self._dt_s = dt_s
            self._decay = decay
            self._gain = tuple(s * gain for s in self._sigma)
        n = self._noise.take()
        (b0, b1, b2), d, (g0, g1, g2) = self._b, self._decay, self._gain
        self._b = (b0 * d + g0 * n[0], b1 * d + g1 * n[1], b2 * d + g2 * n[2])
        self.current_ned_mps = self._total()

    def _total(self) -> Vec3:
        (m0, m1, m2), (b0, b1, b2) = self._mean, self._b
        return (m0 + b0, m1 + b1, m2 + b2)


def still_water() -> Environment:
    """No current (the paper's runs); needs no randomness, so it seeds a fixed Generator."""
    return Environment(EnvironmentParams(), np.random.default_rng(0))


class FleetEnvironment:
    """K independent currents of one ``EnvironmentParams``, for ``BatchedDecoupled``: (3, K) arrays.

    The same process as :class:`Environment`, one column per vehicle, drawn from one
    Generator in one call per step (so a fleet's currents are a pure function of its seed).
    """

    def __init__(self, params: EnvironmentParams, rng: np.random.Generator, k: int) -> None:
        c = params.current
        self.params = params
        self.k = k
        self._rng = rng
        self._mean = np.array(c.mean_ned_mps).reshape(3, 1)
        self._sigma = np.array(c.sigma_ned_mps).reshape(3, 1)
        self._tau_s = c.time_constant_s
        self.has_current = bool(any(c.sigma_ned_mps) or any(c.mean_ned_mps))
        self._b = self._sigma * rng.standard_normal((3, k)) if any(c.sigma_ned_mps) else np.zeros((3, k))
        self._noise = np.empty((3, k))
        self._current = self._mean + self._b

    @property
    def current_ned_mps(self) -> np.ndarray:
        """(3, K), read-only view: it changes at the next ``advance``."""
        view = self._current.view()
        view.flags.writeable = False
        return view

    def advance(self, dt_s: float) -> None:
        if not self._sigma.any():
            return
        decay = math.exp(-dt_s / self._tau_s)
        self._rng.standard_normal(out=self._noise)
        self._noise *= self._sigma * math.sqrt(1.0 - decay * decay)
        self._b *= decay
        self._b += self._noise
        np.add(self._mean, self._b, out=self._current)
