"""The report's plots: one function per figure, each taking a ``report.FlightData``.

Matplotlib with the Agg backend (no display); every axis has its quantity and unit,
every figure a legend where it has more than one line.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

THRUSTERS = ("HL", "HR", "VFL", "VFR", "VBL", "VBR")
_TRUTH, _EST, _PLAN = "tab:blue", "tab:orange", "tab:green"


def save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig(rows: int = 1, height: float = 3.6, **kwargs):
    fig, axes = plt.subplots(rows, 1, figsize=(9, height * rows), sharex=rows > 1, squeeze=False, **kwargs)
    return fig, axes[:, 0]


def track(f) -> Figure:
    fig, (ax,) = _fig(height=6.5)
    ax.plot(f.eta[:, 1], f.eta[:, 0], color=_TRUTH, label="truth")
    if len(f.est_t_s):
        ax.plot(f.est[:, 1], f.est[:, 0], color=_EST, lw=1, label="estimate (EKF)")
    if len(f.plan):
        plan = np.unique(f.plan, axis=0)
        ax.plot(plan[:, 1], plan[:, 0], "x", color=_PLAN, ms=5, label="plan (guidance targets)")
    ax.plot(f.eta[0, 1], f.eta[0, 0], "o", color="k", label="start")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Track (NED, seen from above)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def position_error(f) -> Figure:
    from cuv_hil.analysis.report import position_error as error_of

    fig, axes = _fig(2, height=2.8)
    err = error_of(f)
    for ax, i, name in zip(axes, (0, 1), ("north", "east")):
        if len(f.est_t_s):
            ax.plot(f.est_t_s, err[:, i], color=_EST, lw=1, label=f"{name} error (estimate − truth)")
            band = 3 * np.sqrt(f.est_var[:, i])
            if np.isfinite(band).any():
                ax.fill_between(f.est_t_s, -band, band, color="tab:gray", alpha=0.3, label="±3σ (EKF covariance)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} error (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left")
    axes[0].set_title("Position error with the EKF's ±3σ")
    axes[-1].set_xlabel("simulated time (s)")
    fig.tight_layout()
    return fig


def heading(f) -> Figure:
    fig, (ax,) = _fig()
    ax.plot(f.t_s, np.degrees(f.eta[:, 5]), color=_TRUTH, label="truth ψ")
    if len(f.est_t_s):
        ax.plot(f.est_t_s, np.degrees(f.est[:, 2]), color=_EST, lw=1, ls="--", label="estimate ψ")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("heading (deg)")
    ax.set_title("Heading")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def speeds(f) -> Figure:
    fig, (ax,) = _fig()
    for i, (name, color) in enumerate((("surge u", _TRUTH), ("sway v", "tab:purple"), ("heave w", "tab:red"))):
        ax.plot(f.t_s, f.nu[:, i], color=color, label=f"truth {name}")
    if len(f.est_t_s):
        ax.plot(f.est_t_s, f.est[:, 3], color=_EST, lw=1, ls="--", label="estimate surge u")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("speed, body frame (m/s)")
    ax.set_title("Speeds")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def depth(f) -> Figure:
    fig, (ax,) = _fig()
    ax.plot(f.t_s, f.eta[:, 2], color=_TRUTH, label="truth")
    if len(f.est_t_s) and np.isfinite(f.est[:, 4]).any():
        ax.plot(f.est_t_s, f.est[:, 4], color=_EST, lw=1, ls="--", label="estimate")
    ax.invert_yaxis()  # deeper is lower on the page
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("depth (m, down)")
    ax.set_title("Depth")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def thrusters(f) -> Figure:
    fig, (ax_duty, ax_thrust) = _fig(2, height=3.0)
    for i, name in enumerate(THRUSTERS):
        ax_duty.plot(f.t_s, f.duty_pct[:, i], lw=1, label=name)
        ax_thrust.plot(f.t_s, f.thrust_n[:, i], lw=1, label=name)
    ax_duty.set_ylabel("ESC duty (%)")
    ax_thrust.set_ylabel("thrust (N)")
    ax_thrust.set_xlabel("simulated time (s)")
    ax_duty.set_title("Thrusters: ESC duties and delivered thrusts")
    for ax in (ax_duty, ax_thrust):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")  # outside: the lines fill the axes
    fig.tight_layout()
    return fig


def modes(f) -> Figure:
    fig, (ax,) = _fig(height=2.2)
    names = list(dict.fromkeys(f.modes))
    if names:
        t = np.append(f.mode_t_s, f.mode_t_s[-1])
        start = 0
        for i in range(1, len(f.modes) + 1):
            if i == len(f.modes) or f.modes[i] != f.modes[start]:
                row = names.index(f.modes[start])
                ax.broken_barh([(t[start], t[i] - t[start])], (row - 0.4, 0.8), color=f"C{row}")
                start = i
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.6, max(len(names), 1) - 0.4)
    ax.set_xlim(f.t_s[0], f.t_s[-1])
    ax.set_xlabel("simulated time (s)")
    ax.set_title("Autopilot mode")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig


#: (file name, caption, plot) in the order of the page
PLOTS = (
    ("track.png", "2-D track: truth, estimate and plan", track),
    ("position_error.png", "position error with the EKF's ±3σ", position_error),
    ("heading.png", "heading, truth and estimate", heading),
    ("speeds.png", "body-frame speeds", speeds),
    ("depth.png", "depth", depth),
    ("thrusters.png", "ESC duties and thrusts", thrusters),
    ("modes.png", "mode timeline", modes),
)
