"""Filter consistency over many seeds: average NEES of the EKF's six states against χ² bounds.

The estimator alone, no HIL loop (to keep 50 seeds fast): the plant's vehicle flies Fig. 3's
open-loop thrust profile (``fig4.fig3_thrust_profile``), the plant's sensor models sample it,
the plant's HIL encoder makes the tick's MAVLink messages and the autopilot's HIL decoder
turns them into measurements, exactly as on the link but without the socket. Each seed's
stream feeds the EKF with eq. (28)'s Q and with ``tuned_q.yaml``'s. No GPS (submerged).

NEES_k = eₖᵀ Pₖ⁻¹ eₖ with e = x̂ − x (ψ wrapped); its average over N seeds, N·ANEES ~ χ²(6N) if the
filter is consistent: the 95 % bounds are χ²(6N) quantiles / N (Wilson–Hilferty). Per state,
eᵢ²/Pᵢᵢ averaged over the seeds against χ²(N)/N: above the band the filter is over-confident in
that state, below it too cautious. Judged after 5 s (past the start from x̂₀, P₀).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import plotting
from cuv_hil.analysis.paper.fig4 import fig3_thrust_profile
from cuv_hil.analysis.paper.hil_trace import TUNED_Q, scenario
from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.hil_decoder import HilDecoder
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.config import load
from cuv_hil.geo import GeoOrigin, wrap_pi
from cuv_hil.mavlink import hil
from cuv_hil.plant.environment import Environment
from cuv_hil.plant.hil_encoder import tick_messages
from cuv_hil.plant.sensors import SensorSuite
from cuv_hil.plant.vehicle import Vehicle

STATES = ("ψ", "ψ̇", "x", "y", "u", "u̇")
SAMPLE_EVERY = 25  # ticks: NEES at 10 Hz


def chi2_quantile(p: float, dof: int) -> float:
    """Wilson–Hilferty: accurate to <1 % for dof ≥ 30 (ours: 6 × seeds)."""
    z = math.sqrt(2.0) * _erfinv(2.0 * p - 1.0)
    h = 2.0 / (9.0 * dof)
    return dof * (1.0 - h + z * math.sqrt(h)) ** 3


def _erfinv(y: float) -> float:
    # Newton on erf, from Winitzki's approximation: plenty for a quantile
    a = 0.147
    ln = math.log(1.0 - y * y)
    x = math.copysign(math.sqrt(math.sqrt((2 / (math.pi * a) + ln / 2) ** 2 - ln / a) - (2 / (math.pi * a) + ln / 2)), y)
    for _ in range(3):
        x -= (math.erf(x) - y) / (2.0 / math.sqrt(math.pi) * math.exp(-x * x))
    return x


def nees_one_seed(seed: int, duration_s: float, navs: list[NavigationParams]) -> np.ndarray:
    """(len(navs), 7, samples): per filter, the NEES and each state's eᵢ²/Pᵢᵢ along one seed's stream."""
    config = scenario("paper_fig4", {"seed": seed})
    sensor_seed, environment_seed = np.random.SeedSequence(seed).spawn(2)
    vehicle = Vehicle(config.vehicle, config.dynamics,
                      Environment(config.environment, np.random.default_rng(environment_seed)))
    sensors = SensorSuite(config.sensors, sensor_seed)
    origin = GeoOrigin(config.sensors.gps.origin.lat_deg, config.sensors.gps.origin.lon_deg)
    decoder = HilDecoder(config.autopilot.decoder)
    filters = [EkfEstimator(n.ekf, n.depth_filter) for n in navs]
    profile = [(round(s["start_s"] * 1e9), tuple(s["thrust_n"])) for s in fig3_thrust_profile(config.vehicle.hydrodynamics.surge)]
    tick_ns = config.bridge.tick_ns
    ticks = int(round(duration_s * 1e9)) // tick_ns
    out = np.empty((len(navs), 1 + len(STATES), ticks // SAMPLE_EVERY))
    dvl_var = config.sensors.dvl.sigma_mps ** 2
    for k in range(ticks):
        truth = vehicle.truth()
        msgs = tick_messages(truth, sensors.sample(truth), origin, dvl_variance_m2ps2=dvl_var, send_truth=False)
        measurements = []
        for msg in msgs:
            mid = msg.get_msgId()
            if mid == hil.ID_HIL_SENSOR:
                measurements += decoder.sensor(msg)
            elif mid == hil.ID_VISION_SPEED_ESTIMATE:
                measurements.append(decoder.velocity(msg))
        for f in filters:
            for m in measurements:
                f.on_measurement(m)
        if k % SAMPLE_EVERY == 0 and k // SAMPLE_EVERY < out.shape[2]:
            x_true = np.array([truth.eta[5], truth.nu[5], truth.eta[0], truth.eta[1], truth.nu[0], truth.nu_dot[0]])
            for i, f in enumerate(filters):
                e = f.filter.x[:, 0] - x_true
                e[0] = wrap_pi(e[0])
                out[i, 0, k // SAMPLE_EVERY] = float(e @ np.linalg.solve(f.filter.P, e))
                out[i, 1:, k // SAMPLE_EVERY] = e * e / np.diag(f.filter.P)
        thrust = next(t for start, t in reversed(profile) if start <= truth.t_ns)
        vehicle.step(thrust, tick_ns)
    return out


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map) -> dict:
    seeds = list(range(1, (6 if quick else 51)))
    duration_s = 10.0 if quick else 30.0
    progress(f"consistency: {len(seeds)} seeds × {duration_s:g} s, estimator alone")
    nees = np.stack(list(mapper(_one, [(s, duration_s) for s in seeds])))  # (seeds, filters, 7, samples)
    anees = nees[:, :, 0, :].mean(axis=0)
    per_state = nees[:, :, 1:, :].mean(axis=0)  # (filters, 6, samples)
    n = len(seeds)
    lo, hi = chi2_quantile(0.025, 6 * n) / n, chi2_quantile(0.975, 6 * n) / n
    lo1, hi1 = chi2_quantile(0.025, n) / n, chi2_quantile(0.975, n) / n
    t_s = np.arange(anees.shape[1]) * SAMPLE_EVERY * 0.004
    names = ("eq. (28) Q", "tuned Q")
    settled = t_s >= 5.0  # past the start-up transient from x̂₀
    out = {"seeds": n, "duration_s": duration_s, "bounds_95": [lo, hi], "dof": 6, "state_bounds_95": [lo1, hi1]}
    for name, a, ps in zip(names, anees, per_state):
        inside = (a[settled] >= lo) & (a[settled] <= hi)
        out[name] = {"mean_anees": float(a[settled].mean()), "median_anees": float(np.median(a[settled])),
                     "fraction_inside_bounds": float(inside.mean()), "consistent": bool(inside.mean() >= 0.9),
                     "mean_normalised_error_per_state": {st: float(v[settled].mean()) for st, v in zip(STATES, ps)}}
    plotting.nees(out_dir / "nees.png", t_s, dict(zip(names, anees)), (lo, hi))
    out["figures"] = ["nees.png"]
    return out


def _one(args: tuple[int, float]) -> np.ndarray:
    seed, duration_s = args
    navs = [scenario("paper_fig4").autopilot.navigation, load(TUNED_Q, NavigationParams)]
    return nees_one_seed(seed, duration_s, navs)
