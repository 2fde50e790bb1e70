"""cuv-hil replay FILE: re-run the autopilot on a logged flight's HIL input and compare."""

from __future__ import annotations

import argparse
import atexit
import gc
import sys
from pathlib import Path

from cuv_hil.cli._output import print_json, print_table
from cuv_hil.cli._progress import progress_bar
from cuv_hil.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "replay",
        help="feed a logged flight's HIL input to a fresh autopilot and compare its outputs and estimates",
        description="Same code and parameters give identical outputs; --param/--config changes give a new log "
        "and a comparison (estimate error vs truth, control outputs, effort).",
    )
    p.add_argument("file", help="flight log (.mcap) of a run")
    p.add_argument("--speed", type=float, help="pace at X times the logged time (default: as fast as possible)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a run-config field, e.g. autopilot.navigation.ekf.channels.heading.sigma=0.05")
    p.add_argument("--config", help="replay with this run config instead of the logged one")
    p.add_argument("--out", help="write the replayed autopilot's log here (default with changes: FILE.replay.mcap)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=_replay)


def parse_params(items: list[str]) -> dict:
    import yaml  # here: a replay without --param starts sooner

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UserError(f"--param {item!r}: expected NAME=VALUE, e.g. --param autopilot.estimator=raw")
        try:
            out[name] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UserError(f"--param {item!r}: VALUE is not valid YAML") from None
    return out


def _replay(args: argparse.Namespace) -> int:
    from cuv_hil.mission.replay import replay

    if args.speed is not None and not args.speed > 0:
        raise UserError(f"--speed {args.speed}: must be > 0")
    overrides = parse_params(args.param)
    config = None
    if args.config:  # cuv_hil.system is imported here only for --config: replay imports it while its reader indexes the log
        from cuv_hil.system import load_run_config

        config = load_run_config(args.config)
    out = args.out
    if out is None and (overrides or config is not None):
        out = str(Path(args.file).with_suffix(".replay.mcap"))
    with progress_bar(not args.json) as progress:
        result = replay(args.file, config=config, overrides=overrides, speed=args.speed, out=out,
                        argv=tuple(sys.argv), progress=progress)
    if args.json:
        print_json(result)
    else:
        _print(result)
    # the replay's ~10^6 objects (datagrams, answers, tracks) are done with and its files closed:
    # frozen at exit, the interpreter's last collection skips them (~0.15 s of a 10-minute replay);
    # at exit only, so a caller in the same process (a test) keeps its collector as it was
    atexit.register(gc.freeze)
    return 0


def _print(r: dict) -> None:
    verdict = "IDENTICAL outputs and estimates" if r["identical"] else "DIFFERENT"
    print(f"replay of {r['log']}: {r['datagrams']} datagrams, {r['sim_time_s']:.1f} s simulated in "
          f"{r['wall_time_s']:.2f} s ({r['speed_x']:.1f}x): {verdict}")
    o, e, f = r["outputs"], r["estimate"], r["effort_n2s"]
    rows = [
        ("outputs", "identical" if o["identical"] else f"differ from answer {o['first_difference']}",
         f"{o['logged']} logged / {o['replayed']} replayed", f"max |Δthrust| {o['max_thrust_difference_n']:.3f} N"),
    ]
    for name in ("logged", "replayed"):
        s = e[name]
        if s.get("samples"):
            rows.append((f"estimate ({name})", f"pos RMS {s['position_rms_m']:.3f} m", f"max {s['position_max_m']:.3f} m",
                         f"heading RMS {s['heading_rms_deg']:.2f} deg"))
    rows.append(("effort ∫Σthrust² dt", f"logged {f['logged']:.1f} N²s", f"replayed {f['replayed']:.1f} N²s", ""))
    print_table("replay vs log", ("", "", "", ""), rows)
    if r["out"]:
        print(f"new log: {r['out']}")
    if r["damaged"]:
        print(f"warning: {r['damaged']}")
    if r.get("defaults_filled"):
        print(f"note: the log predates {', '.join(r['defaults_filled'])}: today's defaults used")
