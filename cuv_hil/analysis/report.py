"""A flight's report: its figures (duration, distance, errors, effort, failsafes, messages),
PNG plots and one HTML page, from the merged MCAP of a run.

Reading goes through ``cuv_hil.log.open_log``: a damaged log gives a report of what is
readable (the page says so) and the caller gets the log's error afterwards; a file that
is not MCAP, or holds no flight, is a ``UserError``.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cuv_hil.autopilot.ekf import X, Y
from cuv_hil.errors import UserError
from cuv_hil.log import FlightLog, open_log

Progress = Callable[[str, int, int], None]
_TOPICS = ("/plant/truth", "/autopilot/estimate", "/autopilot/output", "/autopilot/navigation", "/plant/events",
           "/plant/summary", "/autopilot/summary")


@dataclass
class FlightData:
    """Time series of one flight (times in s of simulated time), numpy arrays."""

    t_s: np.ndarray  # truth
    eta: np.ndarray  # (n, 6) x, y, z, phi, theta, psi
    nu: np.ndarray  # (n, 6) u, v, w, p, q, r
    thrust_n: np.ndarray  # (n, 6)
    duty_pct: np.ndarray  # (n, 6) ESC duties
    est_t_s: np.ndarray
    est: np.ndarray  # (m, 5) north, east, heading, surge, depth (nan when none)
    est_var: np.ndarray  # (m, 2) EKF variance of north, east (m^2); nan without an EKF
    mode_t_s: np.ndarray
    modes: list[str]
    plan: np.ndarray  # (k, 2) target north, east as the guidance saw them
    failsafes: int = 0
    summaries: dict[str, dict] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)
    damage: str | None = None


def read_flight(log: FlightLog, progress: Progress | None = None) -> FlightData:
    present = {c.topic for c in log.channels.values()}
    if "/plant/truth" not in present:
        raise UserError(f"{log.path}: no /plant/truth topic: not a cuv-hil flight log (topics: {len(present)})")
    truth, est, est_var, modes, plan = [], [], [], [], []
    failsafes, summaries = 0, {}
    total = log.message_count or 1
    seen = 0
    for m in log.messages([t for t in _TOPICS if t in present], allow_damaged=True):
        d, t_s = m.data, m.t_ns / 1e9
        if m.topic == "/plant/truth":
            truth.append((t_s, *d["eta"], *d["nu"], *d["thrust_n"], *d.get("esc_duty_pct", (math.nan,) * 6)))
        elif m.topic == "/autopilot/estimate":
            depth = d.get("depth_m")
            est.append((t_s, d["north_m"], d["east_m"], d["heading_rad"], d.get("surge_mps", math.nan),
                        math.nan if depth is None else depth))
            var = d.get("P_diag")
            est_var.append((var[X], var[Y]) if var else (math.nan, math.nan))
        elif m.topic == "/autopilot/output":
            modes.append((t_s, d["mode"]))
        elif m.topic == "/autopilot/navigation":
            if "target_north_m" in d and "target_east_m" in d:
                plan.append((d["target_north_m"], d["target_east_m"]))
        elif m.topic == "/plant/events":
            failsafes += d.get("event") == "failsafe_start"
        else:
            summaries[m.topic.split("/")[1]] = d
        seen += 1
        if progress is not None and seen % 20000 == 0:
            progress("reading", seen, total)
    if not truth:
        raise UserError(f"{log.path}: /plant/truth holds no readable message")
    tr = np.array(truth, dtype=float)
    es = np.array(est, dtype=float).reshape(-1, 6)
    error = log.damage_error()
    return FlightData(
        t_s=tr[:, 0], eta=tr[:, 1:7], nu=tr[:, 7:13], thrust_n=tr[:, 13:19], duty_pct=tr[:, 19:25],
        est_t_s=es[:, 0], est=es[:, 1:], est_var=np.array(est_var, dtype=float).reshape(-1, 2),
        mode_t_s=np.array([t for t, _ in modes]), modes=[name for _, name in modes],
        plan=np.array(plan, dtype=float).reshape(-1, 2), failsafes=failsafes, summaries=summaries,
        message_counts={t.topic: t.count for t in log.summary().topics},
        damage=None if error is None else str(error),
    )


def truth_at(flight: FlightData, t_s: np.ndarray) -> np.ndarray:
    """Truth (n, 6) eta at the estimate's times (the nearest earlier truth sample; both are per tick)."""
    idx = np.clip(np.searchsorted(flight.t_s, t_s, side="right") - 1, 0, len(flight.t_s) - 1)
    return flight.eta[idx]


def position_error(flight: FlightData) -> np.ndarray:
    """(m, 2) estimate − truth, north and east (m)."""
    if len(flight.est_t_s) == 0:
        return np.zeros((0, 2))
    return flight.est[:, :2] - truth_at(flight, flight.est_t_s)[:, :2]


def figures(flight: FlightData) -> dict:
    """The flight's table: what a reader wants first."""
    dt = np.diff(flight.t_s)
    step = np.hypot(np.diff(flight.eta[:, 0]), np.diff(flight.eta[:, 1]))
    err = np.hypot(*position_error(flight).T) if len(flight.est_t_s) else np.zeros(0)
    thrust = flight.thrust_n[:-1]
    surge_force = thrust[:, 0] + thrust[:, 1]
    heave_force = thrust[:, 2:].sum(axis=1)
    power_w = np.abs(surge_force * flight.nu[:-1, 0]) + np.abs(heave_force * flight.nu[:-1, 2])
    links = {side: s.get("link", {}) for side, s in flight.summaries.items()}
    def logged(side: str, direction: str) -> int:
        return sum(n for t, n in flight.message_counts.items() if t.startswith(f"/{side}/link/hil/{direction}/"))

    mavlink = {side: {"sent": c.get("sent"), "received": c.get("received"),
                      "logged_sent": logged(side, "tx"), "logged_received": logged(side, "rx")}
               for side, c in links.items()}
    return {
        "duration_s": float(flight.t_s[-1] - flight.t_s[0]),
        "distance_m": float(step.sum()),
        "max_depth_m": float(flight.eta[:, 2].max()),
        "position_error_max_m": float(err.max()) if err.size else None,
        "position_error_rms_m": float(np.sqrt(np.mean(err**2))) if err.size else None,
        "thrust_squared_n2s": float((np.sum(thrust**2, axis=1) * dt).sum()),
        "thrust_work_j": float((power_w * dt).sum()),
        "failsafes": flight.failsafes,
        "mavlink": mavlink,  # per side: the run summary's counters and the log's messages
        "messages_in_log": sum(flight.message_counts.values()),
        "damaged": flight.damage,
    }


_ROWS = (
    ("duration", "duration_s", "s"),
    ("distance travelled (truth)", "distance_m", "m"),
    ("max depth", "max_depth_m", "m"),
    ("max position error (estimate − truth)", "position_error_max_m", "m"),
    ("RMS position error", "position_error_rms_m", "m"),
    ("effort ∫Σ thrust² dt", "thrust_squared_n2s", "N²·s"),
    ("thrust work ∫|F_surge·u| + |F_heave·w| dt", "thrust_work_j", "J"),
    ("failsafes (plant: no usable command)", "failsafes", ""),
    ("messages in the log", "messages_in_log", ""),
)


def _cell(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"
    return html.escape(str(value))


def html_page(title: str, figs: dict, images: list[tuple[str, str]]) -> str:
    rows = "".join(f"<tr><td>{html.escape(label)}</td><td>{_cell(figs[key])}</td><td>{unit}</td></tr>"
                   for label, key, unit in _ROWS)
    for side, c in figs["mavlink"].items():
        rows += (f"<tr><td>MAVLink on the HIL link, {html.escape(side)}: sent / received (logged)</td>"
                 f"<td>{_cell(c['sent'])} / {_cell(c['received'])} ({_cell(c['logged_sent'])} / "
                 f"{_cell(c['logged_received'])})</td><td>messages</td></tr>")
    warning = f"<p class='warn'>{html.escape(figs['damaged'])}</p>" if figs["damaged"] else ""
    imgs = "".join(f"<figure><img src='{name}' alt='{html.escape(caption)}'><figcaption>{html.escape(caption)}"
                   f"</figcaption></figure>" for name, caption in images)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} table{{border-collapse:collapse}}
td{{border:1px solid #ccc;padding:3px 8px}} img{{max-width:100%}} .warn{{color:#b00;font-weight:bold}}</style>
</head><body><h1>{html.escape(title)}</h1>{warning}<table>{rows}</table>{imgs}</body></html>
"""


def write_report(path: str | Path, out_dir: str | Path, progress: Progress | None = None) -> dict:
    """Plots and ``index.html`` in ``out_dir``; the figures (with ``damaged`` set for a damaged log)."""
    from cuv_hil.analysis import plots

    log = open_log(path, None if progress is None else lambda done, total: progress("indexing", done, total))
    flight = read_flight(log, progress)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report folder {out}: {exc.strerror or exc}") from exc
    images = []
    for i, (name, caption, draw) in enumerate(plots.PLOTS):
        plots.save(draw(flight), out / name)
        images.append((name, caption))
        if progress is not None:
            progress("plotting", i + 1, len(plots.PLOTS))
    figs = figures(flight)
    (out / "index.html").write_text(html_page(f"Flight report: {Path(path).name}", figs, images))
    figs["html"] = str(out / "index.html")
    figs["plots"] = [str(out / name) for name, _ in images]
    return figs
