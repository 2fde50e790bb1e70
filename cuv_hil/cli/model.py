"""`cuv-hil model stability|step|compare`: the paper's analysis numbers and open-loop runs of the plant."""

from __future__ import annotations

import argparse
import math

from cuv_hil.cli._output import print_json, print_table
from cuv_hil.errors import UserError
from cuv_hil.paths import DEFAULT_VEHICLE

MAX_DURATION_S = 3600.0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("model", help="the vehicle model: stability numbers, step response, model comparison")
    inner = parser.add_subparsers(dest="model_command", metavar="WHAT")
    parser.set_defaults(handler=lambda args: _need_subcommand(parser))

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", default=str(DEFAULT_VEHICLE), help="vehicle YAML (default: the shipped canterbury.yaml)")
        p.add_argument("--json", action="store_true", help="print one JSON object")

    p = inner.add_parser("stability", help="eq. (31)-(34) from the config: F, Lyapunov P, V̇ and A coefficients")
    common(p)
    p.set_defaults(handler=_stability)

    p = inner.add_parser("step", help="both horizontal thrusters at one duty from rest: terminal speed, 99 %% time")
    common(p)
    p.add_argument("--duty", type=float, default=100.0, help="duty cycle [%%], -100..100 (default 100)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    p.add_argument("--model", choices=("decoupled", "sixdof"), default="decoupled")
    p.set_defaults(handler=_step)

    p = inner.add_parser("thrusters", help="the thruster layout: positions, directions, the DOF each drives (eq. 21)")
    common(p)
    p.set_defaults(handler=_thrusters)

    p = inner.add_parser("compare", help="decoupled vs 6-DOF on a turning manoeuvre: how far the tracks part")
    common(p)
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    p.set_defaults(handler=_compare)


def _need_subcommand(parser: argparse.ArgumentParser) -> int:
    raise UserError("model: choose one of stability, step, thrusters, compare (see 'cuv-hil model --help')")


def _params(args: argparse.Namespace):
    from cuv_hil.plant.params import load_vehicle  # here: building the parser loads no config model

    return load_vehicle(args.config)


def _duration(value: float) -> float:
    if not math.isfinite(value) or value <= 0 or value > MAX_DURATION_S:
        raise UserError(f"--duration {value:g}: must be > 0 and <= {MAX_DURATION_S:g} s")
    return value


def _stability(args: argparse.Namespace) -> int:
    from cuv_hil.analysis.stability import report

    out = report(_params(args))
    if args.json:
        print_json(out)
        return 0
    f, p = out["eq31_F"], out["lyapunov_P"]
    c33, c34 = out["eq33_coefficients"], out["eq34_abs_state_coefficients"]
    print_table(
        f"cuv-hil model stability ({out['vehicle']})",
        ["quantity", "surge (u)", "yaw (r)", "paper"],
        [
            ("eq. 31 F diagonal", f[0][0], f[1][1], "-0.399, -0.410"),
            ("Lyapunov P diagonal (Q = I)", p[0][0], p[1][1], "1.253, 1.219"),
            ("eq. 33 coefficient", c33[0], c33[1], "2.892, 4.652 (rounded)"),
            ("eq. 34 |x*| coefficient", c34[0], c34[1], "2.308, 3.816"),
            ("Lyapunov residual", out["lyapunov_residual"], "", ""),
        ],
    )
    return 0


def _step(args: argparse.Namespace) -> int:
    from cuv_hil.analysis.open_loop import step_response

    if not math.isfinite(args.duty) or abs(args.duty) > 100.0:
        raise UserError(f"--duty {args.duty:g}: must be between -100 and 100 %")
    duration = _duration(args.duration)
    out = step_response(_params(args), args.duty, duration, args.model)
    if args.json:
        print_json(out)
        return 0

    def s(value: float | None) -> str:
        return "not reached" if value is None else f"{value:.3f} s"

    print_table(
        f"cuv-hil model step: {args.duty:g} % on HL and HR, {args.model} ({out['vehicle']})",
        ["quantity", "value", "note"],
        [
            ("thrust per thruster", f"{out['thrust_per_thruster_n']:.3f} N", "§2.8 fit"),
            ("terminal surge speed", f"{out['terminal_speed_mps']:.4f} m/s", "from Table 2; paper ≈ 0.5 m/s"),
            ("speed at the end", f"{out['final_speed_mps']:.4f} m/s", f"after {duration:g} s"),
            ("time to 99 %", s(out["t99_s"]), f"thrust lag {out['thrust_time_constant_s']:g} s"),
            ("time to 99 %, no lag", s(out["t99_no_lag_s"]), "paper: 'about four seconds'"),
            ("  closed form", s(out["t99_no_lag_closed_form_s"]), "eq. 22 integrated"),
        ],
    )
    return 0


def _compare(args: argparse.Namespace) -> int:
    from cuv_hil.analysis.open_loop import compare_models

    out = compare_models(_params(args), _duration(args.duration))
    if args.json:
        print_json(out)
        return 0
    print(f"manoeuvre: {out['manoeuvre']}")
    print_table(
        f"cuv-hil model compare: decoupled vs 6-DOF ({out['vehicle']})",
        ["t [s]", "xy gap [m]", "z gap [m]", "ψ gap [rad]", "speed gap [m/s]", "6-DOF |φ| [rad]", "6-DOF |θ| [rad]"],
        [
            (r["t_s"], r["horizontal_m"], r["depth_m"], r["heading_rad"], r["speed_mps"], r["roll_rad"], r["pitch_rad"])
            for r in out["gap_over_time"]
        ],
    )
    return 0


def _thrusters(args: argparse.Namespace) -> int:
    from cuv_hil.plant.thrusters import DOF_NAMES, configuration_matrix, dofs_driven, max_thrust_n

    params = _params(args)
    t = params.thrusters
    b = configuration_matrix(t.layout)
    driven = dofs_driven(t.layout)
    thrusters = [
        {
            "name": m.name,
            "position_m": list(m.position_m),
            "direction": list(m.direction),
            "drives": list(driven[m.name]),
            "column": {dof: b[i][j] for i, dof in enumerate(DOF_NAMES)},
        }
        for j, m in enumerate(t.layout)
    ]
    out = {
        "vehicle": params.name,
        "max_thrust_n": max_thrust_n(t.fit),
        "time_constant_s": t.time_constant_s,
        "fit": t.fit.model_dump(),
        "thrusters": thrusters,
    }
    if args.json:
        print_json(out)
        return 0
    print_table(
        f"cuv-hil model thrusters ({params.name}): max {out['max_thrust_n']:.2f} N each, lag {t.time_constant_s:g} s",
        ["thruster", "position [m]", "direction", "drives", "surge", "heave", "roll", "pitch", "yaw"],
        [
            (th["name"], str(tuple(th["position_m"])), str(tuple(th["direction"])), ", ".join(th["drives"]),
             *(th["column"][d] for d in ("surge", "heave", "roll", "pitch", "yaw")))
            for th in thrusters
        ],
    )
    return 0
