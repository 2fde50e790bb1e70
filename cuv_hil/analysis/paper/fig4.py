"""Fig. 4: the position estimate, (a) acceleration + velocity, (b) acceleration only, three seeds.

The drive: Fig. 3's acceleration profile (``guidance.paper_fig3_acceleration_profile``) flown
open loop through the HIL loop: the autopilot in MANUAL plays a scripted thrust profile, the
surge force m·u̇ + X_u·u + X_u|u|·u|u| (Table 2) along the profile's u(t), split equally on
HL and HR, held in 0.25 s steps (``fig3_thrust_profile``; ``configs/scenarios/paper_fig4.yaml``
holds its output). The plant's truth is whatever the vehicle then does.

The estimators: the measurements the autopilot decoded from the HIL link are fed to two
copies of the autopilot's EKF beside the run: (a) all of eq. (26), (b) without the DVL.
GPS fixes are withheld from both (the vehicle idles at the surface on its buoyancy; the
paper's Fig. 4 is submerged). The plant's sensor models are used as configured: white
noise, no bias.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from cuv_hil.analysis.paper import metrics, plotting
from cuv_hil.analysis.paper.hil_trace import Trace, run_traced, scenario
from cuv_hil.autopilot.ekf import EkfEstimator
from cuv_hil.autopilot.guidance import paper_fig3_kinematics
from cuv_hil.autopilot.measurements import ImuMeasurement, PositionFix, VelocityMeasurement
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.plant.params import TranslationDof

SEEDS = (1, 2, 3)
STEP_S = 0.25  # s; the profile's steps while it accelerates
RAMP_S = 6.0  # s; after this the profile is at 99.8 % of its cruise speed: one constant segment
# Not in the plant's sensor models: the what-if of docs/paper.md, a constant accelerometer bias drawn per
# seed, added to the decoded measurements beside the run. *assumed*: a MEMS accelerometer's turn-on bias.
BIAS_SIGMA_MPS2 = 0.05


def fig3_thrust_profile(surge: TranslationDof) -> list[dict]:
    """MANUAL profile segments (start_s, six thrusts N) that make the plant follow Fig. 3."""
    segments = []
    for k in range(int(RAMP_S / STEP_S) + 1):
        t_s = k * STEP_S
        mid = t_s + STEP_S / 2 if t_s < RAMP_S else t_s
        accel, speed, _ = paper_fig3_kinematics(mid)
        force = surge.mass_kg * accel + surge.drag_linear_kg_s * speed + surge.drag_quadratic_kg_m * speed * abs(speed)
        half = round(force / 2.0, 3)
        segments.append({"start_s": t_s, "thrust_n": [half, half, 0.0, 0.0, 0.0, 0.0]})
    return segments


def with_accel_bias(measurements: list, bias_mps2: float) -> list:
    """The measurements with a constant ``bias_mps2`` on the accelerometer's x axis (new objects)."""
    def biased(m):
        if isinstance(m, ImuMeasurement):
            ax, ay, az = m.accel_mps2
            return replace(m, accel_mps2=(ax + bias_mps2, ay, az))
        return m

    return [biased(m) for m in measurements]


def estimate_track(trace: Trace, nav: NavigationParams, *, use_velocity: bool, accel_bias_mps2: float = 0.0) -> np.ndarray:
    """(N, 2) position estimate of a fresh EKF fed the trace's measurements, at each tick of the trace."""
    ekf = EkfEstimator(nav.ekf, nav.depth_filter)
    tick_ns = np.round(np.asarray(trace.t_s) * 1e9).astype(np.int64)
    out = np.full((len(tick_ns), 2), np.nan)
    ms = [m for m in with_accel_bias(trace.measurements, accel_bias_mps2)
          if not isinstance(m, PositionFix) and (use_velocity or not isinstance(m, VelocityMeasurement))]
    j = 0
    for i, t_ns in enumerate(tick_ns):
        while j < len(ms) and ms[j].t_ns <= t_ns:
            ekf.on_measurement(ms[j])
            j += 1
        est = ekf.estimate()
        if est is not None:
            out[i] = (est.north_m, est.east_m)
    return out


def run_seed(seed: int, duration_s: float) -> dict:
    config = scenario("paper_fig4", {"seed": seed, "duration_s": duration_s})
    trace = run_traced(config, keep_measurements=True)
    arr = trace.arrays()
    truth_ne = arr["truth"][:, :2]
    nav = config.autopilot.navigation
    err_a = metrics.position_error_m(truth_ne, estimate_track(trace, nav, use_velocity=True))
    err_b = metrics.position_error_m(truth_ne, estimate_track(trace, nav, use_velocity=False))
    bias = float(np.random.default_rng(seed).normal(0.0, BIAS_SIGMA_MPS2))
    err_a_bias = metrics.position_error_m(truth_ne, estimate_track(trace, nav, use_velocity=True, accel_bias_mps2=bias))
    err_b_bias = metrics.position_error_m(truth_ne, estimate_track(trace, nav, use_velocity=False, accel_bias_mps2=bias))
    return {"t_s": arr["t_s"], "truth_ne": truth_ne, "error_a_m": err_a, "error_b_m": err_b,
            "bias_mps2": bias, "error_a_bias_m": err_a_bias, "error_b_bias_m": err_b_bias}


def run(out_dir: Path, *, quick: bool = False, progress=lambda s: None, mapper=map) -> dict:
    duration_s = 30.0 if quick else 90.0
    seeds = SEEDS[:1] if quick else SEEDS
    progress(f"fig4: seeds {', '.join(map(str, seeds))}")
    runs = list(mapper(_one, [(seed, duration_s) for seed in seeds]))
    rms_a = [metrics.rms(r["error_a_m"]) for r in runs]
    rms_b = [metrics.rms(r["error_b_m"]) for r in runs]
    rms_a_bias = [metrics.rms(r["error_a_bias_m"]) for r in runs]
    rms_b_bias = [metrics.rms(r["error_b_bias_m"]) for r in runs]
    plotting.fig4(out_dir / "fig4_position_error.png", runs, seeds, "error_a_m", "error_b_m", "sensors as configured")
    plotting.fig4(out_dir / "fig4_position_error_bias.png", runs, seeds, "error_a_bias_m", "error_b_bias_m",
                  f"with an accelerometer bias (σ {BIAS_SIGMA_MPS2} m/s², assumed)")
    return {
        "duration_s": duration_s,
        "seeds": list(seeds),
        "rms_error_accel_velocity_m": rms_a,
        "rms_error_accel_only_m": rms_b,
        "final_error_accel_velocity_m": [float(r["error_a_m"][-1]) for r in runs],
        "final_error_accel_only_m": [float(r["error_b_m"][-1]) for r in runs],
        "distance_travelled_m": [float(np.sum(np.hypot(*np.diff(r["truth_ne"], axis=0).T))) for r in runs],
        "verdict": metrics.verdict_fig4(rms_a, rms_b),
        "accel_bias_mps2": [r["bias_mps2"] for r in runs],
        "rms_error_accel_velocity_bias_m": rms_a_bias,
        "rms_error_accel_only_bias_m": rms_b_bias,
        "verdict_with_bias": metrics.verdict_fig4(rms_a_bias, rms_b_bias),
        "figures": ["fig4_position_error.png", "fig4_position_error_bias.png"],
    }



def _one(args: tuple[int, float]) -> dict:
    return run_seed(*args)
