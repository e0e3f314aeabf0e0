"""The first audit after ``pip install`` and the ones after it: the README's command in a fresh
process, with empty caches and with warm ones.

    .venv/bin/python bench/bench_first_run.py [--machine NAME ...] [--baseline DIR] [--repeat N]
                                              [--rounds N] [FILE]

Runs ``offcut audit FILE`` (default ``samples/pocket_adaptive.ngc``, the README's command) in a
subprocess: first with an empty numba compile cache and an empty plan cache (``NUMBA_CACHE_DIR`` and
``OFFCUT_CACHE_DIR`` pointing at a new empty folder: a fresh install), then N times more with
those caches as the first run left them (a later run). The code's bytecode is compiled first
(untimed), as ``pip install`` does for an installed package: a checkout run with
``PYTHONDONTWRITEBYTECODE`` set would otherwise compile its ~80 modules from source in every run
(0.4 s). Prints the child's CPU time (user + system) and wall time of each, against the goals
(first run < 5 s, later runs < 2 s). ``--machine`` (repeatable; default ``thesis-dc`` and
``vmc-yaskawa-sgmsh``, a DC and a PMSM preset with LinuxCNC's controller) runs the audit on each
machine, each with its own empty caches: a PMSM machine compiles other kernels than a DC one.
``--baseline DIR`` (a checkout of another revision: ``git archive main | tar -x -C DIR``) runs the
same on that code in the same run, each with its own empty caches, and prints the ratios;
``--rounds N`` does all of it N times in turn and gives the spread. CPU time is the figure to
compare on a shared machine (the least of the rounds: contention only ever adds to it).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_FIRST_S = 5.0
GOAL_LATER_S = 2.0


def run(code: Path, program: Path, machine: str, caches: Path) -> "tuple[float, float, int]":
    """(CPU s, wall s, peak RSS MB) of ``offcut audit program --machine machine`` run on ``code``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(caches / "numba"),
               OFFCUT_CACHE_DIR=str(caches / "plans"))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "energy.cli", "audit", str(program),
                             "--machine", machine], cwd=code,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"offcut audit {program} --machine {machine} failed on {code}")
    return usage.ru_utime + usage.ru_stime, time.perf_counter() - t0, usage.ru_maxrss // 1024


def compile_bytecode(code: Path) -> None:
    """The ``__pycache__`` of the code's packages, as ``pip install`` writes it."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", "gcode", "planner", "energy"],
                   cwd=code, check=True, stdout=subprocess.DEVNULL)


def measure(code: Path, program: Path, machine: str, repeat: int) -> "tuple[tuple, list]":
    compile_bytecode(code)
    with tempfile.TemporaryDirectory() as caches:
        first = run(code, program, machine, Path(caches))
        later = [run(code, program, machine, Path(caches)) for _ in range(repeat)]
    return first, later


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("file", nargs="?", type=Path,
                        default=ROOT / "samples" / "pocket_adaptive.ngc")
    parser.add_argument("--machine", action="append",
                        help="a preset or machine file (repeatable; default: thesis-dc and "
                             "vmc-yaskawa-sgmsh)")
    parser.add_argument("--baseline", type=Path, help="a checkout of the revision to compare with")
    parser.add_argument("--repeat", type=int, default=2, help="later runs (default %(default)s)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="first runs of each revision, in turn (default %(default)s): on a "
                             "shared machine the spread says how far one figure is to be trusted")
    args = parser.parse_args()
    program = args.file.resolve()
    machines = args.machine or ["thesis-dc", "vmc-yaskawa-sgmsh"]
    for machine in machines:
        _bench(program, machine, args)
    return 0


def _bench(program: Path, machine: str, args) -> None:
    codes = {"this": ROOT}
    if args.baseline is not None:
        codes["baseline"] = args.baseline.resolve()
    rounds: "dict[str, list]" = {label: [] for label in codes}
    print(f"offcut audit {program.name} --machine {machine}: CPU s (wall s, peak RSS MB)")
    for r in range(args.rounds):
        for label, code in codes.items():
            first, later = measure(code, program, machine, args.repeat)
            rounds[label].append((first[0], min(c for c, _, _ in later)))
            print(f"  {label:<9} first run {first[0]:5.2f} s ({first[1]:.1f} s, {first[2]} MB); "
                  f"later runs {', '.join(f'{c:.2f} s ({w:.1f} s, {m} MB)' for c, w, m in later)}")
    best = {}
    for label, figures in rounds.items():
        firsts = sorted(f for f, _ in figures)
        laters = sorted(lt for _, lt in figures)
        best[label] = (firsts[0], laters[0])
        spread = (f" (of {len(figures)} rounds: first {firsts[0]:.2f}-{firsts[-1]:.2f} s, later "
                  f"{laters[0]:.2f}-{laters[-1]:.2f} s)" if len(figures) > 1 else "")
        print(f"  {label:<9} goals: first < {GOAL_FIRST_S:g} s: "
              f"{'met' if firsts[0] < GOAL_FIRST_S else 'NOT met'}; later < {GOAL_LATER_S:g} s: "
              f"{'met' if laters[0] < GOAL_LATER_S else 'NOT met'}{spread}")
    if "baseline" in best:
        (f_this, l_this), (f_base, l_base) = best["this"], best["baseline"]
        print(f"  ratio     first run {f_base / f_this:.2f}x faster, later runs "
              f"{l_base / l_this:.2f}x faster (CPU, the best of each)")


if __name__ == "__main__":
    sys.exit(main())
