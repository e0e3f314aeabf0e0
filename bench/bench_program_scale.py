"""How an audit's cost grows with a program's length, by stage (CPU s, process time).

    .venv/bin/python bench/bench_program_scale.py [--machine M] [--lines 2000,5000,10000] [FILE]

FILE (default the corpus's ``fourth_axis_projected_rotation.ngc``, 51k lines of X Z A feeds) is cut
to its first N lines (+ ``M30``) for each N, and each cut audited in this process (plan and result
caches off: ``energy.pipeline.audit`` uses neither unless enabled), after one warm-up audit of the
first cut (numba's cache loads, imports). Per cut: the program's machining time, the audit's CPU
time and its split by stage, timed by wrappers around the stage's function (no profiler, whose
per-call cost would inflate the Python stages several-fold): the check pass (the whole program
interpreted once first), the stream (interpreter + the controller's trajectory of the feeds,
``conventional_stream``), rapid planning (``_plan``: OT/OE per rapid), the drive simulation
(``simulate_axis_batch`` / ``simulate_runs_in_pieces``; of it the compiled kernels), accounting
(``_account``) and the rest; then CPU s per hour of machining, which stays flat when the cost is
linear in the program's duration, and the axis-samples accounted (both versions) per CPU s.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT.parent / "shared" / "corpus" / "fourth_axis_projected_rotation.ngc"
STAGES = ("check", "stream", "rapids", "simulate", "kernels", "account")


def cut(src: Path, n_lines: int, folder: Path) -> Path:
    """The first ``n_lines`` lines of ``src`` and an M30, as a file in ``folder``."""
    with open(src, "r", encoding="utf-8", errors="replace", newline="") as f:
        head = [line for _, line in zip(range(n_lines), f)]
    out = folder / f"{src.stem}_{n_lines}{src.suffix}"
    out.write_text("".join(head).rstrip("\r\n") + "\nM30\n", encoding="utf-8")
    return out


def _timed(fn, stage: str, acc: dict):
    def wrapper(*args, **kwargs):
        t0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[stage] += time.process_time() - t0
    return wrapper


def _timed_gen(fn, stage: str, acc: dict):
    """A generator function's time: each step's (what it pulls from upstream included)."""
    def wrapper(*args, **kwargs):
        it = iter(fn(*args, **kwargs))
        while True:
            t0 = time.process_time()
            try:
                item = next(it)
            except StopIteration:
                acc[stage] += time.process_time() - t0
                return
            acc[stage] += time.process_time() - t0
            yield item
    return wrapper


def instrument(acc: dict) -> None:
    """Wrap each stage's function where its caller looks it up."""
    from importlib import import_module     # (a package's attribute can shadow its module)
    kernels, pipeline, validate, controller, replan = (import_module(m) for m in (
        "energy.kernels", "energy.pipeline", "energy.validate", "planner.controller",
        "planner.replan"))
    validate.check_program = _timed(validate.check_program, "check", acc)
    controller.conventional_stream = _timed_gen(controller.conventional_stream, "stream", acc)
    replan._plan = _timed(replan._plan, "rapids", acc)
    for name in ("simulate_axis_batch", "simulate_runs_in_pieces"):
        setattr(pipeline, name, _timed(getattr(pipeline, name), "simulate", acc))
    for name in ("pmsm_kernel_batch", "dc_kernel_batch"):
        setattr(kernels, name, _timed(getattr(kernels, name), "kernels", acc))
    pipeline._Run._account = _timed(pipeline._Run._account, "account", acc)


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
    from planner.machine_file import load_machine
    from planner.replan import ReplanOptions

    machine = load_machine(args.machine)
    acc = {k: 0.0 for k in STAGES}
    instrument(acc)
    cols = ["lines", "machining_s", "cpu_s", *STAGES, "other", "cpu_s_per_machining_h",
            "samples_per_cpu_s"]
    print(f"{args.file.name} on {args.machine} (CPU s; caches off)")
    print("  ".join(cols))
    counts = [int(x) for x in args.lines.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        audit(cut(args.file, min(counts[0], 200), Path(tmp)), machine,
              replan_options=ReplanOptions(), axis_accounts=False)          # warm-up
        for n in counts:
            path = cut(args.file, n, Path(tmp))
            for k in acc:
                acc[k] = 0.0
            t0 = time.process_time()
            result = audit(path, machine, replan_options=ReplanOptions(), axis_accounts=False)
            cpu = time.process_time() - t0
            machining = result.summary["cycle_time_s"]["original"]
            samples = result.summary["samples_simulated"]
            other = cpu - sum(acc[k] for k in STAGES if k != "kernels")
            row = [n, f"{machining:.0f}", f"{cpu:.2f}", *(f"{acc[k]:.2f}" for k in STAGES),
                   f"{other:.2f}", f"{cpu / max(machining, 1e-9) * 3600:.1f}",
                   f"{samples / max(cpu, 1e-9):.3g}"]
            print("  ".join(str(x) for x in row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
