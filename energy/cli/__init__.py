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


def add_dialect_option(parser: argparse.ArgumentParser, what: str = "",
                       machine: bool = True) -> None:
    """``--dialect``; ``machine``: the command runs the program on a machine, whose controller
    decides what ``auto`` reads a program without signs as (``energy.pipeline.machine_settings``)."""
    default = ("the machine's controller's: grbl under [controller] kind = \"grbl\", else "
               "linuxcnc" if machine else "linuxcnc")
    parser.add_argument("--dialect", "-d", choices=DIALECT_CHOICES, default="auto",
                        help=f"G-code dialect{what} (default: %(default)s, guessed from the "
                             "program's signs: O-number/M98/macro lines fanuc, $ lines or a grbl "
                             f"header grbl; a program without signs is read as {default})")


def add_interpreter_options(parser: argparse.ArgumentParser, what: str = "",
                            machine: bool = True) -> None:
    """``--dialect`` and the options of how the interpreter runs a program (every command that
    reads G-code has them; :func:`interpreter_settings` turns them into ``gcode.Settings``).
    ``machine``: as :func:`add_dialect_option`'s."""
    add_dialect_option(parser, what, machine)
    from gcode.runaway import DEFAULT_MAX_BLOCKS
    parser.add_argument("--max-blocks", metavar="N", type=int, default=DEFAULT_MAX_BLOCKS,
                        help="stop a program that runs more than N blocks (a loop or subprogram "
                             "body counts at every pass) as one that does not end "
                             "(default: %(default)s)")
    parser.add_argument("--subroutine-path", metavar="DIR", type=Path, action="append",
                        default=[],
                        help="a folder to read subprogram files from (o<name> call -> name.ngc, "
                             "M98 P1234 -> O1234.nc), after the program's own folder; repeat "
                             "for more (LinuxCNC's SUBROUTINE_PATH)")
    parser.add_argument("--tool-table", metavar="FILE", type=Path,
                        help="LinuxCNC .tbl tool table (lengths and diameters in mm) for G43 tool "
                             "length offsets, the G41/G42 cutter diameters and the stock model's "
                             "cutters (default: every tool has zero length, cutter compensation "
                             "is not applied)")
    parser.add_argument("--max-spindle-rpm", metavar="RPM", type=float, default=None,
                        help="the machine's top spindle speed, the cap of G96 constant surface "
                             "speed below the program's own G50 S / G96 D clamp (default: the machine "
                             "file's max_spindle_rpm, else 6000)")


def interpreter_settings(args) -> "Settings":
    """``gcode.Settings`` from the options of :func:`add_interpreter_options` (a bad tool table
    raises its positioned ``GCodeError``)."""
    from gcode import Settings, load_tool_table
    if args.max_blocks < 1:
        raise UsageError(f"--max-blocks {args.max_blocks}: must be at least 1")
    for folder in args.subroutine_path:
        if not folder.is_dir():
            raise UsageError(f"--subroutine-path {folder}: not a folder")
    tools = {}
    if args.tool_table is not None:
        if not args.tool_table.is_file():
            raise UsageError(f"--tool-table {args.tool_table}: no such file")
        tools = load_tool_table(args.tool_table)
    top = getattr(args, "max_spindle_rpm", None)
    if top is not None and not top > 0:
        raise UsageError(f"--max-spindle-rpm {top:g}: must be greater than 0")
    extra = {} if top is None else {"max_spindle_rpm": top}
    return Settings(max_blocks=args.max_blocks, subroutine_path=tuple(args.subroutine_path),
                    tools=tools, **extra)


def input_program(path: "str | Path") -> Path:
    """The program file a command reads, refused with a readable message when it is missing or a
    folder."""
    source = Path(path)
    if not source.exists():
        raise FileNotFoundError(2, "no such file", str(source))
    if source.is_dir():
        raise UsageError(f"{source}: is a folder, not a program")
    return source


def build_parser(command: "str | None" = None) -> argparse.ArgumentParser:
    """The whole command line, or with ``command`` only that command's sub-parser (the others'
    modules import what they run with -- numpy, the planner, the MCAP writer -- which costs
    ``offcut motion`` a third of a short run's time)."""
    parser = argparse.ArgumentParser(
        prog="offcut",
        description="Replan the off-cut G00 rapids of NC programs (one axis optimal-time, the others "
                    "optimal-energy) and audit the energy a program takes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if command is None else (command,):
        importlib.import_module(f"energy.cli.{name}").add_parser(sub)
    return parser


def _command_of(argv: "list[str]") -> "str | None":
    """The command word of ``argv`` when it is a known command and only ``--debug`` comes before
    it (else None: the whole parser, for the help and the errors that list every command)."""
    for word in argv:
        if word != "--debug":
            return word if word in COMMANDS else None
    return None


def main(argv: "list[str] | None" = None) -> int:
    parser = build_parser(_command_of(sys.argv[1:] if argv is None else argv))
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


#: Said once on a terminal's stderr when a run compiles (a fresh install, or the code changed):
#: otherwise the first audit on a PMSM machine sits silent for tens of seconds.
COMPILE_NOTICE = ("offcut: compiling the numba kernels this run needs, once per install "
                  "(seconds; ~40 s on a PMSM machine)...")


def _run(args) -> int:
    if sys.stderr is not None and sys.stderr.isatty():
        from planner.compiled import announce_compiles
        announce_compiles(COMPILE_NOTICE)
    try:
        return int(args.func(args) or 0)
    except (GCodeError, UsageError, StockError) as exc:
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
        _quiet_teardown()
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("offcut: interrupted", file=sys.stderr)
        _quiet_teardown()
        return 130
    except Exception as exc:
        # (planner is imported only here: `offcut motion` starts without it)
        from planner.errors import MachineError, UnknownMachineError
        if not isinstance(exc, MachineError) or args.debug:
            raise
        # (an error in a machine file starts with its file, as a program's with its line)
        print(f"offcut: {exc}" if isinstance(exc, UnknownMachineError) else str(exc),
              file=sys.stderr)
        return 2


def _quiet_teardown() -> None:
    """After an interrupt, let objects that it left half-built (numba's compiler, llvmlite, caught
    mid-compilation) fail in their finalizers at exit without printing "Exception ignored ...
    Traceback": the run was stopped on purpose and its clean-up has already run."""
    sys.unraisablehook = lambda unraisable: None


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
