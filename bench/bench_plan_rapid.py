"""Speed of plan_rapid (DC, thesis-dc at 10 kHz) against the literal TOMPC, and a whole program.

    .venv/bin/python bench/bench_plan_rapid.py [--rapids 200] [--literal 6] [--program PATH]

Prints: one-time setup per plant (greedy pieces, numba compile); median / p95 of plan_rapid over
random typical rapids (2-3 axes, 2-300 mm, no two alike, cache cleared first: no reuse); the
literal method on a subset of the same rapids — TOMPC (Algorithm 1: bisection over N of QP (5.16)
feasibility, Clarabel) for the OT axis plus one OE QP (Clarabel) per other axis, since OSQP does not
converge on this QP here — and the ratio of medians on that subset; and the time to replan every G0
of a corpus program (endpoints extracted by regex, modal X/Y/Z), with acceptance counts.
"""

from __future__ import annotations

import argparse
import math
import re
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import planner  # noqa: E402
from planner import dc_common, dc_ot, rapid  # noqa: E402
from planner.rapid import PlanRejected, plan_rapid  # noqa: E402

PROGRAM = ROOT.parent / "shared" / "corpus" / "freecad_script_module_backfastening_102k.nc"


def random_rapids(n, seed=7):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = rng.choice([2, 3], p=[0.7, 0.3])
        start = {a: float(rng.uniform(-100, 100)) for a in "xyz"}
        end = dict(start)
        axes = ["x", "y"] if k == 2 else ["x", "y", "z"]
        for a in axes:
            d = math.exp(rng.uniform(math.log(2.0), math.log(300.0 if a != "z" else 60.0)))
            end[a] = round(start[a] + d * rng.choice([-1, 1]), 3)
        out.append((start, end))
    return out


def literal_plan(machine, start, end):
    """TOMPC for every axis's N (the OT axis is the one with the largest), one OE QP per other."""
    Ts = machine.sample_time_s
    dist = {a: (end[a] - start[a]) * machine.axes[a].rad_per_mm for a in start
            if abs(end[a] - start[a]) > 1e-9}
    steps = {a: dc_ot.tompc_min_steps(machine.axes[a], d, Ts, feasible=dc_ot.qp_feasible_clarabel)
             for a, d in dist.items()}
    ot = max(steps, key=steps.get)
    N = steps[ot]
    for a, d in dist.items():
        if a != ot:
            p, _ = dc_common.oriented_plant(machine.axes[a], d)
            dc_common.clarabel_states(p, Ts, abs(d), N)
    return N


def program_rapids(path):
    pos = {"x": 0.0, "y": 0.0, "z": 0.0}
    word = re.compile(r"([XYZ])\s*(-?\d*\.?\d+)", re.I)
    modal_g0 = False
    out = []
    for line in path.read_text(errors="replace").splitlines():
        code = re.sub(r"\(.*?\)|;.*", "", line).upper()
        g = re.findall(r"G0*(\d+)(?!\.)", code)
        for gg in g:
            if gg in ("0", "1", "2", "3"):
                modal_g0 = gg == "0"
        words = word.findall(code)
        if not words:
            continue
        new = dict(pos)
        for ax, v in words:
            new[ax.lower()] = float(v)
        if modal_g0:
            out.append((dict(pos), new))
        pos = new
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rapids", type=int, default=200)
    ap.add_argument("--literal", type=int, default=6)
    ap.add_argument("--program", type=Path, default=PROGRAM)
    args = ap.parse_args()
    m = planner.load_machine("thesis-dc")

    t = time.perf_counter()
    plan_rapid(m, {"x": 0, "y": 0, "z": 0}, {"x": 1.0, "y": 2.0, "z": 3.0})
    plan_rapid(m, {"x": 0, "y": 0, "z": 3}, {"x": 1.0, "y": 2.0, "z": 0.0})
    print(f"setup (imports, numba, greedy pieces for x/y/z up/down): {time.perf_counter() - t:.2f} s")

    rapids = random_rapids(args.rapids)
    rapid.clear_cache()
    times, rejected, durations = [], Counter(), []
    for s, e in rapids:
        t = time.perf_counter()
        try:
            p = plan_rapid(m, s, e)
            durations.append(p.duration_s)
        except PlanRejected as exc:
            rejected[exc.reason.split(":")[0]] += 1
        times.append(time.perf_counter() - t)
    times_ms = np.array(times) * 1e3
    solvers = rapid.solutions_by_solver()
    print(f"plan_rapid over {len(rapids)} random rapids (2-300 mm, moves {min(durations):.3f}-"
          f"{max(durations):.3f} s): median {np.median(times_ms):.1f} ms, p95 "
          f"{np.percentile(times_ms, 95):.1f} ms, max {times_ms.max():.1f} ms; rejected "
          f"{sum(rejected.values())} {dict(rejected)}; axis solutions by solver {dict(solvers)}")
    slow = np.array(times_ms) > 100
    print(f"  rapids over 100 ms: {int(slow.sum())}; median without them "
          f"{np.median(times_ms[~slow]):.1f} ms")

    sub = rapids[:args.literal]
    lit, fast = [], []
    for s, e in sub:
        rapid.clear_cache()
        dc_ot.clear_cache()
        t = time.perf_counter()
        try:
            plan_rapid(m, s, e)
        except PlanRejected:
            pass
        fast.append(time.perf_counter() - t)
        t = time.perf_counter()
        literal_plan(m, s, e)
        lit.append(time.perf_counter() - t)
    print(f"literal TOMPC + OE QPs (Clarabel) on {len(sub)} of them: median "
          f"{statistics.median(lit):.2f} s; plan_rapid on the same (caches cleared): median "
          f"{statistics.median(fast) * 1e3:.1f} ms; ratio of medians "
          f"{statistics.median(lit) / statistics.median(fast):.0f}x")

    if args.program.exists():
        prog = program_rapids(args.program)
        rapid.clear_cache()
        t = time.perf_counter()
        ok, rej = 0, Counter()
        for s, e in prog:
            try:
                plan_rapid(m, s, e)
                ok += 1
            except PlanRejected as exc:
                rej[re.sub(r"[-\d.]+", "#", exc.reason)[:60]] += 1
        el = time.perf_counter() - t
        print(f"{args.program.name}: {len(prog)} G0 moves replanned in {el:.1f} s "
              f"({el / max(len(prog), 1) * 1e3:.2f} ms each; solution cache reuse); planned {ok}, "
              f"rejected {sum(rej.values())} {dict(rej.most_common(3))}")
    else:
        print(f"{args.program} not present: program figure skipped")


if __name__ == "__main__":
    main()
