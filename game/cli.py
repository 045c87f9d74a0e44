"""`shatter` command line: one sub-command per module in game/commands/.

Every user-facing failure becomes one line ``error: ...`` on stderr and exit
status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from fracture.errors import FractureError

from .errors import UsageError

#: Sub-commands in --help order; each module defines ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
COMMANDS = ("fracture", "bench", "run", "play", "demo")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: one line, status 2
        self.exit(2, f"error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="shatter", description="Real-time procedural destruction: fracture meshes, run scenarios, benchmark, play.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        mod = importlib.import_module(f"game.commands.{name}")
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except (UsageError, FractureError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
