"""The command line: `cuv-hil SUBCOMMAND ...`.

Only this package prints. Each module in it holds one group of subcommands and
exposes ``register(subparsers)``; modules are found automatically, so adding a
command never means editing this file. A handler returns the process exit code.
User mistakes (:class:`cuv_hil.errors.UserError`) become one line on stderr and
exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from cuv_hil import __version__
from cuv_hil.errors import UserError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse prints usage + exits 2; keep it one line
        raise UserError(f"{message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="cuv-hil",
        description="MAVLink hardware-in-the-loop bridge for the Canterbury hover-capable underwater vehicle.",
    )
    parser.add_argument("--version", action="version", version=f"cuv-hil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        handler = getattr(args, "handler", None)
        if handler is None:
            parser.print_help()
            return 2
        return int(handler(args) or 0)
    except UserError as exc:
        print(f"cuv-hil: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cuv-hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
