"""`cuv-hil run | plant | autopilot | demo`: the HIL loop, whole or one side at a time."""

from __future__ import annotations

import argparse
import datetime
import json
import signal
import sys
import time
from pathlib import Path

from cuv_hil.cli._output import print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser(
        "run",
        help="the whole loop: plant + ESCs and autopilot as separate processes over UDP",
        description="Start the plant (with the ESC emulator on its CAN bus) and the autopilot as separate "
        "processes joined by MAVLink over UDP on 127.0.0.1, run, print a summary.",
    )
    _common(run)
    run.add_argument("--log", metavar="FILE", help="flight log (default runs/<date-time>.mcap)")
    run.add_argument("--no-log", action="store_true", help="write no flight log")
    run.add_argument("--single-process", action="store_true", help="both sides in this process (lockstep only)")
    _gcs_options(run)
    run.set_defaults(handler=_run)

    demo = sub.add_parser(
        "demo",
        help="the whole loop on the shipped defaults: lockstep, a demo mission (10 m square in AUTO), flight log, summary table",
    )
    demo.add_argument("--log", metavar="FILE", help="flight log (default runs/demo-<date-time>.mcap)")
    demo.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    demo.set_defaults(handler=_demo)

    plant = sub.add_parser("plant", help="the plant alone (vehicle, sensors, ESCs), for a real autopilot")
    _common(plant)
    plant.add_argument("--link", metavar="URL", help="HIL link connection string (default from the config)")
    plant.add_argument("--log", metavar="FILE", help="flight log segment")
    plant.add_argument("--summary-json", metavar="FILE", help=argparse.SUPPRESS)
    plant.add_argument("--progress", action="store_true", help="a line on stderr per 10 s of simulated time")
    plant.set_defaults(handler=_plant)

    autopilot = sub.add_parser("autopilot", help="the autopilot alone, for a real plant or simulator")
    autopilot.add_argument("config", nargs="?", help="run config (default configs/default.yaml)")
    autopilot.add_argument("--link", metavar="URL", help="HIL link connection string (default from the config)")
    autopilot.add_argument("--log", metavar="FILE", help="flight log segment")
    autopilot.add_argument("--summary-json", metavar="FILE", help=argparse.SUPPRESS)
    autopilot.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    _gcs_options(autopilot)
    autopilot.set_defaults(handler=_autopilot)


def _gcs_options(p: argparse.ArgumentParser) -> None:
    gcs = p.add_mutually_exclusive_group()
    gcs.add_argument("--gcs", metavar="URL", help="ground-station link of the autopilot (default udpout:127.0.0.1:14550)")
    gcs.add_argument("--no-gcs", action="store_true", help="no ground-station link")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="run config (default configs/default.yaml)")
    timing = p.add_mutually_exclusive_group()
    timing.add_argument("--lockstep", dest="timing", action="store_const", const="lockstep", help="the plant is the clock")
    timing.add_argument("--realtime", dest="timing", action="store_const", const="realtime", help="paced by the clock")
    p.add_argument("--speed", type=float, help="X times real time (real time only)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds")
    p.add_argument("--seed", type=int, help="the run's seed")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field, e.g. --set autopilot.output.message=hil_actuator_controls (VALUE is YAML)",
    )


# --------------------------------------------------------------------- helpers


class _StopOnSignal:
    """SIGINT/SIGTERM set a flag the loops look at; a second one is not needed to stop."""

    def __init__(self) -> None:
        self.stopped = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, frame) -> None:
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped


def _config(args: argparse.Namespace):
    import yaml

    from cuv_hil.config import with_overrides
    from cuv_hil.errors import UserError
    from cuv_hil.system import load_run_config

    config = load_run_config(args.config)
    overrides = {}
    for key, attr in (("timing", "timing"), ("speed", "speed"), ("duration_s", "duration"), ("seed", "seed")):
        value = getattr(args, attr, None)
        if value is not None:
            overrides[key] = float(value) if key in ("speed", "duration_s") else value
    for item in getattr(args, "set", None) or ():
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set {item!r}: expected KEY=VALUE, e.g. --set duration_s=10")
        try:
            overrides[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UserError(f"--set {item!r}: VALUE is not valid YAML") from None
    if getattr(args, "gcs", None):
        overrides["autopilot.gcs.connection"] = args.gcs
    if getattr(args, "no_gcs", False):
        overrides["autopilot.gcs"] = None
    if getattr(args, "link", None):
        overrides["bridge.link" if args.handler is _plant else "autopilot.link"] = args.link
    return with_overrides(config, overrides, source="command line") if overrides else config


def _default_log(prefix: str = "") -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return str(Path("runs") / f"{prefix}{stamp}.mcap")


def _write_summary(args: argparse.Namespace, summary: dict) -> None:
    """For the launcher: a file; by hand: the summary on stdout (always JSON: it is nested)."""
    if args.summary_json:
        Path(args.summary_json).write_text(json.dumps(summary))
    else:
        print_json(summary)


# ------------------------------------------------------------------- handlers


def _plant(args: argparse.Namespace) -> int:
    from cuv_hil.launch import run_plant_side

    config = _config(args)
    stop = _StopOnSignal()
    wall0 = time.monotonic()

    def progress(t_ns: int) -> None:
        if args.progress and t_ns % 10_000_000_000 == 0:
            wall = time.monotonic() - wall0
            print(f"  plant: t = {t_ns / 1e9:.0f} s simulated, {wall:.1f} s wall", file=sys.stderr, flush=True)

    # a launcher's child (--summary-json) leaves its segment compact: the launcher's merge expands it
    summary = run_plant_side(config, should_stop=stop, log_path=args.log, progress=progress,
                             finalize_log=not args.summary_json)
    _write_summary(args, summary)
    return 1 if "error" in summary else 0


def _autopilot(args: argparse.Namespace) -> int:
    from cuv_hil.launch import run_autopilot_side

    config = _config(args)
    stop = _StopOnSignal()
    summary = run_autopilot_side(config, should_stop=stop, log_path=args.log, finalize_log=not args.summary_json)
    _write_summary(args, summary)
    return 1 if "error" in summary else 0


def _run(args: argparse.Namespace) -> int:
    from cuv_hil.errors import UserError
    from cuv_hil.launch import launch_run, run_single_process

    config = _config(args)
    if args.single_process and config.timing != "lockstep":
        raise UserError("--single-process steps both sides in turn: it needs --lockstep")
    log_path = None if args.no_log else (args.log or _default_log())
    stop = _StopOnSignal()
    if args.single_process:
        result = run_single_process(config, should_stop=stop, log_path=log_path)
    else:
        progress = None if args.json else (lambda text: print(f"  {text}", file=sys.stderr, flush=True))
        result = launch_run(config, should_stop=stop, log_path=log_path, progress=progress)
    _report(result, args.json, "cuv-hil run")
    return _exit_code(result, stop)


def _exit_code(result: dict, stop: _StopOnSignal) -> int:
    if not result["ok"]:
        return 1
    return 130 if stop.stopped else 0  # stopped by a signal: the shell's convention


def _demo(args: argparse.Namespace) -> int:
    from cuv_hil.launch import launch_run
    from cuv_hil.system import load_demo_config

    config = load_demo_config()
    stop = _StopOnSignal()
    log_path = args.log or _default_log("demo-")
    progress = None if args.json else (lambda text: print(f"  {text}", file=sys.stderr, flush=True))
    if progress is not None:
        progress(f"demo: {config.duration_s:g} s simulated, lockstep, plant and autopilot processes, log {log_path}")
    result = launch_run(config, should_stop=stop, log_path=log_path, progress=progress)
    _report(result, args.json, "cuv-hil demo")
    return _exit_code(result, stop)


def _report(result: dict, as_json: bool, title: str) -> None:
    if as_json:
        print_json(result)
        return
    plant, autopilot = result["plant"], result["autopilot"]
    rows = [
        ("simulated time", plant.get("sim_time_s"), "s"),
        ("wall time", plant.get("wall_time_s"), "s"),
        ("real-time factor", plant.get("real_time_factor"), "x"),
        ("ticks", plant.get("ticks"), ""),
    ]
    for side, summary in (("plant", plant), ("autopilot", autopilot)):
        link = summary.get("link", {})
        rows.append(
            (
                f"{side} link sent / received",
                f"{link.get('sent', '-')} / {link.get('received', '-')}",
                "msgs",
            )
        )
        rows.append(
            (
                f"{side} link dropped (bad / foreign / send err)",
                f"{link.get('bad', '-')} / {link.get('unexpected_source', '-')} / {link.get('send_errors', '-')}",
                "msgs",
            )
        )
    act = plant.get("actuators", {})
    rows.append(("actuator answers / stale", f"{act.get('answered', '-')} / {act.get('stale', '-')}", "msgs"))
    rows.append(("clamped channels / rejected msgs", f"{act.get('clamped_channels', '-')} / {act.get('rejected', '-')}", ""))
    rows.append(("failsafe entries / ticks", f"{act.get('failsafe_entries', '-')} / {act.get('failsafe_ticks', '-')}", ""))
    timing = plant.get("timing")
    if timing:
        rows.append(
            (
                "tick jitter p50 / p99 / max",
                f"{timing.get('jitter_p50_us', 0):.0f} / {timing.get('jitter_p99_us', 0):.0f} / {timing.get('jitter_max_us', 0):.0f}",
                "us",
            )
        )
        rows.append(("missed deadlines", timing.get("missed_deadlines"), ""))
    final = plant.get("final")
    if final:
        rows.append(
            (
                "vehicle at the end: north / east / depth",
                f"{final['north_m']:.2f} / {final['east_m']:.2f} / {final['depth_m']:.2f}",
                "m",
            )
        )
        rows.append(("vehicle at the end: heading, speed", f"{final['heading_deg']:.1f} deg, {final['speed_mps']:.2f} m/s", ""))
    rows.append(("autopilot mode at the end", autopilot.get("mode", "-"), ""))
    rows.append(("truth sha256", (plant.get("truth_sha256") or "-")[:16], ""))
    if "log" in result:
        rows.append(("flight log", result["log"].get("path"), result["log"].get("error", "")))
    for side in ("plant", "autopilot"):
        if "error" in result[side]:
            rows.append((f"{side} error", result[side]["error"], ""))
    rows.append(("result", "ok" if result["ok"] else "FAILED: " + ", ".join(result["failed"]), ""))
    print_table(title, ["", "value", "unit"], rows)
