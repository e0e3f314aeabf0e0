"""The ``offcut`` command line: a thin shell over the gcode, planner and energy packages.

Each command lives in its own module of this package with two functions: ``add_parser(subparsers)``
(registers its argparse sub-parser and sets ``func``) and the function it sets. A user's mistake
(bad G-code, a bad machine file, a missing file) prints a readable message on stderr and exits 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from gcode.errors import GCodeError
from planner.errors import MachineError
from energy.stock.errors import StockError

#: The command modules, in the order ``offcut --help`` lists them.
COMMANDS = ("audit", "optimize", "diff", "motion", "machines")


class UsageError(Exception):
    """A command-line mistake found after argparse (a refused output path, conflicting options)."""


#: ``--dialect`` choices of every command: ``auto`` (guessed from the program) and the names
#: the interpreter knows (``haas`` = ``fanuc``).
DIALECT_CHOICES = ("auto", "linuxcnc", "fanuc", "haas", "grbl")


def add_dialect_option(parser: argparse.ArgumentParser, what: str = "") -> None:
    parser.add_argument("--dialect", "-d", choices=DIALECT_CHOICES, default="auto",
                        help=f"G-code dialect{what} (default: %(default)s, guessed from the program)")


def input_program(path: "str | Path") -> Path:
    """The program file a command reads, refused with a readable message when it is missing or a
    folder."""
    source = Path(path)
    if not source.exists():
        raise FileNotFoundError(2, "no such file", str(source))
    if source.is_dir():
        raise UsageError(f"{source}: is a folder, not a program")
    return source


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="offcut",
        description="Replan the off-cut G00 rapids of NC programs (one axis optimal-time, the others "
                    "optimal-energy) and audit the energy a program takes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"energy.cli.{name}")
        except ModuleNotFoundError as exc:  # a command not built yet
            if exc.name != f"energy.cli.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def main(argv: "list[str] | None" = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (GCodeError, MachineError, UsageError, StockError) as exc:
        if args.debug:
            raise
        print(f"offcut: {exc}" if isinstance(exc, (UsageError, StockError)) else str(exc),
              file=sys.stderr)
        return 2
    except OSError as exc:
        if args.debug:
            raise
        print(f"offcut: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("offcut: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
