"""`cuv-hil esc`: the six ESC nodes alone on a CAN bus; `cuv-hil can dump`: DroneCAN traffic decoded.

Both run in real time and are meant for real counterparts: an autopilot's CAN output,
a bus with real ESCs, or another cuv-hil process on the same bus.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

from cuv_hil.clock import MonotonicClock
from cuv_hil.errors import UserError
from cuv_hil.cli._output import print_json, print_table
from cuv_hil.paths import DEFAULT_ESC as DEFAULT_ESC_CONFIG
from cuv_hil.paths import DEFAULT_VEHICLE


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("esc", help="run the six emulated ESC nodes alone on a CAN bus (real time)",
                       description="Run the six ESC nodes on a CAN bus in real time, with a live table of duty, "
                                   "thrust, rpm and errors; for testing a real autopilot's DroneCAN output.")
    _bus_arguments(p)
    p.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE, help="vehicle config holding the thruster fit")
    p.add_argument("--backend", choices=("python", "firmware"), help="ESC node implementation (default: from config)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--period-ms", type=float, default=1.0, help="poll period of the nodes (default 1 ms)")
    p.add_argument("--json", action="store_true", help="no live table; print a JSON summary at the end")
    p.set_defaults(handler=_run_esc)

    can_parser = sub.add_parser("can", help="CAN bus tools")
    inner = can_parser.add_subparsers(dest="can_command", metavar="WHAT")
    d = inner.add_parser("dump", help="decode DroneCAN traffic on a bus, one line per transfer",
                         description="Like candump with meaning: one line per DroneCAN transfer (time, source, type, "
                                     "decoded fields).")
    _bus_arguments(d)
    d.add_argument("--count", type=int, metavar="N", help="stop after N transfers")
    d.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    d.add_argument("--json", action="store_true", help="one JSON object per line")
    d.set_defaults(handler=_run_dump)
    can_parser.set_defaults(handler=lambda args: (can_parser.print_help(), 2)[1])


def _bus_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=DEFAULT_ESC_CONFIG, help="ESC config (default configs/esc/default.yaml)")
    p.add_argument("--interface", help="python-can interface (virtual, socketcan, udp_multicast, ...)")
    p.add_argument("--channel", help="python-can channel (vcan0, can0, a multicast group, ...)")


def _params(args: argparse.Namespace):
    from cuv_hil.config import load, with_overrides  # here: building the parser loads no config model
    from cuv_hil.esc.params import EscParams

    params = load(args.config, EscParams)
    overrides = {f"bus.{key}": getattr(args, key) for key in ("interface", "channel") if getattr(args, key)}
    if getattr(args, "backend", None):
        overrides["backend"] = args.backend
    return with_overrides(params, overrides, source="command line") if overrides else params


def _positive(value: float | None, name: str) -> None:
    if value is not None and not value > 0:
        raise UserError(f"--{name} {value}: must be > 0")


# --------------------------------------------------------------------------- cuv-hil esc


def _run_esc(args: argparse.Namespace) -> int:
    from cuv_hil.config import load
    from cuv_hil.esc.bus import open_bus
    from cuv_hil.esc.emulator import EscBank
    from cuv_hil.plant.params import VehicleParams
    from cuv_hil.plant.thrusters import duty_to_thrust_n

    _positive(args.duration, "duration")
    _positive(args.period_ms, "period-ms")
    params = _params(args)
    fit = load(args.vehicle, VehicleParams).thrusters.fit
    clock = MonotonicClock()
    bus = open_bus(params.bus)
    try:
        bank = EscBank(params.bank, bus, functools.partial(duty_to_thrust_n, fit=fit), params.backend,
                       start_ns=clock.now_ns())
        live = None if args.json or not sys.stdout.isatty() else _live()
        try:
            _esc_loop(bank, clock, args, live)
        finally:
            if live is not None:
                live.update(_table(bank, clock.now_ns() / 1e9))
                live.stop()
    finally:
        bus.shutdown()
    summary = _esc_summary(bank, params.bus)
    if args.json:
        print_json(summary)
    elif live is None:  # the live table already shows the final state
        print_table(f"cuv-hil esc on {params.bus.interface}:{params.bus.channel}", _COLUMNS, _rows(bank))
    return 0


_COLUMNS = ("ESC", "node", "duty %", "thrust N", "rpm", "current A", "commands", "timeouts", "errors")


def _rows(bank) -> list[tuple]:
    from cuv_hil.esc.dronecan import ERROR_COUNTERS

    rows = []
    for index, node in enumerate(bank.nodes):
        counters = node.counters
        errors = sum(counters[k] for k in ERROR_COUNTERS) + counters["unexpected_source"] + counters["out_of_range"]
        rows.append((index, bank.params.node_ids[index], round(bank.duty_pct[index], 1), round(bank.thrust_n[index], 2),
                     bank.rpm[index], round(bank.current_a[index], 2), counters["commands"], counters["timeouts"], errors))
    return rows


def _live():
    from rich.live import Live

    live = Live(refresh_per_second=4, transient=False)
    live.start()
    return live


def _table(bank, elapsed_s: float):
    from rich.table import Table

    table = Table(title=f"cuv-hil esc  t = {elapsed_s:7.1f} s")
    for column in _COLUMNS:
        table.add_column(column, justify="right")
    for row in _rows(bank):
        table.add_row(*(str(v) for v in row))
    return table


def _esc_loop(bank, clock: MonotonicClock, args: argparse.Namespace, live) -> None:
    period_ns = int(args.period_ms * 1e6)
    t0 = clock.now_ns()
    end = None if args.duration is None else t0 + int(args.duration * 1e9)
    next_ns, next_draw = t0, t0
    try:
        while end is None or next_ns < end:
            now = clock.now_ns()
            bank.poll(now)
            if live is not None and now >= next_draw:
                live.update(_table(bank, (now - t0) / 1e9))
                next_draw = now + 250_000_000
            next_ns += period_ns
            wait_ns = next_ns - clock.now_ns()
            if wait_ns > 0:
                time.sleep(wait_ns / 1e9)
            else:
                next_ns = clock.now_ns()  # late (a loaded machine): skip ahead, never burst
    except KeyboardInterrupt:
        pass


def _esc_summary(bank, bus) -> dict:
    return {
        "interface": bus.interface,
        "channel": bus.channel,
        "backend": bank.backend,
        "duty_pct": list(bank.duty_pct),
        "thrust_n": list(bank.thrust_n),
        "rpm": list(bank.rpm),
        "bank": dict(bank.counters),
        "nodes": [dict(node.counters, esc_index=i, node_id=bank.params.node_ids[i]) for i, node in enumerate(bank.nodes)],
    }


# --------------------------------------------------------------------------- cuv-hil can dump


def _run_dump(args: argparse.Namespace) -> int:
    import can

    from cuv_hil.esc.bus import can_id_of, open_bus
    from cuv_hil.esc.dronecan import Receiver
    from cuv_hil.esc.messages import DATA_TYPES, DECODERS

    _positive(args.duration, "duration")
    if args.count is not None and args.count < 1:
        raise UserError(f"--count {args.count}: must be >= 1")
    params = _params(args)
    clock = MonotonicClock()
    receiver = Receiver(DATA_TYPES.values(), own_node_id=None)
    end = None if args.duration is None else clock.now_ns() + int(args.duration * 1e9)
    bus = open_bus(params.bus)
    seen = 0
    undecodable = 0
    try:
        while (end is None or clock.now_ns() < end) and (args.count is None or seen < args.count):
            try:
                message = bus.recv(timeout=0.05)
            except can.CanError:  # e.g. a datagram udp_multicast cannot unpack
                undecodable += 1
                continue
            if message is None:
                continue
            now_ns = clock.now_ns()
            transfer = receiver.accept(now_ns // 1000, can_id_of(message), bytes(message.data))
            if transfer is None:
                continue
            seen += 1
            fields = DECODERS[transfer.data_type_id](transfer.payload)._asdict()
            _print_transfer(now_ns / 1e9, transfer, DATA_TYPES[transfer.data_type_id].full_name, fields, args.json)
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    errors = {k: v for k, v in receiver.counters.items() if v and k != "transfers"}
    if undecodable:
        errors["bus_errors"] = undecodable
    if errors and not args.json:
        print(f"# dropped: {', '.join(f'{k} {v}' for k, v in errors.items())}", file=sys.stderr)
    return 0


def _print_transfer(t_s: float, transfer, type_name: str, fields: dict, as_json: bool) -> None:
    if as_json:
        line = {"t_s": round(t_s, 6), "source_node_id": transfer.source_node_id, "type": type_name,
                "data_type_id": transfer.data_type_id, "transfer_id": transfer.transfer_id, "fields": fields}
        print(json.dumps(line, default=str), flush=True)
        return
    text = " ".join(f"{k}={_short(v)}" for k, v in fields.items())
    print(f"{t_s:12.6f}  node {transfer.source_node_id:3d}  {type_name:32s} tid {transfer.transfer_id:2d}  {text}",
          flush=True)


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, tuple):
        return "[" + ",".join(str(v) for v in value) + "]"
    return str(value)
