"""``offcut diff A B``: compare two programs' motion, cycle time and energy (exit 0 same motion,
1 different motion, 2 error)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from energy.cli import UsageError, add_interpreter_options, interpreter_settings
from energy.cli.replan_flags import replan_options


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "diff", help="compare two programs: motion, cycle time, energy by category and tool",
        description="Compare two NC programs (before/after a CAM change, or the input and output "
                    "of `offcut optimize`). Moves are aligned by tool and operation (tool changes "
                    "and comment-only lines start operations), so inserted lines do not make "
                    "everything after them differ. Times and energies are each program as the "
                    "machine runs it today (the audit's 'original' version). Exit status: 0 when "
                    "the motion is identical, 1 when it differs, 2 on error.")
    p.add_argument("a", metavar="A", help="first program")
    p.add_argument("b", metavar="B", help="second program")
    p.add_argument("--machine", "-m", metavar="M", default=None,
                   help="machine preset name or TOML file for the time/energy comparison "
                        "(default: thesis-dc)")
    add_interpreter_options(p, ' of both programs')
    p.add_argument("--json", action="store_true", help="print one JSON object (J, s, mm)")
    p.add_argument("--no-energy", action="store_true",
                   help="compare the motion only (no simulation; fast)")
    p.add_argument("--max-moves", metavar="N", type=int, default=None,
                   help="moves listed per difference in the text output (default: 5; every one "
                        "with --all)")
    p.add_argument("--all", action="store_true",
                   help="list every difference in the text output (default: a count per kind "
                        "of change and the first 3)")
    g = p      # the replanning opt-ins of `offcut audit`, accepted for symmetry
    g.add_argument("--allow-retract", action="store_true", help=argparse.SUPPRESS)
    g.add_argument("--allow-approach", action="store_true", help=argparse.SUPPRESS)
    g.add_argument("--fast-feed", metavar="MM_PER_MIN", type=float, default=None,
                   help=argparse.SUPPRESS)
    g.add_argument("--clearance", metavar="MM", type=float, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from energy.diff import FIRST_PLACES, diff_programs, format_text, to_json

    for name in (args.a, args.b):
        path = Path(name)
        if not path.exists():
            raise FileNotFoundError(2, "no such file", name)
        if path.is_dir():
            raise UsageError(f"{name}: is a folder, not a program")
    machine = None
    if not args.no_energy:
        from planner import DEFAULT_MACHINE, load_machine
        machine = load_machine(args.machine or DEFAULT_MACHINE)
    result = diff_programs(args.a, args.b, machine=machine, dialect=args.dialect,
                           settings=interpreter_settings(args),
                           energy=not args.no_energy, replan_options=replan_options(args))
    if args.json:
        sys.stdout.write(json.dumps(to_json(result), allow_nan=False) + "\n")
    else:
        max_moves = args.max_moves if args.max_moves is not None else (
            sys.maxsize if args.all else 5)
        sys.stdout.write(format_text(result, max_moves=max(max_moves, 0),
                                     places=None if args.all else FIRST_PLACES))
    return 0 if result.identical else 1
