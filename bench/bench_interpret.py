"""Parse + interpret throughput and peak memory, side by side with LinuxCNC's rs274 and pygcode.

    .venv/bin/python bench/bench_interpret.py            # 100k and 1M lines
    .venv/bin/python bench/bench_interpret.py 200000     # other sizes
    .venv/bin/python bench/bench_interpret.py ../shared/corpus/raster3d_mb31_150k.nc   # a real one

For each size a CAM-style program is generated (``bench/gen_program.py N OUT`` when that script is
there, else the small generator below: feeds, IJK and R arcs, rapids, G81/G83 cycles
with modal X/Y lines, comments, N numbers, tool changes; rs274 accepts it). Each contender runs in
its own process, so peak memory (ru_maxrss: everything, the interpreter included) is its own:

* ``offcut``  ``gcode.interpret(path)`` consumed to the end (parse + interpret, streaming);
* ``rs274``   ``rs274 -g -t TOOLS FILE > /dev/null`` (LinuxCNC's C++ interpreter, canonical
  output);
* ``pygcode`` ``pygcode.Line(text)`` per line (a parser only, no interpretation), 100k lines at
  most (it is slow), skipped when not installed.

Ratios are offcut's lines/s over the baseline's (>= 1.0: offcut is faster), by wall clock and by
CPU time (user + system of each process: steadier on a shared machine). The best of ``--repeat``
runs is reported; peak memory is the largest.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def generate(n_lines: int, out: Path) -> None:
    gen = ROOT / "bench" / "gen_program.py"
    if gen.exists():
        subprocess.run([PY, str(gen), str(n_lines), str(out)], check=True)
        return
    write_program(n_lines, out)


def write_program(n_lines: int, out: Path, seed: int = 1) -> None:
    """A CAM-style metric program of about ``n_lines`` lines that rs274 accepts."""
    rnd = random.Random(seed)
    lines = ["%", "(generated CAM-style program)", "G21 G17 G90 G40 G49 G80 G94", "G54"]
    n = 10
    tool = 0
    while len(lines) < n_lines - 3:
        tool = tool % 3 + 1          # rs274 without a tool table knows tools 1-3
        lines += [f"N{n} T{tool} M6", f"N{n + 10} S{8000 + 500 * tool} M3", "M8",
                  f"N{n + 20} G0 X0. Y0. Z15."]
        n += 30
        # drilling: G81 / G83 with modal X/Y lines
        cyc = rnd.choice(("G81", "G83 Q1.5"))
        lines.append(f"G99 {cyc} X5. Y5. Z-4. R2. F150.")
        for k in range(40):
            lines.append(f"X{5 + (k % 8) * 6.5:.3f} Y{5 + (k // 8) * 6.5:.3f}")
        lines += ["G80", "G0 Z15."]
        # contouring: feeds with arcs in both forms
        x, y = 0.0, 0.0
        lines += [f"G0 X{x:.3f} Y{y:.3f}", "G1 Z-1. F300."]
        for k in range(600):
            r = rnd.random()
            if r < 0.15:
                # semicircle in IJK form to the right
                lines.append(f"G2 X{x + 4:.4f} Y{y:.4f} I2. J0.")
                x += 4
            elif r < 0.25:
                lines.append(f"G3 X{x + 3:.4f} Y{y + 3:.4f} R3.")
                x += 3
                y += 3
            elif r < 0.28:
                lines.append(f"(pass {k})")
            else:
                x += rnd.uniform(-2, 2.5)
                y += rnd.uniform(-2, 2.5)
                lines.append(f"N{n} G1 X{x:.4f} Y{y:.4f} Z{-1 - rnd.random():.4f}")
                n += 10
            if len(lines) >= n_lines - 3:
                break
        lines += ["G0 Z15.", "M9", "M5"]
    tail = ["G0 Z25.", "M30", "%"]
    out.write_text("\n".join(lines[:max(n_lines - len(tail), 5)] + tail) + "\n")


# --------------------------------------------------------------------------- contenders
_OFFCUT = """
import resource, sys, time
from gcode import interpret
t = time.perf_counter()
c = time.process_time()
n = 0
for seg in interpret(sys.argv[1], dialect="linuxcnc"):
    n += 1
dt = time.perf_counter() - t
dc = time.process_time() - c
print(dt, dc, n, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""

_PYGCODE = """
import resource, sys, time
from pygcode import Line
t = time.perf_counter()
with open(sys.argv[1]) as fh:
    for k, text in enumerate(fh):
        if k >= int(sys.argv[2]):
            break
        Line(text.rstrip("\\n"))
dt = time.perf_counter() - t
print(dt, k, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def run_offcut(path: Path) -> tuple[float, float, float]:
    """(wall s, CPU s, peak MB) of parse + interpret, in a fresh process."""
    out = subprocess.run([PY, "-c", _OFFCUT, str(path)], check=True, capture_output=True,
                         text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    dt, dc, _, rss_kb = out.stdout.split()
    return float(dt), float(dc), int(rss_kb) / 1024


def run_rs274(path: Path) -> "tuple[float, float, float] | None":
    """(wall s, CPU s, peak MB) of ``rs274 -g -t TOOLS FILE > /dev/null``.

    The tool table (T1-T99, zero lengths, like offcut's default) is needed: rs274's built-in one
    loses track of tool 1 after some thousands of tool changes in the 1M-line program."""
    if shutil.which("rs274") is None:
        return None
    tools = ROOT.parent / "shared" / "corpus" / "rs274_tools.tbl"
    if not tools.exists():
        tools = path.with_suffix(".tbl")
        tools.write_text("".join(f"T{n} P{n} D0 Z0 ;\n" for n in range(1, 100)))
    for _attempt in range(3):     # rs274 2.9 now and then dies of SIGBUS on 1M-line files
        t = time.perf_counter()
        with open(os.devnull, "w") as null:
            proc = subprocess.Popen(["rs274", "-g", "-t", str(tools), str(path)], stdout=null,
                                    stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
            _, status, usage = os.wait4(proc.pid, 0)
        dt = time.perf_counter() - t
        if os.waitstatus_to_exitcode(status) == 0:
            return dt, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024
        print(f"  (rs274 exit status {os.waitstatus_to_exitcode(status)} on {path.name}; retrying)",
              file=sys.stderr)
    raise RuntimeError(f"rs274 keeps failing on {path}")


def have_pygcode() -> bool:
    return subprocess.run([PY, "-c", "import pygcode"], capture_output=True).returncode == 0


def run_pygcode(path: Path, limit: int) -> "tuple[float, float, int] | None":
    out = subprocess.run([PY, "-c", _PYGCODE, str(path), str(limit)], capture_output=True,
                         text=True)
    if out.returncode != 0:
        return None
    dt, k, rss_kb = out.stdout.split()
    return float(dt), int(rss_kb) / 1024, int(k)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sizes", nargs="*", default=["100000", "1000000"],
                    help="program sizes to generate, or paths of existing programs")
    ap.add_argument("--repeat", type=int, default=2, help="runs per contender (best is kept)")
    ap.add_argument("--pygcode-lines", type=int, default=100_000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    results = []
    pyg = have_pygcode()
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            if Path(size).is_file():
                path = Path(size).resolve()
            else:
                path = Path(tmp) / f"prog_{size}.ngc"
                generate(int(size), path)
            n_lines = sum(1 for _ in path.open("rb"))
            runs = [run_offcut(path) for _ in range(args.repeat)]
            wall = min(r[0] for r in runs)
            cpu = min(r[1] for r in runs)
            row = {"name": path.name if Path(size).is_file() else f"generated, {size} lines",
                   "lines": n_lines, "offcut_lines_per_s": n_lines / wall,
                   "offcut_cpu_lines_per_s": n_lines / cpu,
                   "offcut_peak_mb": max(r[2] for r in runs)}
            rs = [run_rs274(path) for _ in range(args.repeat)]
            if rs[0] is not None:
                rwall = min(r[0] for r in rs)
                rcpu = min(r[1] for r in rs)
                row.update(rs274_lines_per_s=n_lines / rwall, rs274_cpu_lines_per_s=n_lines / rcpu,
                           rs274_peak_mb=max(r[2] for r in rs), ratio_vs_rs274=rwall / wall,
                           cpu_ratio_vs_rs274=rcpu / cpu)
            if pyg and args.pygcode_lines > 0:
                pg = run_pygcode(path, args.pygcode_lines)
                if pg is not None and pg[0] > 0:
                    row.update(pygcode_lines=pg[2], pygcode_lines_per_s=pg[2] / pg[0],
                               pygcode_peak_mb=pg[1],
                               ratio_vs_pygcode=(n_lines / wall) / (pg[2] / pg[0]))
            results.append(row)
            if not args.json:
                _print_row(row)
    if args.json:
        print(json.dumps(results, indent=2))
    return 0


def _print_row(row: dict) -> None:
    print(f"{row['name']}")
    print(f"{row['lines']:>9,} lines  offcut {row['offcut_lines_per_s']:>9,.0f} lines/s "
          f"(CPU {row['offcut_cpu_lines_per_s']:>9,.0f})  peak {row['offcut_peak_mb']:6.1f} MB")
    if "rs274_lines_per_s" in row:
        print(f"{'':>16}rs274  {row['rs274_lines_per_s']:>9,.0f} lines/s "
              f"(CPU {row['rs274_cpu_lines_per_s']:>9,.0f})  peak {row['rs274_peak_mb']:6.1f} MB"
              f"   ratio offcut/rs274 {row['ratio_vs_rs274']:.2f} wall, "
              f"{row['cpu_ratio_vs_rs274']:.2f} CPU")
    else:
        print(f"{'':>16}rs274  not installed")
    if "pygcode_lines_per_s" in row:
        print(f"{'':>16}pygcode {row['pygcode_lines_per_s']:>8,.0f} lines/s "
              f"peak {row['pygcode_peak_mb']:6.1f} MB   ratio offcut/pygcode "
              f"{row['ratio_vs_pygcode']:.2f}  (parser only, first {row['pygcode_lines']:,} lines)")
    else:
        print(f"{'':>16}pygcode not installed")
    sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
