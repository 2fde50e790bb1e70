"""A campaign's outputs: the results table (CSV; Parquet too where pyarrow is installed), the
summary (pass rate, percentiles of each criterion, the worst runs) and plots."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from cuv_hil.mission.campaign import RunRow

PERCENTILES = (5, 50, 95)
WORST = 3
# the metric that ranks runs from worst, per campaign kind (larger is worse)
RANK_BY = ("final_error_m", "t99_s")


def table(rows: Sequence[RunRow]) -> tuple[list[str], list[dict]]:
    records = [r.table_row() for r in rows]
    columns: list[str] = []
    for rec in records:
        columns += [k for k in rec if k not in columns]
    return columns, records


def write_table(rows: Sequence[RunRow], out_dir: Path) -> list[str]:
    columns, records = table(rows)
    path = out_dir / "results.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for rec in records:
            writer.writerow({k: _cell(rec.get(k)) for k in columns})
    written = [str(path)]
    try:
        import pyarrow  # noqa: F401  (optional: not a dependency)
    except ImportError:
        return written
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist(records), out_dir / "results.parquet")
    return written + [str(out_dir / "results.parquet")]


def _cell(value) -> object:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return "" if value is None else value


def summary(rows: Sequence[RunRow]) -> dict:
    n = len(rows)
    out: dict = {"runs": n, "passed": sum(r.passed for r in rows), "errors": sum(bool(r.error) for r in rows)}
    out["pass_rate"] = out["passed"] / n if n else None
    keys = sorted({k for r in rows for k, v in r.metrics.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
    out["percentiles"] = {}
    for k in keys:
        values = np.array([r.metrics[k] for r in rows if isinstance(r.metrics.get(k), (int, float))], dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            out["percentiles"][k] = {f"p{p}": float(np.percentile(values, p)) for p in PERCENTILES} | {"max": float(values.max())}
    out["worst"] = [{"index": r.index, "seed": r.seed, "passed": r.passed, "error": r.error, **r.labels,
                     **{k: r.metrics.get(k) for k in RANK_BY if k in r.metrics}, "log": r.log} for r in worst(rows)]
    return out


def _badness(r: RunRow) -> tuple:
    key = next((r.metrics[k] for k in RANK_BY if isinstance(r.metrics.get(k), (int, float))), math.inf)
    return (r.passed, -(key if math.isfinite(key) else math.inf))


def worst(rows: Sequence[RunRow], n: int = WORST) -> list[RunRow]:
    """Failed runs first, then by the ranking metric, largest first."""
    return sorted(rows, key=_badness)[:n]


def write_summary(rows: Sequence[RunRow], out_dir: Path, extra: dict) -> dict:
    doc = {**extra, **summary(rows)}
    (out_dir / "summary.json").write_text(json.dumps(doc, indent=2, default=str))
    return doc


def write_plots(rows: Sequence[RunRow], out_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    keys = [k for k in ("final_error_m", "max_cross_track_m", "energy_wh", "all_reached_s", "t99_s", "final_speed_mps")
            if any(isinstance(r.metrics.get(k), (int, float)) for r in rows)]
    if keys:
        fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.2), squeeze=False)
        for ax, k in zip(axes[0], keys):
            values = [r.metrics[k] for r in rows if isinstance(r.metrics.get(k), (int, float)) and math.isfinite(r.metrics[k])]
            ax.hist(values, bins=min(20, max(5, len(values) // 2)))
            ax.set_xlabel(k)
            ax.set_ylabel("runs")
        fig.tight_layout()
        path = out_dir / "distributions.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(str(path))
    tracked = [r for r in worst(rows) if r.track]
    if tracked:
        fig, ax = plt.subplots(figsize=(5, 5))
        for r in tracked:
            t = np.array(r.track)
            ax.plot(t[:, 2], t[:, 1], label=f"run {r.index} (seed {r.seed}){'' if r.passed else ', failed'}")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
        ax.set_title("tracks of the worst runs")
        path = out_dir / "worst_tracks.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(str(path))
    return written
