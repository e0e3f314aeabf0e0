"""The corpus through the commands a user runs: the decision figures and each command's peak memory.

    .venv/bin/python bench/bench_corpus.py [--largest N] [--commands audit,optimize,diff] [FILE ...]

For every program (the N largest of ``../shared/corpus`` by lines, default all, or the FILEs given)
each command runs in its own process (``offcut audit FILE --json --csv``, ``offcut optimize FILE -o``,
``offcut diff FILE OUT``), and the bench prints its wall time and peak resident memory (the child's
``ru_maxrss`` from ``os.wait4``). For ``audit`` it also prints the rapids kept because their plan
saved no energy (``no_saving``), ``savings_pct``, and checks, from the per-segment table, that no
replanned rapid costs more total energy (axis + stand-by + spindle) than its G00. The last lines:
the largest peak per command against the 300 MB goal, and the programs that broke a rule.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT.parent / "shared" / "corpus"
GOAL_MB = 300.0
PROGRAM_SUFFIXES = (".nc", ".ngc", ".tap", ".gcode", ".txt", ".cnc", ".nc1")


def offcut() -> "list[str]":
    return [sys.executable, "-m", "energy.cli"]


def run_measured(args: "list[str]", stdout_path: "Path | None" = None) -> "tuple[int, float, float]":
    """(exit status, wall s, peak RSS MB) of one child process."""
    t0 = time.perf_counter()
    with open(stdout_path or os.devnull, "wb") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.DEVNULL, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, time.perf_counter() - t0, usage.ru_maxrss / 1024.0


def count_lines(path: Path) -> int:
    with path.open("rb") as fh:
        return sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 20), b"")) + 1


def losing_replans(csv_path: Path, machine) -> int:
    """Replanned rapids whose replanned total energy is not below the original's (per-segment
    table: one row per segment and version)."""
    rows: "dict[int, dict[str, dict]]" = {}
    with csv_path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            if row["replanned"] == "True" and row["rapid_class"]:
                rows.setdefault(int(row["segment"]), {})[row["version"]] = row
    losing = 0
    for pair in rows.values():
        total = {}
        for version, row in pair.items():
            t = float(row["duration_s"])
            spin = machine.spindle_power_w * t if row["spindle_on"] == "True" else 0.0
            total[version] = float(row["input_energy_j"]) + machine.standby_power_w * t + spin
        if len(total) == 2 and not total["replanned"] < total["original"]:
            losing += 1
    return losing


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", type=Path)
    parser.add_argument("--largest", type=int, default=0, help="only the N largest programs")
    parser.add_argument("--commands", default="audit,optimize,diff")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from planner import DEFAULT_MACHINE, load_machine
    machine = load_machine(DEFAULT_MACHINE)
    files = args.files or sorted(p for p in CORPUS.iterdir() if p.suffix.lower() in PROGRAM_SUFFIXES)
    if not files:
        print(f"no programs (corpus {CORPUS} absent?)")
        return 1
    sized = sorted(((count_lines(p), p) for p in files), reverse=True)
    if args.largest:
        sized = sized[:args.largest]
    commands = [c for c in args.commands.split(",") if c]
    peaks = {c: 0.0 for c in commands}
    broken = []
    no_saving_total = 0
    print(f"{'program':<48} {'lines':>7} {'command':<9} {'wall s':>7} {'peak MB':>8}  decisions")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for lines, path in sized:
            out = tmp / ("out" + path.suffix)
            for command in commands:
                note = ""
                if command == "audit":
                    js, table = tmp / "audit.json", tmp / "audit.csv"
                    rc, wall, peak = run_measured(offcut() + ["audit", str(path), "--json",
                                                              "--csv", str(table)], js)
                    if rc == 0:
                        s = json.loads(js.read_text())
                        kept = s["not_replanned"].get("no_saving", 0)
                        no_saving_total += kept
                        losing = losing_replans(table, machine)
                        note = (f"rapids {s['rapids']}, replanned {s['replanned_rapids']}, "
                                f"no_saving {kept}, losing {losing}, "
                                f"savings {s['savings_pct']:.3f} %")
                        if losing or s["savings_pct"] < 0:
                            broken.append(f"{path.name}: {note}")
                elif command == "optimize":
                    rc, wall, peak = run_measured(offcut() + ["optimize", str(path), "-o", str(out)])
                else:
                    if not out.exists():
                        run_measured(offcut() + ["optimize", str(path), "-o", str(out)])
                    rc, wall, peak = run_measured(offcut() + ["diff", str(path), str(out)])
                if rc != 0:
                    note = f"exit {rc}" + (f"; {note}" if note else "")
                peaks[command] = max(peaks[command], peak)
                print(f"{path.name[:48]:<48} {lines:>7} {command:<9} {wall:>7.1f} {peak:>8.0f}  "
                      f"{note}", flush=True)
            out.unlink(missing_ok=True)
    print()
    for command, peak in peaks.items():
        print(f"largest peak of {command:<9}: {peak:6.0f} MB (goal {GOAL_MB:.0f} MB: "
              f"{'met' if peak < GOAL_MB else 'NOT met'})")
    print(f"G0s kept because their plan saved no energy (no_saving): {no_saving_total}")
    print(f"programs with a losing replan or savings_pct < 0: {len(broken)}")
    for line in broken:
        print(f"  {line}")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
