"""Cycle time of longer programs: LinuxCNC 2.9's trajectory planner (live) against offcut.

    .venv/bin/python bench/bench_linuxcnc.py [PROGRAM ...] [--machine tests/linuxcnc_programs/lcnc-50.toml]

Runs each program through ``../shared/tools/linuxcnc-tp/run_program.sh`` (real time: a 60 s
program takes about 70 s; ``LCNC_MDI=G64``, the harness's default limits 50 mm/s and 500 mm/s²)
and through offcut's original-program model with the machine's controller (``linuxcnc``) and with
``exact-stop``, and prints the table: program, LinuxCNC s, offcut s, difference, exact-stop s.
Default programs: two corpus programs of about 25 and 60 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import gcode  # noqa: E402
import planner  # noqa: E402
from planner.controller import conventional_stream  # noqa: E402

CORPUS = ROOT.parent / "shared" / "corpus"
HARNESS = ROOT.parent / "shared" / "tools" / "linuxcnc-tp" / "run_program.sh"
DEFAULT = [CORPUS / "linuxcnc_example_hole_circle.ngc", CORPUS / "cambam_shapeoko_engrave_inch.txt"]


def offcut_cycle_s(machine, path) -> float:
    return sum(d for _, d, _, _, _ in conventional_stream(machine, gcode.interpret(path)))


def linuxcnc_cycle_s(path) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.tsv"
        env = dict(os.environ, LCNC_MDI="G64")
        proc = subprocess.run([str(HARNESS), str(path), str(out)], env=env, capture_output=True,
                              text=True)
        if proc.returncode != 0:
            raise SystemExit(f"{path}: run_program.sh exit {proc.returncode}: {proc.stderr[-1000:]}")
        return json.loads(Path(str(out) + ".summary.json").read_text())["cycle_time_s"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("programs", nargs="*", default=[str(p) for p in DEFAULT])
    ap.add_argument("--machine", default=str(ROOT / "tests" / "linuxcnc_programs" / "lcnc-50.toml"))
    args = ap.parse_args()
    machine = planner.load_machine(args.machine)
    exact = dataclasses.replace(machine, controller=dataclasses.replace(machine.controller,
                                                                        kind="exact-stop"))
    print("| program | LinuxCNC s | offcut s | difference | offcut exact-stop s |")
    print("| --- | --- | --- | --- | --- |")
    for prog in args.programs:
        ours = offcut_cycle_s(machine, prog)
        stop = offcut_cycle_s(exact, prog)
        theirs = linuxcnc_cycle_s(prog)
        print(f"| {Path(prog).name} | {theirs:.3f} | {ours:.3f} | {100 * (ours / theirs - 1):+.1f} % "
              f"| {stop:.3f} ({100 * (stop / theirs - 1):+.1f} %) |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
