"""The figures (matplotlib, Agg backend, ~90 dpi PNGs, small)."""

from __future__ import annotations

import functools
import threading
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 90
_LOCK = threading.Lock()  # pyplot's state is global: experiments run in threads draw one at a time


def _locked(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _LOCK:
            return fn(*args, **kwargs)

    return wrapper


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


@_locked
def fig4(path: Path, runs: list[dict], seeds, key_a: str, key_b: str, note: str) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for r, seed in zip(runs, seeds):
        axes[0].plot(r["t_s"][::25], r[key_a][::25], lw=0.8, label=f"seed {seed}")
        axes[1].plot(r["t_s"][::25], r[key_b][::25], lw=0.8, label=f"seed {seed}")
    axes[0].set_title(f"(a) acceleration + velocity, {note}", fontsize=8)
    axes[1].set_title(f"(b) acceleration only, {note}", fontsize=8)
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.set_ylabel("position error (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, path)


@_locked
def paths(path: Path, title: str, tracks: dict[str, np.ndarray], reference: np.ndarray | None = None,
          target: tuple[float, float] | None = None) -> None:
    """North-east paths (east right, north up)."""
    fig, ax = plt.subplots(figsize=(4.6, 4.2))
    if reference is not None:
        closed = np.vstack((reference, reference[:1]))
        ax.plot(closed[:, 1], closed[:, 0], "k--", lw=0.8, label="reference")
    if target is not None:
        ax.plot(target[1], target[0], "kx", ms=8, label="target")
    for name, ne in tracks.items():
        ax.plot(ne[::25, 1], ne[::25, 0], lw=0.9, label=name)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


@_locked
def series(path: Path, title: str, ylabel: str, curves: dict[str, tuple[np.ndarray, np.ndarray]],
           hline: float | None = None, step: int = 25) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for name, (t, y) in curves.items():
        ax.plot(t[::step], y[::step], lw=0.8, label=name)
    if hline is not None:
        ax.axhline(hline, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


@_locked
def thrusters(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """Fig. 6: HL and HR demands, one panel per estimator."""
    fig, axes = plt.subplots(len(curves), 1, figsize=(6, 1.8 + 1.6 * len(curves)), sharex=True)
    for ax, (name, (t, thrust)) in zip(np.atleast_1d(axes), curves.items()):
        ax.plot(t[::5], thrust[::5, 0], lw=0.5, label="HL")
        ax.plot(t[::5], thrust[::5, 1], lw=0.5, label="HR")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("thrust (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    _save(fig, path)


@_locked
def nees(path: Path, t_s: np.ndarray, curves: dict[str, np.ndarray], bounds: tuple[float, float],
         note: str = "") -> None:
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for name, y in curves.items():
        ax.semilogy(t_s, y, lw=0.8, label=name)
    for b in bounds:
        ax.axhline(b, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("average NEES (6 states)")
    ax.set_title("filter consistency, 95 % χ² bounds dotted" + (f" ({note})" if note else ""), fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    _save(fig, path)
