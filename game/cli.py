"""`shatter` command line: one sub-command per module in game/commands/.

Every user-facing failure becomes one line ``error: ...`` on stderr and exit
status 2, never a traceback: bad arguments (argparse), :class:`UsageError`
(bad files, scenarios, options), :class:`fracture.FractureError` (a mesh or
parameter the fracture library refuses), ``OSError`` (cannot read or write a
file) and ``MemoryError``. Anything else is a bug: one line
``error: internal error: ...`` and exit status 1 (``SHATTER_DEBUG=1`` prints
the traceback too). Python warnings are printed as one line ``warning: ...``.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from fracture import FractureError

from .errors import UsageError

#: Sub-commands in --help order; each module defines ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
COMMANDS = ("fracture", "bake", "bench", "run", "play", "demo")
#: Exit status of a user-facing error (bad input).
EXIT_USAGE = 2
#: Exit status of an unexpected internal error.
EXIT_INTERNAL = 1


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: one line, status 2
        self.exit(EXIT_USAGE, f"error: {one_line(message)}\n")


def one_line(text) -> str:
    """``text`` with every run of whitespace (newlines included) collapsed to one space."""
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    try:
        print(f"warning: {one_line(message)}", file=file or sys.stderr)
    except (OSError, ValueError):  # stderr closed
        pass


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="shatter", description="Real-time procedural destruction: fracture meshes, run scenarios, benchmark, play.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        mod = importlib.import_module(f"game.commands.{name}")
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _quiet_import(name: str) -> None:
    """Import ``name`` with file descriptor 2 silenced: pybullet's C code prints a
    "pybullet build time" banner on stderr at import, which would break the
    one-line ``error: ...`` contract. Import errors surface later, loudly."""
    if name in sys.modules:
        return
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # stderr replaced (tests capture it): nothing to silence
        fd = None
    if fd is None:
        try:
            importlib.import_module(name)
        except ImportError:
            pass
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            try:
                importlib.import_module(name)
            except ImportError:
                pass
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _error(msg: str, status: int) -> int:
    print(f"error: {one_line(msg)}", file=sys.stderr)
    return status


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_USAGE
    if args.command not in ("fracture", "bake"):  # every other command runs the engine
        _quiet_import("pybullet")
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            return int(args._run(args) or 0)
        except (UsageError, FractureError) as exc:
            return _error(str(exc), EXIT_USAGE)
        except OSError as exc:
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            return _error(f"{where}{exc.strerror or exc}", EXIT_USAGE)
        except MemoryError:
            return _error("out of memory (try fewer seeds or a smaller mesh)", EXIT_USAGE)
        except KeyboardInterrupt:
            return _error("interrupted", 130)
        except Exception as exc:  # a bug: still no traceback unless asked for
            if os.environ.get("SHATTER_DEBUG"):
                import traceback

                traceback.print_exc()
            return _error(f"internal error: {type(exc).__name__}: {exc} (set SHATTER_DEBUG=1 for the traceback)",
                          EXIT_INTERNAL)


if __name__ == "__main__":
    raise SystemExit(main())
