"""`cuv-hil mission run | check | export`: scripted missions with pass/fail criteria."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cuv_hil.cli._output import print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    mission = sub.add_parser("mission", help="scripted missions: run one with a verdict, check or convert a file")
    msub = mission.add_subparsers(dest="mission_command", metavar="COMMAND", required=True)

    run = msub.add_parser(
        "run",
        help="fly a mission (YAML, QGC .plan or WPL 110): upload over the GCS link, arm, AUTO, events, verdict",
        description="Exit code 0 when every criterion passes, 1 when one fails, 2 for a bad file.",
    )
    run.add_argument("file", help="mission: YAML (configs/missions/), QGroundControl .plan, or QGC WPL 110 text")
    run.add_argument("--config", help="run config (default configs/default.yaml)")
    run.add_argument("--criteria", metavar="F", help="criteria YAML (replaces the mission's; for .plan/WPL files)")
    run.add_argument("--realtime", action="store_true", help="paced by the clock (default: lockstep)")
    run.add_argument("--seed", type=int, help="the run's seed (default: the mission's)")
    run.add_argument("--out", metavar="DIR", default="runs", help="flight log, result.json and report here")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")
    run.set_defaults(handler=_run)

    check = msub.add_parser("check", help="load and validate a mission file; print its waypoints")
    check.add_argument("file")
    check.add_argument("--json", action="store_true")
    check.set_defaults(handler=_check)

    export = msub.add_parser("export", help="write a mission as a QGroundControl .plan or a QGC WPL 110 file")
    export.add_argument("file")
    export.add_argument("--format", choices=("plan", "wpl"), required=True)
    export.add_argument("-o", "--output", required=True, metavar="FILE")
    export.set_defaults(handler=_export)


def _base(args: argparse.Namespace):
    from cuv_hil.system import load_run_config

    return load_run_config(getattr(args, "config", None))


def _run(args: argparse.Namespace) -> int:
    from cuv_hil.mission.runner import load_any, run_mission

    base = _base(args)
    mission = load_any(args.file, base, args.criteria)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seed = args.seed if args.seed is not None else mission.seed
    stem = f"{mission.name}-seed{seed}"
    log_path = str(out / f"{stem}.mcap")
    if not args.json:
        print(f"  mission {mission.name}: {mission.duration_s:g} s simulated, "
              f"{'real time' if args.realtime else 'lockstep'}, log {log_path}", file=sys.stderr, flush=True)
    result = run_mission(mission, base, seed=seed, realtime=args.realtime, log_path=log_path, source=args.file)
    doc = result.as_dict()
    (out / f"{stem}.json").write_text(json.dumps(doc, default=str, indent=2))
    doc["report"] = _report(log_path, out / f"{stem}-report")
    if args.json:
        print_json(doc)
    else:
        rows = [(v.criterion, v.value, v.limit, "PASS" if v.ok else "FAIL") for v in result.verdicts]
        if result.error:
            rows.append(("run", result.error, "", "FAIL"))
        rows.append(("verdict", "", "", "PASS" if result.passed else "FAIL"))
        print_table(f"mission {mission.name} (seed {seed})", ["criterion", "value", "limit", ""], rows)
        for t_s, what in result.events:
            print(f"  t = {t_s:7.2f} s  {what}")
        print(f"  flight log {log_path}" + (f", report {doc['report']}" if doc["report"] else ""))
    return 0 if result.passed else 1


def _report(log_path: str, out_dir: Path) -> str | None:
    """The flight report's HTML page (``cuv_hil.analysis.report``)."""
    from cuv_hil.analysis.report import write_report

    if not Path(log_path).exists():
        return None
    return write_report(log_path, out_dir)["html"]


def _check(args: argparse.Namespace) -> int:
    from cuv_hil.mission.runner import load_any, run_origin

    base = _base(args)
    mission = load_any(args.file, base)
    points = mission.ned_waypoints(run_origin(base))
    if args.json:
        print_json({"name": mission.name, "duration_s": mission.duration_s, "waypoints": points,
                    "events": [e.model_dump() for e in mission.events], "criteria": mission.criteria.model_dump()})
        return 0
    rows = [(i, f"{n:.2f}", f"{e:.2f}", f"{d:.2f}", wp.hold_s, wp.speed_mps or "-")
            for i, ((n, e, d), wp) in enumerate(zip(points, mission.waypoints))]
    print_table(f"mission {mission.name}: {mission.duration_s:g} s, {len(mission.events)} events",
                ["#", "north m", "east m", "depth m", "hold s", "speed m/s"], rows)
    return 0


def _export(args: argparse.Namespace) -> int:
    from cuv_hil.mission.qgc_plan import export_plan
    from cuv_hil.mission.runner import load_any, run_origin
    from cuv_hil.mission.wpl import export_wpl

    base = _base(args)
    mission = load_any(args.file, base)
    text = (export_plan if args.format == "plan" else export_wpl)(mission, run_origin(base))
    Path(args.output).write_text(text)
    print(f"wrote {args.output} ({len(mission.waypoints)} waypoints)")
    return 0
