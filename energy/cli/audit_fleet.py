"""``offcut audit FILE_OR_DIR... [--machine M]...``: audit a program library (``energy.fleet``).

Several programs, folders, or machines — or any of the library options — make a library run: every
program on every machine, in ``--jobs`` local worker processes or on the Dask cluster at
``--scheduler``. stderr shows one progress bar for the whole run (programs done / total, ETA) and one
line per program that fails, with its positioned error; stdout the library's totals and the
programs that take the most energy (``--json``: one JSON object per program × machine). ``--fleet
OUT_DIR`` writes the tables and the page (``energy.fleet_tables``). Exit status 0 when every audit
succeeded, 1 when some failed (the others are still written), 2 for a usage error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from energy.cli import UsageError

#: Single-program outputs, refused in a library run.
_ONE_PROGRAM_OUTPUTS = (("csv", "--csv"), ("report", "--report"), ("log", "--log"))


def add_fleet_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "library audits (several programs, folders or machines; pip install 'offcut[fleet]' "
        "for --jobs > 1 and --scheduler)")
    g.add_argument("--jobs", "-j", metavar="N", type=int, default=None,
                   help="audit in N local worker processes (default: one per core when there "
                        "is more than one program)")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="send the audits to a running Dask cluster (tcp://HOST:PORT); its workers "
                        "must see the programs at the same paths")
    g.add_argument("--fleet", metavar="OUT_DIR", type=Path, default=None,
                   help="write programs.parquet, programs.csv, rapids.parquet and fleet.html "
                        "into OUT_DIR (created when missing)")
    g.add_argument("--glob", metavar="PATTERN", action="append", default=None,
                   help="in folders, audit the files whose names match PATTERN (repeatable; "
                        "default: *.nc *.ngc *.tap *.gcode *.cnc, and *.txt and suffix-less "
                        "files that look like G-code)")
    g.add_argument("--reports", action="store_true",
                   help="also write each program's HTML report into the --fleet folder")
    g.add_argument("--no-plan-cache", action="store_true",
                   help="do not use the on-disk plan cache (solve every rapid, and so audit "
                        "every program again)")
    g.add_argument("--no-result-cache", action="store_true",
                   help="audit every program again, even one whose results are on disk from an "
                        "earlier run with the same file, subprograms, machine and options "
                        "(solved plans are still read)")
    g.add_argument("--no-cache", action="store_true",
                   help="use neither on-disk cache (plans, program results)")


def is_library_run(args) -> bool:
    return (len(args.files) > 1 or len(args.machine or []) > 1 or Path(args.files[0]).is_dir()
            or args.jobs is not None or args.scheduler is not None or args.fleet is not None
            or args.glob is not None or args.reports or args.no_plan_cache
            or args.no_result_cache or args.no_cache)


def _check(args) -> None:
    for attr, option in _ONE_PROGRAM_OUTPUTS:
        if getattr(args, attr) is not None:
            raise UsageError(f"{option} is for one program; for a library use --fleet OUT_DIR "
                             f"(and --reports for each program's report)")
    if args.reports and args.fleet is None:
        raise UsageError("--reports writes the reports beside the fleet page: give --fleet OUT_DIR")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs {args.jobs}: must be at least 1")
    if args.jobs is not None and args.scheduler is not None:
        raise UsageError("--jobs and --scheduler exclude each other (the cluster has its workers)")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise UsageError(f"--scheduler {args.scheduler}: give the address as tcp://HOST:PORT")


class _Progress:
    """The run's progress bar, and one stderr line per failed audit (drawn over the bar)."""

    def __init__(self, stream):
        from energy.terminal import ProgressBar
        self.stream = stream
        self.bar = ProgressBar(stream, label="audit", unit="programs")
        self.failed = 0

    def __call__(self, done: int, total: int, outcome) -> None:
        if not outcome.ok:
            self.failed += 1
            self.bar.close()
            first = (outcome.row.get("error") or "failed").splitlines()[0]
            self.stream.write(f"offcut: {first} [machine {outcome.row['machine']}]\n")
            self.stream.flush()
        self.bar(done, total)


def run_library(args) -> int:
    from energy.cli import interpreter_settings
    from energy.cli.replan_flags import replan_options
    from energy.fleet import FleetUsageError, audit_many

    _check(args)
    progress = _Progress(sys.stderr)
    try:
        frame = audit_many(args.files, args.machine, jobs=args.jobs, scheduler=args.scheduler,
                           glob=args.glob, dialect=args.dialect,
                           replan_options=replan_options(args), fleet_dir=args.fleet,
                           reports=args.reports,
                           plan_cache=not (args.no_plan_cache or args.no_cache),
                           result_cache=False if args.no_result_cache or args.no_cache else None,
                           progress=progress, settings=interpreter_settings(args))
    except FleetUsageError as exc:
        raise UsageError(str(exc)) from None
    finally:
        progress.bar.close()
    if args.json:
        from energy.report_html import jsonable
        for row in frame.to_dict("records"):
            sys.stdout.write(json.dumps(jsonable(row), allow_nan=False) + "\n")
    else:
        sys.stdout.write(format_library(frame))
        if args.fleet is not None:
            sys.stdout.write(f"  wrote {args.fleet}/: programs.parquet, programs.csv, "
                             f"rapids.parquet, fleet.html"
                             + (" and the per-program reports" if args.reports else "") + "\n")
    return 0 if (frame["status"] == "ok").all() else 1


def format_library(frame, top: int = 10) -> str:
    """The library's totals, the plan cache's hit rate and the programs taking the most energy."""
    from collections import Counter
    from energy.fleet_tables import fleet_summary
    from energy.terminal import format_energy, format_kwh
    s = fleet_summary(frame, Counter(), Counter(), wall_s=0.0)
    e = s["total_energy_j"]
    rate = s["plan_cache"]["hit_rate"]
    def count(n: int, word: str) -> str:
        return f"{n} {word}{'' if n == 1 else 's'}"
    lines = [f"Library audit: {count(s['programs'], 'program')} x "
             f"{count(len(s['machines']), 'machine')} = {count(s['tasks'], 'audit')}, "
             f"{s['ok']} ok, {s['failed']} failed",
             f"  Total energy: {format_kwh(e['original'] / 3.6e6)} -> "
             f"{format_kwh(e['replanned'] / 3.6e6)}  (saving {format_energy(s['saving_j'])}, "
             f"{s['savings_pct']:.2f} %)",
             f"  Rapids: {s['rapids']}, replanned: {s['replanned_rapids']}",
             "  Plan cache: " + (f"{rate * 100:.1f} % hit rate ({s['plan_cache']['hits']} read, "
                                 f"{s['plan_cache']['misses']} solved)" if rate is not None
                                 else "no look-ups"),
             f"  Result cache: {s['result_cache']['hits']} audits read back, "
             f"{s['result_cache']['audited']} audited"]
    for name, m in s["by_machine"].items():
        lines.append(f"  {name}: {format_kwh(m['total_energy_j']['original'] / 3.6e6)} -> "
                     f"{format_kwh(m['total_energy_j']['replanned'] / 3.6e6)} "
                     f"({m['savings_pct']:.2f} %)")
    ok = frame[frame["status"] == "ok"]
    if len(ok):
        lines.append(f"  Most energy per part:")
        ranked = ok.sort_values(["total_kwh_original", "file", "machine"],
                                ascending=[False, True, True], kind="stable").head(top)
        for _, r in ranked.iterrows():
            lines.append(f"    {format_kwh(float(r['total_kwh_original'])):>12}  "
                         f"{float(r['savings_pct']):6.2f} %  {r['file']} [{r['machine']}]")
    return "\n".join(lines) + "\n"
