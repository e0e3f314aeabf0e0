"""``offcut optimize FILE -o OUT``: write the program back with its rapids annotated or rewritten.

``--mode annotate`` (default) keeps every input line byte for byte and adds a comment to each rapid
(class, OT/OE roles, time before -> after and the total energy saved with the axes' energy beside
it, or why it was not replanned) plus a summary
header; the output means exactly what the input means. ``--mode rewrite`` replaces each replanned
rapid that can safely be replaced by G01 moves following the OT/OE path and timing (see
:mod:`energy.optimize`). The output is written to a temporary file and renamed; ``-o`` equal to the
input is refused unless ``--in-place``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from energy.cli import UsageError, add_interpreter_options, input_program, interpreter_settings
from energy.cli.audit import (add_log_rate_option, add_replan_options, check_output_path,
                              log_rate_of, open_logger, replan_options)
from energy.cli.stock_options import add_stock_options, stock_options


def add_parser(subparsers) -> argparse.ArgumentParser:
    from energy.optimize import DEFAULT_TOLERANCE_MM
    p = subparsers.add_parser(
        "optimize", help="write the program with its rapids annotated (or rewritten as G01)",
        description="Audit FILE and write it back: --mode annotate (default) keeps every line byte "
                    "for byte and comments each rapid (class, OT/OE roles, time before -> after "
                    "and the total energy saved, axes + stand-by + spindle, with the axes' energy "
                    "beside it; or why it was not replanned) under a summary header, so the "
                    "output moves exactly like the input; --mode rewrite replaces each replanned "
                    "rapid that can safely be replaced by G01 moves that follow the OT/OE path and "
                    "timing (worth it only on a controller that blends G01 corners, e.g. LinuxCNC "
                    "G64; with exact stop every corner stops the axes). Written to a temporary "
                    "file and renamed; -o equal to FILE is refused unless --in-place.")
    p.add_argument("file", metavar="FILE", help="NC program (G-code)")
    p.add_argument("-o", "--output", metavar="OUT", type=Path, default=None,
                   help="output program (required unless --in-place)")
    p.add_argument("--mode", choices=("annotate", "rewrite"), default="annotate",
                   help="annotate: comments only, same motion; rewrite: replanned rapids become "
                        "G01 moves with per-move feeds (default: %(default)s)")
    p.add_argument("--tolerance", metavar="MM", type=float, default=DEFAULT_TOLERANCE_MM,
                   help="rewrite: largest distance in mm of the written G01 path from the planned "
                        "OT/OE path (default: %(default)g mm)")
    p.add_argument("--in-place", action="store_true",
                   help="overwrite FILE itself (atomically; without -o, or with -o FILE)")
    p.add_argument("--machine", "-m", metavar="M", default=None,
                   help="machine preset name or TOML file (default: thesis-dc; "
                        "`offcut machines` lists the presets)")
    add_interpreter_options(p)
    p.add_argument("--log", metavar="OUT.mcap", type=Path,
                   help="also write an MCAP log of the simulated drives (for Foxglove)")
    add_log_rate_option(p)
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing on success")
    add_replan_options(p, "replanning opt-ins (as for `offcut audit`)")
    add_stock_options(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from energy.optimize import MIN_TOLERANCE_MM, optimize, same_file
    from energy.terminal import ProgressBar
    from planner import DEFAULT_MACHINE, load_machine

    source = input_program(args.file)
    output = args.output
    if output is None:
        if not args.in_place:
            raise UsageError("optimize needs -o OUT (or --in-place to overwrite FILE)")
        output = source
    if same_file(source, output) and not args.in_place:
        raise UsageError(f"-o {output}: is the input program; add --in-place to overwrite it")
    if not same_file(source, output):
        check_output_path(output, "-o", source)
    rate = log_rate_of(args)
    if args.log is not None:
        check_output_path(args.log, "--log", source)
        if same_file(args.log, output):
            raise UsageError("--log and -o must name different files")
    if not args.tolerance > MIN_TOLERANCE_MM:
        raise UsageError(f"--tolerance {args.tolerance:g}: must be more than "
                         f"{MIN_TOLERANCE_MM:.4f} mm (the rounding of written coordinates)")

    machine = load_machine(args.machine or DEFAULT_MACHINE)
    options = replan_options(args)
    stock = stock_options(args)
    logger = open_logger(args.log, rate, source)
    bar = ProgressBar(sys.stderr, label=f"optimize {source.name}", unit="segment")
    try:
        result = optimize(source, output, machine, mode=args.mode, tolerance_mm=args.tolerance,
                          dialect=args.dialect, replan_options=options, in_place=args.in_place,
                          settings=interpreter_settings(args),
                          on_segment=logger.on_segment if logger is not None else None,
                          progress=bar, stock=stock)
    except BaseException:
        bar.close()
        if logger is not None:
            logger.abort()                 # no half-written log
        raise
    bar.close()
    if logger is not None:
        logger.close(result.audit.summary)
    if not args.quiet:
        s = result.audit.summary
        rapids = s.get("rapids", len(result.rapids))
        replanned = s.get("replanned_rapids", sum(r.replanned for r in result.rapids))
        line = (f"offcut optimize: wrote {output} ({args.mode}): {rapids} rapids, "
                f"{replanned} replanned")
        if args.mode == "rewrite":
            line += f", {len(result.rewritten)} rewritten as G01"
            if result.not_rewritten:
                line += f", {len(result.not_rewritten)} not rewritten (reasons in the comments)"
        sys.stdout.write(line + "\n")
        saved = s.get("savings_pct")
        if result.written_summary is not None:
            from energy.optimize import rewrite_verdict
            for text in rewrite_verdict(s, result.written_summary):
                sys.stdout.write(f"  {text}\n")
        elif saved is not None:
            t = s.get("cycle_time_s", {})
            sys.stdout.write(f"  cycle time {t.get('original', 0):.2f} s -> "
                             f"{t.get('replanned', 0):.2f} s, energy saving {saved:.2f} %\n")
        from energy.terminal import as_rapids_lines
        for fast in as_rapids_lines(s):
            sys.stdout.write(f"  {fast}\n")
        if args.log is not None:
            sys.stdout.write(f"  wrote MCAP log: {args.log}\n")
    return 0
