"""PMSM OT/OE speed and accuracy: ``.venv/bin/python bench/bench_pmsm.py [--quick]``.

Prints, for the thesis lab machine (Table 6.3, 10 mm/rev) and the datasheet mill:
* the NLP build time per axis: one problem per limit structure, parametric in the machine, its
  functions compiled to C on first use and cached on disk (planner/nlp_compile.py); set
  OFFCUT_COMPILE_NLP=0 to measure CasADi's virtual machine instead,
* per typical rapid (OT axis + one OE axis at 60 % of its distance, trajectories at 10 kHz):
  the OT+OE pair time of pmsm_ocp's public functions (the fast paths of planner.pmsm_fast, the
  NLP where they decline; bench/bench_pmsm_fast.py compares the two), median and p95 over the set, with the solution caches cleared per rapid
  (the NLPs stay built, warm starts from neighbouring solves stay: the planner's steady state),
* side by side with the straightforward formulation (planner.pmsm_reference: CasADi Opti + IPOPT,
  forward Euler at Ts = 1e-4 s over every step, free-time NLP + fixed-N checks) on the thesis's
  lab OT (140 rad electrical): both times, the ratio, and both OT times (accuracy vs the fine-step
  optimum).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner import load_machine                      # noqa: E402
from planner import nlp_compile, pmsm_ocp             # noqa: E402
from planner.pmsm_model import params_of              # noqa: E402

TS = 1e-4


def clear_solutions() -> None:
    pmsm_ocp.clear_solution_caches()


def pair(machine, ot_axis: str, oe_axis: str, dist_mm: float, frac: float = 0.6
         ) -> "tuple[float, float]":
    a, b = machine.axes[ot_axis], machine.axes[oe_axis]
    t0 = time.process_time()             # CPU s: other benchmarks share this machine
    ot = pmsm_ocp.solve_ot(a, dist_mm * a.rad_per_mm, TS)
    pmsm_ocp.solve_oe(b, frac * dist_mm * b.rad_per_mm, ot.n_steps, TS)
    return time.process_time() - t0, ot.n_steps * TS


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer rapids, skip the slow baseline")
    ap.add_argument("--baseline-only", action="store_true", help="only the side-by-side baseline")
    ap.add_argument("--timeout", type=float, default=240.0,
                    help="per-case wall timeout of the straightforward baseline, s")
    args = ap.parse_args()

    lab = load_machine("thesis-pmsm-lab")
    mill = load_machine("vmc-yaskawa-sgmsh")
    for m, names in ((lab, ("x",)), (mill, ("x", "y", "z"))):
        for n in names:
            t0 = time.perf_counter()
            p = params_of(m.axes[n])
            probs = (pmsm_ocp.problem_for(p, True), pmsm_ocp.problem_for(p, False))
            how = ("compiled C, " + str(nlp_compile.cache_dir()) if all(q.compiled for q in probs)
                   else "CasADi virtual machine")
            print(f"build {m.name}:{n}: {time.perf_counter() - t0:.2f} s wall ({how}; once per "
                  f"limit structure, shared by every axis with it; the first build compiles)")

    if args.baseline_only:
        return baseline(args.timeout)
    cases = [(lab, "x", "y", d, 0.6) for d in (5, 12, 25, 40, 60, 74, 90)]
    cases += [(mill, "x", "y", d, 0.6) for d in (3, 20, 80, 250, 400)]
    cases += [(mill, "z", "x", d, 0.25) for d in (-40, 15)]      # z is the faster axis
    if args.quick:
        cases = cases[::3]
    times = []
    # untimed warm-up rapids per machine (numba compile of the re-simulation, first warm start,
    # and the NLPs of the finer grid that long moves use: built once per process, like the
    # 96-interval ones above)
    pair(lab, "x", "y", 33.0)
    pair(mill, "x", "y", 33.0)
    pair(mill, "x", "y", 330.0)
    for m, a, b, d, frac in cases:
        clear_solutions()
        dt, T = pair(m, a, b, d, frac)
        times.append(dt)
        print(f"  {m.name:20s} OT {a} {d:7.1f} mm ({T:.4f} s) + OE {b}: {dt * 1e3:8.1f} ms")
    times.sort()
    p95 = times[min(len(times) - 1, int(round(0.95 * (len(times) - 1))))]
    print(f"OT+OE pair (CPU), {len(times)} rapids: median {statistics.median(times) * 1e3:.0f} ms, "
          f"p95 {p95 * 1e3:.0f} ms (goal: median <= 500 ms)")

    if not args.quick:
        baseline(args.timeout)


BASELINE_CASES = (("thesis-pmsm-lab", "x", 140.0), ("thesis-pmsm-lab", "x", 40.0),
                  ("vmc-yaskawa-sgmsh", "x", 150.0))     # (machine, axis, target rad electrical)


def _baseline_child(machine: str, axis: str, theta_e: float, Ts: float, q) -> None:
    """The straightforward OT in a child process (killable at the per-case timeout); reports
    ("free", T, cpu) after the free-time NLP and ("done", N*, cpu) after the fixed-N checks."""
    import math
    from planner import pmsm_reference as ref
    p = params_of(load_machine(machine).axes[axis])
    c0 = time.process_time()
    T = ref.ot_free_time(p, theta_e, Ts)
    q.put(("free", T, time.process_time() - c0))
    n = math.ceil(T / Ts - 1e-9)
    if ref.feasible(p, theta_e, n, Ts):
        while n > 1 and ref.feasible(p, theta_e, n - 1, Ts):
            n -= 1
    else:
        n += 1
        while not ref.feasible(p, theta_e, n, Ts):
            n += 1
    q.put(("done", n, time.process_time() - c0))


def baseline(timeout_s: float = 240.0) -> None:
    """Side by side, per case: our OT (CPU s) vs the straightforward Opti/IPOPT forward-Euler OT
    at Ts = 1e-4 (CPU s of its child process, killed at ``timeout_s``), the ratio, and our OT time
    against the fine-step optimum (N* of the checks, else the free-time T)."""
    import multiprocessing as mp
    for mname, an, theta_e in BASELINE_CASES:
        ax = load_machine(mname).axes[an]
        p = params_of(ax)
        clear_solutions()
        c0 = time.process_time()
        n_fast = pmsm_ocp.min_steps(ax, theta_e / p.pole_pairs, TS)
        c_fast = time.process_time() - c0
        q = mp.get_context("fork").Queue()
        pr = mp.get_context("fork").Process(target=_baseline_child, args=(mname, an, theta_e, TS, q))
        t0 = time.perf_counter()
        pr.start()
        got = {}
        while pr.is_alive() or not q.empty():
            left = timeout_s - (time.perf_counter() - t0)
            try:
                kind, val, cpu = q.get(timeout=max(0.1, min(1.0, left)))
                got[kind] = (val, cpu)
                if kind == "done":
                    break
            except Exception:
                if left <= 0:
                    break
        if pr.is_alive():
            pr.kill()
        pr.join()
        print(f"{mname}:{an} OT {theta_e:g} rad (e): ours {c_fast:.3f} s CPU -> N {n_fast} "
              f"({n_fast * TS:.4f} s)")
        if "free" not in got:
            print(f"  straightforward: free-time NLP not done in {timeout_s:.0f} s wall "
                  f"(ratio > {timeout_s / c_fast:.0f}x, its wall timeout / our CPU)")
            continue
        T, c_free = got["free"]
        if "done" in got:
            n_ref, c_ref = got["done"]
            print(f"  straightforward: free-time NLP {c_free:.1f} s CPU (T {T:.5f} s), with the "
                  f"N*/N*-1 checks {c_ref:.1f} s CPU -> N* {n_ref} ({n_ref * TS:.4f} s)")
            print(f"  speed ratio {c_ref / c_fast:.0f}x (goal >= 30x); OT time ours/fine-step "
                  f"{n_fast / n_ref - 1:+.3%} (goal within 0.2 %)")
        else:
            print(f"  straightforward: free-time NLP {c_free:.1f} s CPU (T {T:.5f} s), N* checks "
                  f"not done in {timeout_s:.0f} s wall")
            print(f"  speed ratio > {c_free / c_fast:.0f}x (free-time NLP alone; goal >= 30x); "
                  f"OT time ours/free-time T {n_fast * TS / T - 1:+.3%} (goal within 0.2 %)")


if __name__ == "__main__":
    main()
