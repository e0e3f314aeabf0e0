"""Robustness of PMSM replanning over random rapids: ``.venv/bin/python bench/bench_pmsm_sweep.py``.

For each PMSM preset, ``--moves`` random multi-axis rapids (each moving axis log-uniform over
0.3-300 mm, random sign; 2 or 3 axes) go through ``planner.plan_rapid`` as the pipeline calls it.
Prints per preset how many were planned, how many kept G00 and why (grouped by the reason's
first words), and the median and p95 plan time (CPU). A change to the PMSM grid, margins or IPOPT
options should not raise the number kept at G00; run this before and after.
"""

from __future__ import annotations

import argparse
import collections
import re
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner import load_machine                      # noqa: E402
from planner.rapid import PlanRejected, clear_cache, plan_rapid   # noqa: E402

PRESETS = ("thesis-pmsm-lab", "thesis-pmsm-notional", "vmc-yaskawa-sgmsh")


def _reason(text: str) -> str:
    """The reason without its numbers, so equal causes group together."""
    return re.sub(r"-?\d[\d.e+-]*", "#", text)[:90]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--moves", type=int, default=24, help="random rapids per preset")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    for name in PRESETS:
        m = load_machine(name)
        axes = sorted(m.axes)
        planned, times = 0, []
        kept: "collections.Counter[str]" = collections.Counter()
        for _ in range(args.moves):
            moving = rng.choice(axes, size=int(rng.integers(2, len(axes) + 1)), replace=False)
            start = {a: 0.0 for a in axes}
            end = {a: (float(np.exp(rng.uniform(np.log(0.3), np.log(300.0))) * rng.choice([-1, 1]))
                       if a in moving else 0.0) for a in axes}
            clear_cache()
            t0 = time.process_time()
            try:
                plan_rapid(m, start, end)
                planned += 1
            except PlanRejected as e:
                kept[_reason(str(e))] += 1
            times.append(time.process_time() - t0)
        times.sort()
        p95 = times[min(len(times) - 1, int(round(0.95 * (len(times) - 1))))]
        print(f"{name}: {planned}/{args.moves} planned, {sum(kept.values())} kept G00; plan time "
              f"median {statistics.median(times) * 1e3:.0f} ms, p95 {p95 * 1e3:.0f} ms (CPU)")
        for why, n in kept.most_common():
            print(f"    {n:3d} x {why}")


if __name__ == "__main__":
    main()
