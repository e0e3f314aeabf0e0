"""``offcut audit FILE``: run the whole pipeline on one program and report its time and energy.
Several programs, folders or machines audit a library (``energy.cli.audit_fleet``).

Parses, classifies and replans the rapids, simulates the drives for the original and the replanned
program (:func:`energy.pipeline.audit`), prints a summary table (or ``--json``), and optionally
writes the per-segment table (``--csv``), the HTML report (``--report``) and the MCAP log
(``--log``). Every output file is written to a temporary name in its folder and renamed, so a failed
run never leaves a half-written file; output paths are checked before the (possibly long) run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from energy.cli import UsageError, add_interpreter_options, input_program, interpreter_settings
from energy.cli.replan_flags import add_replan_options, replan_options  # noqa: F401 (shared)
from energy.cli.stock_options import add_stock_options, stock_options

#: replanned rapids the HTML report plots when --top is not given
DEFAULT_TOP = 10


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "audit", help="simulate a program before/after replanning and report time and energy",
        description="Run the whole pipeline on FILE (parse, classify the rapids, replan the eligible "
                    "ones, simulate the axis drives for the original and the replanned program) "
                    "and print the cycle time, the energy by kind and the savings.")
    p.add_argument("files", metavar="FILE_OR_DIR", nargs="+",
                   help="NC program (G-code); several programs or folders audit a library "
                        "(see the library options)")
    p.add_argument("--machine", "-m", metavar="M", action="append", default=None,
                   help="machine preset name or TOML file (default: the package default, "
                        "thesis-dc; `offcut machines` lists the presets); repeat it to audit "
                        "every program on every machine")
    add_interpreter_options(p)
    p.add_argument("--json", action="store_true",
                   help="print the summary as one JSON object (energies in J, times in s)")
    p.add_argument("--csv", metavar="OUT.csv", type=Path,
                   help="write the per-segment table (one row per segment and version)")
    p.add_argument("--report", metavar="OUT.html", type=Path,
                   help="write a self-contained HTML report")
    p.add_argument("--log", metavar="OUT.mcap", type=Path,
                   help="write an MCAP log of the simulated drives (for Foxglove)")
    add_log_rate_option(p)
    add_replan_options(p, "replanning opt-ins (moves whose path may matter are left alone "
                          "unless asked)")
    add_stock_options(p)
    p.add_argument("--top", metavar="N", type=int, default=None,
                   help="replanned rapids with the largest total saving (axis + stand-by + "
                        f"spindle) shown with plots in the --report (default: {DEFAULT_TOP})")
    from energy.cli.audit_fleet import add_fleet_options
    add_fleet_options(p)
    p.set_defaults(func=run)
    return p


def check_output_path(path: "Path | None", option: str, source: Path) -> None:
    """Refuse an output path that cannot work before spending minutes on the simulation."""
    if path is None:
        return
    if path.exists() and path.is_dir():
        raise UsageError(f"{option} {path}: is a folder")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"{option} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{option} {path}: folder {folder} is not writable")
    try:
        if path.resolve() == source.resolve():
            raise UsageError(f"{option} {path}: would overwrite the input program")
    except OSError:
        pass


def log_rate(text: str) -> "float | None":
    """``--log-rate``: a positive rate in Hz, or ``full`` (every sample: None)."""
    if text.strip().lower() == "full":
        return None
    try:
        rate = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a rate in Hz or 'full'") from None
    if not (rate > 0 and rate < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive rate in Hz or 'full'")
    return rate


def add_log_rate_option(parser: argparse.ArgumentParser) -> None:
    from energy.mcap_log import DEFAULT_RAPID_RATE_HZ, DEFAULT_RATE_HZ
    # (no default here: a rate given without --log is a usage error, see log_rate_of)
    parser.add_argument("--log-rate", metavar="HZ|full", type=log_rate, default=argparse.SUPPRESS,
                        help="samples per second of machine time on every channel of the --log "
                             "MCAP file (drives and tool), except the replanned rapids and their "
                             f"original G00s, logged at {DEFAULT_RAPID_RATE_HZ:g} Hz or HZ if "
                             "higher; 'full' logs every sample of everything "
                             f"(default: {DEFAULT_RATE_HZ:g})")


def log_rate_of(args) -> "float | None":
    """``--log-rate`` (Hz, None = full; its default when not given). A rate without ``--log``
    would be ignored: a usage error, as every option that needs another is."""
    from energy.mcap_log import DEFAULT_RATE_HZ
    if not hasattr(args, "log_rate"):
        return DEFAULT_RATE_HZ
    if args.log is None:
        raise UsageError("--log-rate sets the sample rate of the MCAP log: give --log OUT.mcap")
    return args.log_rate


def top_of(args) -> int:
    """``--top`` (:data:`DEFAULT_TOP` when not given); without ``--report``, a usage error."""
    if args.top is None:
        return DEFAULT_TOP
    if args.report is None:
        raise UsageError("--top sets how many replanned rapids the HTML report plots: give "
                         "--report OUT.html")
    if args.top < 0:
        raise UsageError(f"--top {args.top}: must be >= 0")
    return args.top


def open_logger(path: "Path | None", rate_hz: "float | None", source: Path):
    """The MCAP logger when ``--log`` is given (``/segments`` carry ``source``'s line texts)."""
    if path is None:
        return None
    from energy.mcap_log import DEFAULT_RAPID_RATE_HZ, McapLogger
    from gcode.source import Source
    rapid = None if rate_hz is None else max(rate_hz, DEFAULT_RAPID_RATE_HZ)
    return McapLogger(str(path), rate_hz=rate_hz, rapid_rate_hz=rapid,
                      source_text=Source.from_path(source).line_text)


def write_csv(result, path: Path) -> None:
    """The per-segment table as CSV: streamed from the audit's table (no pandas), or, with a
    stock model's columns joined, through pandas."""
    from energy.accounts import segment_table, write_segment_csv
    from gcode.atomic_file import atomic_output
    stocked = getattr(result, "stock", None) is not None and result.stock.modelled
    store = getattr(result, "table", None)
    if store is not None and not stocked:
        with atomic_output(path, "w", newline="") as fh:
            write_segment_csv(store, fh, float_format="%.9g")
        return
    table = getattr(result, "segment_table", None)
    if table is None:
        table = segment_table(result.accounts)
    if stocked:
        from energy.stock.audit import per_segment
        table = table.merge(per_segment(result.stock), on="segment", how="left")
        table["removed_mm3"] = table["removed_mm3"].fillna(0.0)
        table["air"] = table["air"].fillna(False).astype(bool)
        dur = table["duration_s"].where(table["duration_s"] > 0)
        table["mrr_mm3_s"] = (table["removed_mm3"] / dur).fillna(0.0)
    with atomic_output(path, "w", newline="") as fh:
        table.to_csv(fh, index=False, float_format="%.9g")


def summary_json(summary: dict) -> str:
    from energy.summary_json import jsonable
    return json.dumps(jsonable(summary), indent=None, allow_nan=False)


def run(args) -> int:
    from energy.cli.audit_fleet import is_library_run, run_library
    log_rate_of(args), top_of(args)          # (options that need another: before any work)
    if is_library_run(args):
        return run_library(args)
    return run_one(args)


def run_one(args) -> int:
    """One program on one machine."""
    from energy.pipeline import audit
    from energy.terminal import ProgressBar, format_summary
    from planner import DEFAULT_MACHINE, load_machine

    source = input_program(args.files[0])
    for path, option in ((args.csv, "--csv"), (args.report, "--report"), (args.log, "--log")):
        check_output_path(path, option, source)
    outs = [p.resolve() for p in (args.csv, args.report, args.log) if p is not None]
    if len(set(outs)) != len(outs):
        raise UsageError("--csv, --report and --log must name different files")
    top = top_of(args)

    machine = load_machine(args.machine[0] if args.machine else DEFAULT_MACHINE)
    options = replan_options(args)
    stock = stock_options(args)
    logger = open_logger(args.log, log_rate_of(args), source)
    bar = ProgressBar(sys.stderr, label=f"audit {source.name}", unit="segment")
    try:
        result = audit(str(source), machine, dialect=args.dialect, replan_options=options,
                       settings=interpreter_settings(args),
                       on_segment=logger.on_segment if logger is not None else None,
                       # the top rapids' simulated arrays are kept for the report's plots only
                       keep_top=top if args.report is not None else 0,
                       progress=bar, stock=stock,
                       axis_accounts=False)
    except BaseException:
        bar.close()
        if logger is not None:
            abort_logger(logger)
        raise
    bar.close()
    if logger is not None:
        if getattr(result, "stock", None) is not None:
            table = result.segment_table
            orig = table[table["version"] == "original"]
            logger.add_stock(result.stock, dict(zip(orig["segment"], orig["t0_s"])),
                             dict(zip(orig["segment"], orig["duration_s"])))
        logger.close(result.summary)
    if args.csv is not None:
        write_csv(result, args.csv)
    if args.report is not None:
        from energy.report_html import write_report
        write_report(result, args.report)
    if args.json:
        sys.stdout.write(summary_json(result.summary) + "\n")
    else:
        sys.stdout.write(format_summary(result.summary))
        if "stock" in result.summary:
            from energy.stock.text import format_stock
            sys.stdout.write("\n".join(format_stock(result.summary["stock"])) + "\n")
        for path, what in ((args.csv, "per-segment table"), (args.report, "report"),
                           (args.log, "MCAP log")):
            if path is not None:
                sys.stdout.write(f"  wrote {what}: {path}\n")
    return 0



def abort_logger(logger) -> None:
    """Drop a half-written MCAP log (it has a temporary name and is never renamed). Kept for
    ``energy.cli.optimize``, which shares this command's output handling."""
    logger.abort()
