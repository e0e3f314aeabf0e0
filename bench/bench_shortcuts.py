"""The audit's simulation shortcuts: CPU time of ``energy.pipeline.audit`` with both versions
simulated in full (``SimulationOptions(share_versions=False, standing_closed_form=False,
cruise_closed_form=False)``, the
baseline) and with the shortcuts (the default), alternating in one process, and the largest
relative difference of the summary's figures between the two, and the axis-samples the drive
kernels simulated each way (a count the machine's load does not blur).

    .venv/bin/python bench/bench_shortcuts.py [--machine M ...] [--repeat N] [FILE ...]

Default programs: ``samples/*.ngc``, three corpus programs (when ``../shared/corpus`` is there),
and two long feeds written on the fly: ``G1 X500 Y300 F10`` (58 minutes, the README's) alone and
after a replanned traverse (the versions then start the feed from different drive states).
Default machines: the default preset and ``vmc-yaskawa-sgmsh``. Each (program, machine) is audited
once to warm the caches (compiled kernels, plans), then ``--repeat`` times each way, alternating;
the best CPU time of each is printed. The machine may be shared: CPU time is the steadier figure.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from energy import kernels  # noqa: E402
from energy.pipeline import SimulationOptions, audit  # noqa: E402
from planner import DEFAULT_MACHINE  # noqa: E402

CORPUS = ("linuxcnc_example_3D_Chips.ngc", "fusion360_linuxcnc_adaptive_HEMA-P016.ngc",
          "cambam_ordbot_handle_helical.nc")
FULL = SimulationOptions(share_versions=False, standing_closed_form=False,
                         cruise_closed_form=False)
LONG_FEED = "G21 G90 G94\nG1 X500 Y300 F10\nM30\n"
LONG_FEED_AFTER_RAPID = ("G21 G90 G94\nG0 Z5\nG0 X40 Y25\nG1 Z-1 F200\nG1 X500 Y300 F10\n"
                         "G0 Z10\nM30\n")


def summary_numbers(value, key=""):
    """(dotted key, value) of every float in a nested summary dict (for comparing two runs)."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from summary_numbers(v, f"{key}.{k}")
    elif isinstance(value, float):
        yield key, value


def _worst_rel(a: dict, b: dict) -> float:
    x, y = dict(summary_numbers(a)), dict(summary_numbers(b))
    return max((abs(x[k] - y[k]) / max(abs(y[k]), 1e-300) for k in y if k in x and y[k]),
               default=0.0)


SIMULATED = [0]      # axis-samples through the drive kernels


def _counted(kernel, offsets_arg: int):
    def run(*args):
        SIMULATED[0] += int(args[offsets_arg][-1])
        return kernel(*args)
    return run


def _cpu(path: str, machine: str, options) -> "tuple[float, dict, int]":
    SIMULATED[0] = 0
    t0 = time.process_time()
    result = audit(path, machine, simulation=options, keep_top=10, axis_accounts=False)
    return time.process_time() - t0, result.summary, SIMULATED[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*")
    parser.add_argument("--machine", action="append")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    machines = args.machine or [DEFAULT_MACHINE, "vmc-yaskawa-sgmsh"]
    kernels.dc_kernel_batch = _counted(kernels.dc_kernel_batch, 4)
    kernels.pmsm_kernel_batch = _counted(kernels.pmsm_kernel_batch, 3)
    with tempfile.TemporaryDirectory() as tmp:
        files = list(args.files)
        if not files:
            files = sorted(str(p) for p in (ROOT / "samples").glob("*.ngc"))
            corpus = ROOT.parent / "shared" / "corpus"
            files += [str(corpus / name) for name in CORPUS if (corpus / name).exists()]
            for name, text in (("feed58.ngc", LONG_FEED),
                               ("rapid_feed58.ngc", LONG_FEED_AFTER_RAPID)):
                (Path(tmp) / name).write_text(text)
                files.append(str(Path(tmp) / name))
        print(f"{'program':38s} {'machine':18s} {'full s':>7s} {'short s':>7s} {'ratio':>5s} "
              f"{'samples full':>13s} {'short':>12s} {'worst rel':>9s}")
        totals = {}
        for machine in machines:
            for path in files:
                _cpu(path, machine, None)                          # warm: kernels, plans
                best = {"full": math.inf, "fast": math.inf}
                for _ in range(args.repeat):
                    t, full, n_full = _cpu(path, machine, FULL)
                    best["full"] = min(best["full"], t)
                    t, fast, n_fast = _cpu(path, machine, None)
                    best["fast"] = min(best["fast"], t)
                for k, v in best.items():
                    totals.setdefault(machine, {}).setdefault(k, 0.0)
                    totals[machine][k] += v
                print(f"{Path(path).name[:38]:38s} {machine[:18]:18s} {best['full']:7.2f} "
                      f"{best['fast']:7.2f} {best['full'] / best['fast']:5.2f} {n_full:13,d} "
                      f"{n_fast:12,d} {_worst_rel(fast, full):9.1e}", flush=True)
        for machine, t in totals.items():
            print(f"{'all':38s} {machine[:18]:18s} {t['full']:7.2f} {t['fast']:7.2f} "
                  f"{t['full'] / t['fast']:5.2f}")
    print("(CPU seconds of audit(), best of --repeat; the machine may be shared)")


if __name__ == "__main__":
    main()
