"""Stand-stills in closed form: ``offcut audit`` of a program with one long dwell, wall time and
peak memory of the whole process, against the same audit with the dwell sampled (the baseline,
``planner.inverse_dynamics.standing_trajectory``: every control period simulated and stored).

    .venv/bin/python bench/bench_standstill.py [HOURS ...]

Each audit runs in a fresh subprocess (its peak RSS is the child's own ``ru_maxrss``), after one warm-up
audit so numba's on-disk cache is filled. The sampled baseline runs a 60 s dwell only (an hour
sampled needs ~16 GB) and is shown per hour of dwell, scaled linearly (its time and memory grow with
the dwell's samples). The goal is ``G4 P36000`` in < 2 s with peak RSS < 300 MB.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROGRAM = "G21 G90\nG0 X10 Y10 Z5\nM3 S1000\nG4 P{seconds:g}\nG0 X0 Y0 Z10\nM5\nM30\n"
SAMPLED = ("import sys; from planner import conventional, inverse_dynamics as d; "
           "conventional.standing_still = d.standing_trajectory; "
           "from energy.cli import main; sys.exit(main(sys.argv[1:]))")
CLOSED = "import sys; from energy.cli import main; sys.exit(main(sys.argv[1:]))"


def run(code: str, seconds: float, folder: Path) -> "tuple[float, float, float]":
    """(wall s, CPU s, peak RSS MB) of one audit of a ``seconds`` dwell in a fresh process."""
    path = folder / f"dwell_{seconds:g}.ngc"
    path.write_text(PROGRAM.format(seconds=seconds))
    t0 = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", code, "audit", str(path), "--json"], cwd=ROOT,
                             stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)      # this child's own peak RSS
    wall = time.perf_counter() - t0
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode:
        raise SystemExit(f"audit failed ({child.returncode})")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def main() -> None:
    hours = [float(h) for h in sys.argv[1:]] or [1.0, 10.0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        run(CLOSED, 1.0, folder)                          # warm numba's cache
        base_t, base_cpu, base_mb = run(SAMPLED, 60.0, folder)
        print(f"sampled dwell (baseline), G4 P60: wall {base_t:6.2f} s  CPU {base_cpu:6.2f} s  "
              f"peak {base_mb:6.0f} MB  -> per hour ~{base_cpu * 60:5.0f} s CPU, "
              f"~{base_mb * 60 / 1024:4.1f} GB")
        for h in hours:
            t, cpu, mb = run(CLOSED, h * 3600.0, folder)
            print(f"closed form, G4 P{h * 3600:g} ({h:g} h): wall {t:6.2f} s  CPU {cpu:6.2f} s  "
                  f"peak {mb:6.0f} MB  (CPU ratio vs sampled ~{base_cpu * 60 * h / cpu:,.0f}x)")
        print("goal: G4 P36000 in < 2 s, peak < 300 MB")
    print("(the machine is shared: CPU time is the steadier figure; peak = the process's "
          "ru_maxrss; both include the interpreter start and imports)")


if __name__ == "__main__":
    main()
