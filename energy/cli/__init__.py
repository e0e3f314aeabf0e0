"""The ``offcut`` command line: a thin shell over the gcode, planner and energy packages.

Each command lives in its own module of this package with two functions: ``add_parser(subparsers)``
(registers its argparse sub-parser and sets ``func``) and the function it sets. A user's mistake
(bad G-code, a bad machine file, a missing file) prints a readable message on stderr and exits 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from pathlib import Path

from gcode.errors import GCodeError
from planner.errors import MachineError
from energy.stock.errors import StockError

#: The command modules, in the order ``offcut --help`` lists them.
COMMANDS = ("audit", "optimize", "diff", "motion", "machines")


class UsageError(Exception):
    """A command-line mistake found after argparse (a refused output path, conflicting options)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (schedulers, CI, ``timeout``), raised where the program is, so every output's
    clean-up runs as for Ctrl-C: temporaries removed, nothing half-written left."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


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
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:              # not the main thread (an embedding program): its own handling
        return _run(args)
    try:
        return _run(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args) -> int:
    try:
        return int(args.func(args) or 0)
    except (GCodeError, MachineError, UsageError, StockError) as exc:
        if args.debug:
            raise
        print(f"offcut: {exc}" if isinstance(exc, (UsageError, StockError)) else str(exc),
              file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (``offcut motion FILE | head``): end quietly, as a pipe should
        _silence_stdout()
        return 141
    except OSError as exc:
        if args.debug:
            raise
        print(f"offcut: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("offcut: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("offcut: interrupted", file=sys.stderr)
        return 130


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail again."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
