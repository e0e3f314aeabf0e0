"""PMSM plan_rapid speed and accuracy, fast paths vs the NLP: ``.venv/bin/python bench/bench_pmsm_fast.py``.

Per preset (``vmc-yaskawa-sgmsh``, ``thesis-pmsm-lab``): ``--moves`` fresh multi-axis rapids (2-3
moving axes, random direction, length log-uniform from 0.1 mm to the travel: the axis's
``travel_mm`` when the machine file gives it, else ``--travel``), each through
``planner.plan_rapid`` with every cache cleared (no reuse between rapids; the compiled NLPs, numba
code and per-axis tables stay: the steady state of a process). Prints the CPU time per plan
(median, p95, worst; ``time.process_time``: the machine is shared) and the solvers used.

Then, on every ``--every``-th rapid, the same rapid with the fast paths switched off (today's
solver: the NLP for every axis) in the same run: the time ratio, and the accuracy of the fast
path against that oracle — OT horizon (steps); and the OE copper loss of every OE axis against
the NLP's OE solve at the fast plan's own horizon (``pmsm_ocp.nlp_solve_oe``), by two measures:
each plan's reported figure (a trapezoid over its Ts samples) and the copper of the closed-loop
drive simulation following each plan's reference at the planning rate (``energy.simulate``: what
an audit reports). ``--copper-table`` prints them per axis.

``--program PATH``: instead, every G0 of that program (end points as ``bench_plan_rapid`` reads
them) through ``plan_rapid`` on the first preset, in order, the caches kept (a process replanning a
program): total CPU time, planned and kept counts, the slowest plans.
"""

from __future__ import annotations

import argparse
import collections
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from planner import load_machine, pmsm_fast, pmsm_ocp          # noqa: E402
from planner.rapid import PlanRejected, clear_cache, plan_rapid, solutions_by_solver  # noqa: E402

PRESETS = ("vmc-yaskawa-sgmsh", "thesis-pmsm-lab")


def clear_all() -> None:
    clear_cache()
    pmsm_fast.clear_caches()
    pmsm_ocp.clear_solution_caches()


def rapids(machine, n: int, travel_mm: float, rng) -> "list[tuple[dict, dict]]":
    axes = sorted(machine.axes)
    out = []
    for _ in range(n):
        moving = list(rng.choice(axes, size=int(rng.integers(2, len(axes) + 1)), replace=False))
        length = float(np.exp(rng.uniform(np.log(0.1), np.log(travel_mm))))
        u = rng.normal(size=len(moving))
        u /= np.linalg.norm(u)
        end = {a: 0.0 for a in axes}
        for a, c in zip(moving, u):
            tr = machine.axes[a].travel_mm
            span = (tr[1] - tr[0]) if tr else travel_mm
            end[a] = float(np.clip(length * c, -span, span))
        out.append(({a: 0.0 for a in axes}, end))
    return out


def plan(machine, start, end):
    clear_all()
    t0 = time.process_time()
    try:
        p = plan_rapid(machine, start, end)
    except PlanRejected as e:
        return time.process_time() - t0, None, str(e)
    return time.process_time() - t0, p, ""


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--moves", type=int, default=200)
    ap.add_argument("--every", type=int, default=5, help="compare every n-th rapid with the NLP")
    ap.add_argument("--travel", type=float, default=500.0, help="mm, when the machine file has none")
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--program", type=Path, default=None, help="replan every G0 of this program")
    ap.add_argument("--copper-table", action="store_true", help="the OE copper gap per axis")
    args = ap.parse_args()
    print("(CPU seconds; the machine is shared with other jobs, wall times would be noisier)")
    if args.program is not None:
        whole_program(load_machine(args.presets[0]), args.program)
        return
    for name in args.presets:
        m = load_machine(name)
        rng = np.random.default_rng(args.seed)
        moves = rapids(m, args.moves, args.travel, rng)
        plan(m, *moves[0])                       # warm-up: numba, tables, NLPs of this preset
        times, kept = [], collections.Counter()
        FALLBACKS.clear()
        OE_SOLVES.clear()
        SOLVERS.clear()
        fast_plans = []
        for s, e in moves:
            dt, p, why = plan(m, s, e)
            times.append(dt)
            fast_plans.append(p)
            if p is None:
                kept[why[:60]] += 1
                continue
            SOLVERS.update(solutions_by_solver())
        print(f"{name}: {len(moves)} rapids, plan_rapid CPU median {statistics.median(times)*1e3:.1f} ms, "
              f"p95 {pct(times, 0.95)*1e3:.1f} ms, worst {max(times)*1e3:.1f} ms "
              f"(goal: median <= 50, p95 <= 200); kept G00: {sum(kept.values())}")
        n_oe = OE_SOLVES["OE"]
        print(f"   NLP fallbacks: {dict(FALLBACKS)} (OT searches and OE solves that the fast "
              f"paths could not certify); OE solves {n_oe}, "
              f"{FALLBACKS['OE'] / max(n_oe, 1):.1%} of them by the NLP")
        print(f"   solvers of the planned axes (OT and OE solutions): {dict(SOLVERS)}")
        for why, k in kept.most_common():
            print(f"   kept G00 {k} x {why}")
        # the same rapids, every n-th, with the NLP only
        pmsm_fast.ENABLED = False
        t_fast, t_nlp, d_ot, d_oe, d_drive = [], [], [], [], []
        try:
            for k in range(0, len(moves), args.every):
                if fast_plans[k] is None:
                    continue
                dt, ref, _ = plan(m, *moves[k])
                if ref is None:
                    continue
                t_fast.append(times[k])
                t_nlp.append(dt)
                pf = fast_plans[k]
                d_ot.append(pf.duration_s / ref.duration_s - 1.0)
                for a in pf.roles:
                    if pf.roles[a] == "OE":
                        gap = oe_gap(m, a, moves[k], pf)
                        if gap is not None:
                            d_oe.append(gap[0])
                            d_drive.append(gap[1])
                            if args.copper_table:
                                print(f"   copper k={k:3d} {a}: {gap[2]:6d} steps, reported "
                                      f"{gap[0]:+.3%}, drive {gap[1]:+.3%}")
        finally:
            pmsm_fast.ENABLED = True
        if t_nlp:
            print(f"   vs the NLP (today's solver) on {len(t_nlp)} of them: NLP median {statistics.median(t_nlp)*1e3:.0f} ms; "
                  f"speed-up median {statistics.median(np.array(t_nlp) / np.array(t_fast)):.1f}x, "
                  f"total {sum(t_nlp) / sum(t_fast):.1f}x")
            print(f"   OT time fast/NLP - 1: min {min(d_ot):+.3%}, median {statistics.median(d_ot):+.3%}, "
                  f"max {max(d_ot):+.3%} (goal within 0.2 %; one 0.1 ms step is more on short moves)")
            if d_oe:
                print(f"   OE copper loss fast/NLP - 1 ({len(d_oe)} axes, the NLP at the fast "
                      f"plan's horizon), reported: min {min(d_oe):+.3%}, median "
                      f"{statistics.median(d_oe):+.3%}, max {max(d_oe):+.3%}; in the drive "
                      f"simulation: min {min(d_drive):+.3%}, median {statistics.median(d_drive):+.3%}, "
                      f"max {max(d_drive):+.3%} (goal within 0.5 %)")


def oe_gap(m, a: str, move, pf) -> "tuple[float, float, int] | None":
    """Fast/NLP - 1 of axis ``a``'s OE copper loss at the fast plan's horizon: (reported, in the
    drive simulation, steps); None when the NLP fails there."""
    from energy.simulate import simulate_axis
    s, e = move
    axis = m.axes[a]
    Ts = m.sample_time_s
    tf = pf.trajectories[a]
    n = len(tf.t_s) - 1
    try:
        ref = pmsm_ocp.nlp_solve_oe(axis, (e[a] - s[a]) * axis.rad_per_mm, n, Ts)
    except PlanRejected:
        return None
    if ref.copper_loss_j <= 0:
        return None
    drive_f = simulate_axis(axis, tf, dt_s=Ts)[0].copper_loss_j
    drive_n = simulate_axis(axis, ref.trajectory, dt_s=Ts)[0].copper_loss_j
    return pf.copper_loss_j[a] / ref.copper_loss_j - 1.0, drive_f / drive_n - 1.0, n


def whole_program(m, path: Path) -> None:
    from bench_plan_rapid import program_rapids
    moves = [(s, e) for s, e in program_rapids(path) if any(abs(e[a] - s[a]) > 1e-9 for a in s)]
    clear_all()
    plan(m, {"x": 0.0, "y": 0.0, "z": 0.0}, {"x": 1.0, "y": 2.0, "z": 3.0})      # warm-up
    clear_all()
    FALLBACKS.clear()
    times, kept = [], collections.Counter()
    t0 = time.process_time()
    for s, e in moves:
        t = time.process_time()
        try:
            plan_rapid(m, s, e)
        except PlanRejected as exc:
            kept[str(exc)[:60]] += 1
        times.append(time.process_time() - t)
    total = time.process_time() - t0
    print(f"{path.name} on {m.name}: {len(moves)} G0 moves replanned in {total:.1f} s CPU "
          f"(goal < 120 s); planned {len(moves) - sum(kept.values())}, kept G00 "
          f"{sum(kept.values())}; per plan median {statistics.median(times)*1e3:.2f} ms, "
          f"worst {max(times)*1e3:.0f} ms; NLP fallbacks {dict(FALLBACKS)}")
    for why, k in kept.most_common(5):
        print(f"   kept G00 {k} x {why}")


FALLBACKS: "collections.Counter[str]" = collections.Counter()
OE_SOLVES: "collections.Counter[str]" = collections.Counter()
SOLVERS: "collections.Counter[str]" = collections.Counter()


def _counting(name: str, fn):
    def wrapped(*a, **k):
        if pmsm_fast.ENABLED:
            FALLBACKS[name] += 1
        return fn(*a, **k)
    return wrapped


pmsm_ocp.nlp_min_steps = _counting("OT", pmsm_ocp.nlp_min_steps)


def _counting_oe(fn):
    def wrapped(*a, **k):
        if pmsm_fast.ENABLED:
            OE_SOLVES["OE"] += 1
        return fn(*a, **k)
    return wrapped


pmsm_ocp.solve_oe = _counting_oe(pmsm_ocp.solve_oe)
pmsm_ocp.nlp_solve_oe = _counting("OE", pmsm_ocp.nlp_solve_oe)


if __name__ == "__main__":
    main()
