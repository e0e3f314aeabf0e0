"""How an audit's cost grows with a program's length, by stage (CPU s, cProfile on process time).

    .venv/bin/python bench/bench_program_scale.py [--machine M] [--lines 2000,5000,10000] [FILE]

FILE (default the corpus's ``fourth_axis_projected_rotation.ngc``, 51k lines of X Z A feeds) is cut
to its first N lines (+ ``M30``) for each N, and each cut audited in this process with the plan and
result caches off. Per cut: the program's machining time, the audit's CPU time and its split by
stage — the check pass (interpretation + limits, the whole program first), the controller's
trajectory of the feeds (``conventional_stream``), rapid planning (``_plan``: OT/OE per rapid), the
drive simulation (``simulate_axis_batch`` / ``simulate_runs_in_pieces``), accounting (``_account``)
and the rest (the interpreter streaming the program again, batching) — and CPU s per hour of
machining, which stays flat when the cost is linear in the program's duration. The profile's own
overhead inflates the Python stages, not the compiled kernels; the first cut also pays any numba
compile (run twice for a warm figure).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT.parent / "shared" / "corpus" / "fourth_axis_projected_rotation.ngc"

#: stage -> (file suffix, function name) whose cumulative time is the stage's
STAGES = {
    "check": ("energy/validate.py", "check_program"),
    "controller": ("planner/controller.py", "conventional_stream"),
    "rapids": ("planner/replan.py", "_plan"),
    "simulate": ("energy/simulate.py", "simulate_axis_batch"),
    "sim_pieces": ("energy/simulate.py", "simulate_runs_in_pieces"),
    "account": ("energy/pipeline.py", "_account"),
}


def cut(src: Path, n_lines: int, folder: Path) -> Path:
    """The first ``n_lines`` lines of ``src`` and an M30, as a file in ``folder``."""
    with open(src, "r", encoding="utf-8", errors="replace", newline="") as f:
        head = [line for _, line in zip(range(n_lines), f)]
    out = folder / f"{src.stem}_{n_lines}{src.suffix}"
    out.write_text("".join(head).rstrip("\r\n") + "\nM30\n", encoding="utf-8")
    return out


def stage_times(prof: cProfile.Profile) -> "dict[str, float]":
    stats = pstats.Stats(prof).stats
    out = {name: 0.0 for name in STAGES}
    for (file, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.items():
        for name, (suffix, fname) in STAGES.items():
            if func == fname and file.replace("\\", "/").endswith(suffix):
                out[name] += ct
    return out


def main(argv: "list[str] | None" = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--machine", default="vmc-yaskawa-sgmsh-4axis")
    ap.add_argument("--lines", default="2000,5000,10000")
    args = ap.parse_args(argv)
    if not args.file.exists():
        print(f"no program {args.file}", file=sys.stderr)
        return 1
    sys.path.insert(0, str(ROOT))
    from energy.pipeline import audit
    from planner.replan import ReplanOptions
    from planner.machine_file import load_machine

    machine = load_machine(args.machine)
    cols = ["lines", "machining_s", "cpu_s", *STAGES, "other", "cpu_s_per_machining_h",
            "samples_per_cpu_s"]
    print(f"{args.file.name} on {args.machine} (CPU s; caches off)")
    print("  ".join(cols))
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.lines.split(",")):
            path = cut(args.file, n, Path(tmp))
            prof = cProfile.Profile(time.process_time)
            t0 = time.process_time()     # the plan cache is off unless enabled
            prof.enable()
            result = audit(path, machine, replan_options=ReplanOptions(), axis_accounts=False)
            prof.disable()
            cpu = time.process_time() - t0
            st = stage_times(prof)
            machining = result.summary["cycle_time_s"]["original"]
            samples = result.summary["samples_simulated"]
            other = cpu - sum(st.values())
            row = [n, f"{machining:.0f}", f"{cpu:.1f}", *(f"{st[k]:.1f}" for k in STAGES),
                   f"{other:.1f}", f"{cpu / max(machining, 1e-9) * 3600:.0f}",
                   f"{samples / max(cpu, 1e-9):.3g}"]
            print("  ".join(str(x) for x in row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
