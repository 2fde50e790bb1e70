"""Filter consistency over many seeds: average NEES of the EKF's six states against χ² bounds.

The estimator alone, no HIL loop (to keep 50 seeds fast): the plant's vehicle flies Fig. 3's
open-loop thrust profile (``fig4.fig3_thrust_profile``), the plant's sensor models sample it,
the plant's HIL encoder makes the tick's MAVLink messages and the autopilot's HIL decoder
turns them into measurements, exactly as on the link but without the socket. Each seed's
stream feeds the EKF with eq. (28)'s Q, with ``tuned_q.yaml``'s and with ``nees_q.yaml``'s
(the Q found by ``q_search`` to be consistent on this run). No GPS (submerged).

NEES_k = eₖᵀ Pₖ⁻¹ eₖ with e = x̂ − x (ψ wrapped); its average over N seeds, N·ANEES ~ χ²(6N) if the
filter is consistent: the 95 % bounds are χ²(6N) quantiles / N (Wilson–Hilferty). Per state,
eᵢ²/Pᵢᵢ averaged over the seeds against χ²(N)/N: above the band the filter is over-confident in
that state, below it too cautious. Judged after 5 s (past the start-up transient).

Two starts. *Drawn* (the Monte-Carlo protocol of the textbooks): each seed's x̂₀ is the
configured one plus an error drawn from N(0, P₀), so the start is as uncertain as P₀ says.
*Fixed*: x̂₀ as configured, on which the truth starts exactly (at rest at the origin, heading
0) while P₀ = I claims 1 m² on x and y — their error then stays near zero under a P that
never shrinks (nothing measures x or y), and the NEES reads low whatever Q is.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import plotting
from cuv_hil.analysis.paper.fig4 import fig3_thrust_profile
from cuv_hil.analysis.paper.hil_trace import CONFIGS, TUNED_Q, scenario
from cuv_hil.autopilot.ekf import PSI, EkfEstimator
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
JUDGED_AFTER_S = 5.0  # past the start-up transient from x̂₀
NEES_Q = CONFIGS / "autopilot" / "nees_q.yaml"
FILTERS = {"eq. (28) Q": None, "tuned Q": TUNED_Q, "NEES-tuned Q": NEES_Q}  # None: the scenario's own (the paper's)
STARTS = ("drawn start", "fixed start")
_START_STREAM = 0x5EED  # the start errors' random stream, apart from the sensors' and the environment's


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


def navigation(name: str) -> NavigationParams:
    path = FILTERS[name]
    return scenario("paper_fig4").autopilot.navigation if path is None else load(path, NavigationParams)


def nees_one_seed(seed: int, duration_s: float, navs: list[NavigationParams], drawn: list[bool]) -> np.ndarray:
    """(len(navs), 7, samples): per filter, the NEES and each state's eᵢ²/Pᵢᵢ along one seed's stream.

    ``drawn[i]``: filter i starts from x̂₀ + P₀^½·z, z ~ N(0, I) drawn once per seed (the same z for
    every drawn filter of the seed, so they are compared on the same start).
    """
    config = scenario("paper_fig4", {"seed": seed})
    sensor_seed, environment_seed = np.random.SeedSequence(seed).spawn(2)
    vehicle = Vehicle(config.vehicle, config.dynamics,
                      Environment(config.environment, np.random.default_rng(environment_seed)))
    sensors = SensorSuite(config.sensors, sensor_seed)
    origin = GeoOrigin(config.sensors.gps.origin.lat_deg, config.sensors.gps.origin.lon_deg)
    decoder = HilDecoder(config.autopilot.decoder)
    z = np.random.default_rng([seed, _START_STREAM]).standard_normal(6)
    filters = []
    for nav, d in zip(navs, drawn, strict=True):
        f = EkfEstimator(nav.ekf, nav.depth_filter)
        if d:
            f.filter.x[:, 0] += np.sqrt(np.asarray(nav.ekf.initial_covariance_diag)) * z
            f.filter.x[PSI, 0] = wrap_pi(f.filter.x[PSI, 0])
        filters.append(f)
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


def bounds_95(seeds: int, dof: int) -> tuple[float, float]:
    """The 95 % two-sided band of an average of ``seeds`` χ²(dof) values."""
    return chi2_quantile(0.025, dof * seeds) / seeds, chi2_quantile(0.975, dof * seeds) / seeds


def summarise(nees: np.ndarray, t_s: np.ndarray, band: tuple[float, float]) -> dict:
    """One filter's numbers from its (seeds, 7, samples) block, judged after ``JUDGED_AFTER_S``."""
    settled = t_s >= JUDGED_AFTER_S
    anees = nees[:, 0, :].mean(axis=0)[settled]
    per_state = nees[:, 1:, :].mean(axis=0)[:, settled]
    inside = (anees >= band[0]) & (anees <= band[1])
    return {"mean_anees": float(anees.mean()), "median_anees": float(np.median(anees)),
            "fraction_inside_bounds": float(inside.mean()), "consistent": bool(inside.mean() >= 0.9),
            "mean_normalised_error_per_state": {st: float(v.mean()) for st, v in zip(STATES, per_state)}}


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map) -> dict:
    seeds = list(range(1, (6 if quick else 51)))
    duration_s = 10.0 if quick else 30.0
    progress(f"consistency: {len(seeds)} seeds × {duration_s:g} s, estimator alone")
    nees = np.stack(list(mapper(_one, [(s, duration_s) for s in seeds])))  # (seeds, filters × starts, 7, samples)
    n = len(seeds)
    band, state_band = bounds_95(n, len(STATES)), bounds_95(n, 1)
    t_s = np.arange(nees.shape[-1]) * SAMPLE_EVERY * 0.004
    out = {"seeds": n, "duration_s": duration_s, "judged_after_s": JUDGED_AFTER_S, "bounds_95": list(band),
           "dof": len(STATES), "state_bounds_95": list(state_band), "filters": {}}
    curves: dict[str, dict[str, np.ndarray]] = {s: {} for s in STARTS}
    for i, (name, start) in enumerate(_columns()):
        out["filters"].setdefault(name, {})[start] = summarise(nees[:, i], t_s, band)
        curves[start][name] = nees[:, i, 0, :].mean(axis=0)
    plotting.nees(out_dir / "nees.png", t_s, {**curves["drawn start"],
                                              **{f"{k}, fixed start": v for k, v in curves["fixed start"].items()}},
                  band, "start drawn from P₀ unless said")
    out["figures"] = ["nees.png"]
    return out


def _columns() -> list[tuple[str, str]]:
    # every filter from the drawn start; the fixed start for eq. (28)'s Q only, to show what it does
    return [(name, "drawn start") for name in FILTERS] + [("eq. (28) Q", "fixed start")]


def _one(args: tuple[int, float]) -> np.ndarray:
    seed, duration_s = args
    navs = {name: navigation(name) for name in FILTERS}
    cols = _columns()
    return nees_one_seed(seed, duration_s, [navs[name] for name, _ in cols], [start == "drawn start" for _, start in cols])
