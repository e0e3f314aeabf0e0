"""``offcut motion FILE`` end to end (start-up and output included) against ``rs274 -g FILE``.

    .venv/bin/python bench/bench_motion_cli.py            # a generated 300k-line program
    .venv/bin/python bench/bench_motion_cli.py 100000     # another size
    .venv/bin/python bench/bench_motion_cli.py PROG.ngc   # a given program

Each command runs as a user runs it, in its own process, output to /dev/null: ``rs274 -g FILE``
(LinuxCNC's interpreter printing canonical commands, private HOME), ``offcut motion FILE`` and
``offcut motion --json FILE``. The runs alternate (rs274, text, json, rs274, ...) so that load
changes hit all three; the best of ``--repeat`` is reported, by wall clock and by CPU time
(user + system: steadier on a shared machine). Ratio = rs274's time / offcut's (>= 1.0: offcut
is as fast or faster).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OFFCUT = [sys.executable, "-c", "import sys; from energy.cli import main; sys.exit(main())"]


def timed(cmd: list, env=None) -> tuple[float, float]:
    """(wall s, CPU s) of one run of ``cmd`` with stdout to /dev/null."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    with open(os.devnull, "wb") as null:
        subprocess.run(cmd, stdout=null, stderr=subprocess.DEVNULL, check=False, env=env,
                       stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", nargs="?", default="300000", help="line count or a program file")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if shutil.which("rs274") is None:
        print("rs274 not installed (Debian package linuxcnc-uspace): nothing to compare")
        return 1
    with tempfile.TemporaryDirectory(prefix="bench-motion-") as tmp:
        if args.what.isdigit():
            prog = Path(tmp) / "prog.ngc"
            subprocess.run([sys.executable, str(ROOT / "bench" / "gen_program.py"), args.what,
                            str(prog)], check=True)
        else:
            prog = Path(args.what)
        home = Path(tmp) / "home"
        home.mkdir()
        env = {**os.environ, "HOME": str(home)}
        runs = {"rs274": ["rs274", "-g", str(prog)],
                "offcut motion": OFFCUT + ["motion", str(prog)],
                "offcut motion --json": OFFCUT + ["motion", "--json", str(prog)]}
        best = {name: (float("inf"), float("inf")) for name in runs}
        for _ in range(args.repeat):
            for name, cmd in runs.items():
                wall, cpu = timed(cmd, env if name == "rs274" else None)
                best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
        lines = sum(1 for _ in prog.open("rb"))
        print(f"{prog.name}: {lines} lines, best of {args.repeat}")
        base_wall, base_cpu = best["rs274"]
        for name, (wall, cpu) in best.items():
            ratio = "" if name == "rs274" else \
                f"   ratio {base_wall / wall:.2f}x wall, {base_cpu / cpu:.2f}x CPU"
            print(f"  {name:<22} {wall:7.2f} s wall {cpu:7.2f} s CPU{ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
