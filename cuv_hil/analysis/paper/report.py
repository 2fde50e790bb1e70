"""The experiments by name, the metrics file, and the generated tables of ``docs/paper.md``.

``docs/paper.md`` has two generated verdict tables: the full experiments' between
``<!-- verdicts:begin -->`` and ``<!-- verdicts:end -->`` (``verdict_table`` of
docs/paper_figures/metrics.json, ``cuv-hil paper all``), and the quick ones' (``--quick``, what the
tests run) between ``<!-- verdicts-quick:begin -->`` and ``<!-- verdicts-quick:end -->``
(docs/paper_figures/quick/metrics.json). ``update_doc`` rewrites one; tests/test_paper.py checks
both against their metrics files, tests/test_paper_verdicts.py the quick one against fresh runs.
"""

from __future__ import annotations

import importlib
import json
import math
import re
from pathlib import Path
from typing import Any

from cuv_hil.analysis.paper.metrics import CLAIMS

EXPERIMENTS = ("fig4", "fig5", "fig7", "consistency", "nees_model", "surfacing", "current")
BLOCKS = ("verdicts", "verdicts-quick")  # the full runs' table, the quick runs' table


def _markers(block: str) -> tuple[str, str]:
    if block not in BLOCKS:
        raise ValueError(f"no verdict block {block!r}")
    return f"<!-- {block}:begin -->", f"<!-- {block}:end -->"


def experiment(name: str):
    """The module of experiment ``name`` (imported on use: matplotlib and the plant are not cheap)."""
    return importlib.import_module(f"cuv_hil.analysis.paper.{name}")


def clean(value: Any) -> Any:
    """JSON-ready: numpy scalars to floats, non-finite to None."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if hasattr(value, "item") and callable(value.item):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def merge_metrics(path: Path, results: dict[str, dict]) -> dict:
    """metrics.json with ``results`` written over the experiments they name; the whole file."""
    data = json.loads(path.read_text()) if path.exists() else {}
    data.update(clean(results))
    path.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n")
    return data


def _yes(v: bool) -> str:
    return "**holds**" if v else "**does not hold**"


def _fmt(values: list[float | None], digits: int = 2) -> str:
    return " / ".join("—" if v is None else f"{v:.{digits}f}" for v in values)


def verdict_rows(metrics: dict) -> list[tuple[str, str, str]]:
    """(claim, our numbers, verdict) for each of the paper's claims present in ``metrics``."""
    rows = []
    if "fig4" in metrics:
        m = metrics["fig4"]
        rows.append((CLAIMS["fig4"],
                     f"RMS error (a) {_fmt(m['rms_error_accel_velocity_m'])} m vs (b) {_fmt(m['rms_error_accel_only_m'])} m "
                     f"(seeds {', '.join(map(str, m['seeds']))}); with an assumed accelerometer bias: "
                     f"(a) {_fmt(m['rms_error_accel_velocity_bias_m'])} vs (b) {_fmt(m['rms_error_accel_only_bias_m'])} m",
                     f"{_yes(m['verdict'])} with the sensors as configured; {_yes(m['verdict_with_bias'])} with the bias"))
    if "fig5" in metrics:
        m = metrics["fig5"]
        others = "".join(f"; seed {s}: EKF {_fmt(o['rms_cross_track_per_lap_ekf_m'])} m, raw "
                         f"{_fmt(o['rms_cross_track_per_lap_raw_m'])} m" for s, o in m.get("other_seeds", {}).items())
        rows.append((CLAIMS["fig5"],
                     f"RMS cross-track per lap, EKF {_fmt(m['rms_cross_track_per_lap_ekf_m'])} m, "
                     f"raw {_fmt(m['rms_cross_track_per_lap_raw_m'])} m{others}",
                     _yes(m["verdict"]) + ("" if "other_seeds" not in m else f" on seed {m['seed']}" + "".join(
                         f"; {_yes(o['verdict'])} on seed {s}" for s, o in m["other_seeds"].items()))))
    if "fig7" in metrics:
        m = metrics["fig7"]
        e, r = m["runs"]["with EKF"], m["runs"]["without EKF (raw)"]
        parts = ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in m["verdict_parts"].items())
        others = "".join(
            f"; seed {s}: {', '.join(k for k, v in o['verdict_parts'].items() if v) or 'none'} of the three"
            for s, o in m.get("other_seeds", {}).items())
        rows.append((CLAIMS["fig7"],
                     f"TV {e['thrust_total_variation_n']:.0f} vs {r['thrust_total_variation_n']:.0f} N, "
                     f"∫F² {e['thrust_squared_integral_n2s']:.0f} vs {r['thrust_squared_integral_n2s']:.0f} N²s, "
                     f"overshoot {e['overshoot_m']:.2f} vs {r['overshoot_m']:.2f} m, "
                     f"settling {_fmt([e['settling_time_s']], 1)} vs {_fmt([r['settling_time_s']], 1)} s ({parts}){others}",
                     _yes(m["verdict"]) + ("" if "other_seeds" not in m else f" on seed {m['seed']}" + "".join(
                         f"; {_yes(o['verdict'])} on seed {s}" for s, o in m["other_seeds"].items()))))
    return rows


def verdict_table(metrics: dict) -> str:
    lines = ["| the paper's claim | our numbers (EKF vs without) | verdict |", "|---|---|---|"]
    lines += [f"| {c} | {n} | {v} |" for c, n, v in verdict_rows(metrics)]
    return "\n".join(lines)


def doc_verdict_block(doc_text: str, block: str = "verdicts") -> str:
    begin, end = _markers(block)
    m = re.search(re.escape(begin) + r"\n(.*?)" + re.escape(end), doc_text, re.S)
    if m is None:
        raise ValueError(f"no {begin} … {end} block")
    return m.group(1).rstrip("\n")


def doc_verdicts(doc_text: str, block: str = "verdicts") -> dict[str, str]:
    """{claim: verdict cell} of one of the page's verdict tables, as written there."""
    rows = [line.split(" | ") for line in doc_verdict_block(doc_text, block).splitlines()[2:]]
    return {cells[0].lstrip("| "): cells[-1].rstrip(" |") for cells in rows}


def update_doc(doc_path: Path, metrics: dict, block: str = "verdicts") -> None:
    begin, end = _markers(block)
    text = doc_path.read_text()
    doc_verdict_block(text, block)  # it must be there
    new = re.sub(re.escape(begin) + r"\n.*?" + re.escape(end), lambda _: f"{begin}\n{verdict_table(metrics)}\n{end}",
                 text, flags=re.S)
    doc_path.write_text(new)


def summary_rows(metrics: dict) -> list[tuple[str, str, str]]:
    """(experiment, quantity, value) for the CLI's closing table."""
    rows = []
    for claim, numbers, verdict in verdict_rows(metrics):
        rows.append((claim.split(":")[0], numbers, verdict.replace("**", "")))
    if "consistency" in metrics:
        c = metrics["consistency"]
        lo, hi = c["bounds_95"]
        for name, starts in c["filters"].items():
            for start, q in starts.items():
                rows.append((f"NEES, {name}, {start}", f"mean ANEES {q['mean_anees']:.2f} (95 % bounds {lo:.2f}–{hi:.2f}, "
                             f"{c['seeds']} seeds); inside {100 * q['fraction_inside_bounds']:.0f} % of the time",
                             "consistent" if q["consistent"] else "inconsistent"))
    if "nees_model" in metrics:
        c = metrics["nees_model"]
        lo, hi = c["bounds_95"]
        for name, truths in c["filters"].items():
            predicted = truths["predicted u̇ ratio, constant truth"]
            for truth, q in truths.items():
                if not isinstance(q, dict):
                    continue
                u_dot = q["mean_normalised_error_per_state"]["u̇"]
                rows.append((f"NEES, {name}, {truth} (synthetic)",
                             f"mean ANEES {q['mean_anees']:.2f} ({lo:.2f}–{hi:.2f}), inside {100 * q['fraction_inside_bounds']:.0f} %; "
                             f"u̇ e²/P {u_dot:.2f} (constant truth predicts {predicted:.2f})",
                             "consistent" if q["consistent"] else "inconsistent"))
    if "surfacing" in metrics:
        s = metrics["surfacing"]
        rows.append(("surfacing", f"RMS position error {s['rms_position_error_surfacing_m']:.2f} m surfacing every "
                     f"{s['every_s']:g} s vs {s['rms_position_error_never_m']:.2f} m never",
                     f"< {s['target_rms_m']:g} m: {'yes' if s['meets_target'] else 'no'}"))
    if "current" in metrics:
        c = metrics["current"]
        rows.append(("cross current", f"RMS cross-track per lap, PI {_fmt(c['rms_cross_track_per_lap_pi_m'])} m, "
                     f"P only {_fmt(c['rms_cross_track_per_lap_p_m'])} m", ""))
    return rows
