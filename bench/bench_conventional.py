"""Conventional profile generation: exact stop (the baseline) against the linuxcnc controller.

    .venv/bin/python bench/bench_conventional.py [PROGRAM] [--machine thesis-dc] [--segments N]

Interprets PROGRAM once (the 150k-line corpus raster by default), then runs
:func:`planner.controller.conventional_stream` over the same segments twice on the same machine,
once with ``[controller] kind = "exact-stop"`` and once with ``"linuxcnc"`` (everything else equal),
and prints segments/s of each (process CPU time: the machine may be shared), the ratio, and
the cycle time each gives. ``--segments N`` stops
after the first N segments (0: all).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import gcode  # noqa: E402
import planner  # noqa: E402
from planner import conventional  # noqa: E402
from planner.controller import conventional_stream  # noqa: E402

DEFAULT = ROOT.parent / "shared" / "corpus" / "raster3d_mb31_150k.nc"


def run(machine, segments) -> "tuple[float, float, int]":
    conventional.clear_cache()
    t0 = time.process_time()
    total = 0.0
    count = 0
    for _, duration, _, _, _ in conventional_stream(machine, segments):
        total += duration
        count += 1
    return time.process_time() - t0, total, count


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("program", nargs="?", default=str(DEFAULT))
    ap.add_argument("--machine", default=planner.DEFAULT_MACHINE)
    ap.add_argument("--segments", type=int, default=20000)
    args = ap.parse_args()
    base = planner.load_machine(args.machine)
    segs = gcode.interpret(args.program)
    segs = list(itertools.islice(segs, args.segments) if args.segments else segs)
    print(f"{args.program}: {len(segs)} segments, machine {base.name}")
    rows = []
    for kind in ("exact-stop", "linuxcnc"):
        m = dataclasses.replace(base, controller=dataclasses.replace(base.controller, kind=kind))
        wall, cycle, count = run(m, segs)
        rows.append((kind, wall, cycle, count))
        print(f"  {kind:10s}: {wall:8.2f} s CPU, {count / wall:10.0f} segments/s (CPU), "
              f"cycle time {cycle:10.2f} s")
    print(f"  linuxcnc / exact-stop CPU time: {rows[1][1] / rows[0][1]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
