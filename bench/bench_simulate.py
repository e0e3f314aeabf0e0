"""Benchmark of the drive simulation: axis-samples per second of the compiled kernel against the
plain per-sample Python loop (``energy.reference_loop``) of the same controller, in the same run.

    .venv/bin/python bench/bench_simulate.py [--seconds 60]
        [--program FILE [--machine M] [--full] [--program-only]]

Prints, for a DC (thesis-dc motor) and a PMSM (thesis lab motor) axis: the kernel's rate on one long
reference (``--seconds`` of motion per axis, 3 axes), the rate when a program is cut into short
segments (the pipeline's per-call overhead included), the Python loop's rate on a slice, the ratio,
and the largest relative difference between the two on that slice (goal: >= 10 million
axis-samples/s, identical to 1e-9). ``--program``: one audit's CPU time by stage (planning,
simulation with the kernels apart, accounting, the rest); ``--full`` beside it the audit without
the simulation shortcuts and the largest relative difference of their summaries.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from energy.pipeline import BATCH_SAMPLES  # noqa: E402
from energy.simulate import simulate_axis, simulate_axis_batch  # noqa: E402
from planner.trajectory import AxisTrajectory  # noqa: E402
from bench_shortcuts import summary_numbers  # noqa: E402
from simulate_refs import DT, dc_axis, dc_reference, pmsm_axis, pmsm_reference  # noqa: E402


def long_reference(make, axis, seconds: float) -> AxisTrajectory:
    """Back-to-back quintic moves of alternating direction, ``seconds`` long."""
    parts, theta, t_total = [], 0.0, 0.0
    sign = 1.0
    while t_total < seconds:
        ref = make(axis, sign * 30.0, 0.5)
        ref.theta_rad = ref.theta_rad + theta
        ref.position_mm = ref.position_mm + theta * axis.mm_per_rev / (2 * math.pi)
        theta = float(ref.theta_rad[-1])
        parts.append(ref if not parts else _tail(ref))
        t_total += ref.duration_s
        sign = -sign
    fields = ("theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a", "voltage_v", "position_mm",
              "speed_mm_s")
    cat = {f: np.concatenate([getattr(p, f) for p in parts]) for f in fields}
    n = len(cat["theta_rad"])
    extra = {}
    if parts[0].current_d_a is not None:
        extra = {f: np.concatenate([getattr(p, f) for p in parts]) for f in ("current_d_a",
                                                                              "voltage_d_v")}
    return AxisTrajectory(t_s=np.arange(n) * DT, **cat, **extra)


def _tail(ref: AxisTrajectory) -> AxisTrajectory:
    kw = {f: getattr(ref, f)[1:] for f in ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2",
                                            "current_a", "voltage_v", "position_mm", "speed_mm_s")}
    if ref.current_d_a is not None:
        kw["current_d_a"] = ref.current_d_a[1:]
        kw["voltage_d_v"] = ref.voltage_d_v[1:]
    return AxisTrajectory(**kw)


def sliced(ref: AxisTrajectory, a: int, b: int) -> AxisTrajectory:
    kw = {f: getattr(ref, f)[a:b] for f in ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2",
                                             "current_a", "voltage_v", "position_mm", "speed_mm_s")}
    if ref.current_d_a is not None:
        kw["current_d_a"] = ref.current_d_a[a:b]
        kw["voltage_d_v"] = ref.voltage_d_v[a:b]
    kw["t_s"] = kw["t_s"] - kw["t_s"][0]
    return AxisTrajectory(**kw)


def best_of(fn, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(label, axis, make, seconds, python_samples, segment_samples):
    ref = long_reference(make, axis, seconds)
    n = ref.samples
    simulate_axis(axis, sliced(ref, 0, 100), dt_s=DT)               # compile / load the cache
    t_kernel = best_of(lambda: [simulate_axis(axis, ref, dt_s=DT) for _ in range(3)]) / 3
    rate_kernel = n / t_kernel

    def segmented():
        state = None
        for a in range(0, n - 1, segment_samples):
            _, state = simulate_axis(axis, sliced(ref, a, min(a + segment_samples, n - 1) + 1),
                                     state, dt_s=DT)
    t_seg = best_of(segmented, repeat=2)
    rate_seg = n / t_seg

    short = [sliced(ref, a, min(a + 200, n - 1) + 1) for a in range(0, n - 1, 200)]
    per_batch = max(1, BATCH_SAMPLES // 200)

    def batched():
        state = None
        for b in range(0, len(short), per_batch):
            _, state = simulate_axis_batch(axis, short[b:b + per_batch], state, dt_s=DT)
    t_batch = best_of(batched, repeat=2)
    rate_batch = sum(r.samples for r in short) / t_batch

    part = sliced(ref, 0, python_samples + 1)
    t_py = best_of(lambda: simulate_axis(axis, part, dt_s=DT, engine="python"), repeat=1)
    rate_py = python_samples / t_py
    k, _ = simulate_axis(axis, part, dt_s=DT)
    p, _ = simulate_axis(axis, part, dt_s=DT, engine="python")
    diff = 0.0
    for f in ("position_mm", "speed_mm_s", "current_a", "voltage_v", "energy_j"):
        x, y = getattr(k, f), getattr(p, f)
        diff = max(diff, float(np.max(np.abs(x - y)) / max(np.max(np.abs(y)), 1e-300)))
    print(f"{label}: {n:,} samples/axis")
    print(f"  kernel, one reference      : {rate_kernel / 1e6:8.1f} M axis-samples/s")
    print(f"  kernel, {segment_samples}-sample segments : {rate_seg / 1e6:8.1f} M axis-samples/s "
          f"(Python call overhead included)")
    print(f"  200-sample segs, batched   : {rate_batch / 1e6:8.1f} M axis-samples/s "
          f"(simulate_axis_batch per {BATCH_SAMPLES:,} samples, as the pipeline)")
    print(f"  plain Python loop          : {rate_py / 1e6:8.3f} M axis-samples/s "
          f"({python_samples:,} samples)")
    print(f"  ratio kernel / Python      : {rate_kernel / rate_py:8.0f}x   "
          f"(2000-sample calls: {rate_seg / rate_py:.0f}x, batched: {rate_batch / rate_py:.0f}x)")
    print(f"  max relative difference    : {diff:.1e}  (goal <= 1e-9)")
    print(f"  1 h of a 3-axis program    : {3 * 36e6 / rate_kernel:6.1f} s kernel, "
          f"{3 * 36e6 / rate_py / 3600:6.1f} h Python")


def _timed(owner, name: str, spent: dict, key: str, samples_arg: "int | None" = None):
    """Wrap ``owner.name`` to add its CPU time to ``spent[key]`` (and, for a kernel, the
    axis-samples it simulated to ``spent[key + ' samples']``); returns the original."""
    inner = getattr(owner, name)

    def run(*a, **k):
        t0 = time.process_time()
        try:
            return inner(*a, **k)
        finally:
            spent[key] = spent.get(key, 0.0) + time.process_time() - t0
            if samples_arg is not None:
                spent[key + " samples"] = spent.get(key + " samples", 0) + int(a[samples_arg][-1])
    setattr(owner, name, run)
    return inner


def bench_program(path: str, machine: str, full: bool = False) -> None:
    """The whole audit of one program, by CPU time: planning (interpreter, classification,
    ``plan_rapid``, the controller's references: the ``planner.replan.replan`` stream),
    simulation (``energy.simulate``'s batches and long segments; the drive kernels' share and
    axis-samples apart), the accounts' rows, and the rest (the pipeline's own work, the
    whole-program check, the summary). ``full``: the same audit with the simulation shortcuts off
    (``SimulationOptions``), and the largest relative difference of the summary's figures."""
    import importlib
    from energy import accounts, kernels, pipeline
    from energy.simulate import standing_trajectory
    from planner import load_machine
    replan_module = importlib.import_module("planner.replan")   # (planner.replan: the function)
    m = load_machine(machine)
    for ax in m.axes.values():          # load the compiled kernels before timing
        simulate_axis_batch(ax, [standing_trajectory(ax, 0.0, 10, m.sample_time_s)],
                            dt_s=m.sample_time_s)
    options = [("shortcuts", pipeline.SimulationOptions())]
    if full:
        options.append(("full", pipeline.SimulationOptions(
            share_versions=False, standing_closed_form=False, cruise_closed_form=False)))
    summaries = {}
    for label, sim_opts in options:
        spent: dict = {}
        saved = [(kernels, "dc_kernel_batch", _timed(kernels, "dc_kernel_batch", spent,
                                                     "kernels", 4)),
                 (kernels, "pmsm_kernel_batch", _timed(kernels, "pmsm_kernel_batch", spent,
                                                       "kernels", 3)),
                 (pipeline, "simulate_axis_batch", _timed(pipeline, "simulate_axis_batch",
                                                          spent, "sim")),
                 (pipeline, "simulate_runs_in_pieces", _timed(
                     pipeline, "simulate_runs_in_pieces", spent, "sim")),
                 (accounts.AccountsBuilder, "add", _timed(accounts.AccountsBuilder, "add",
                                                          spent, "accounting"))]
        inner_replan = replan_module.replan

        def replan(*a, **k):
            stream = inner_replan(*a, **k)
            while True:
                t0 = time.process_time()
                try:
                    item = next(stream)
                except StopIteration:
                    return
                finally:
                    spent["planning"] = spent.get("planning", 0.0) + time.process_time() - t0
                yield item
        replan_module.replan = replan
        try:
            t0 = time.process_time()
            r = pipeline.audit(path, machine, keep_top=0, axis_accounts=False,
                               simulation=sim_opts)
            total = time.process_time() - t0
        finally:
            replan_module.replan = inner_replan
            for owner, name, inner in saved:
                setattr(owner, name, inner)
        summaries[label] = r.summary
        rest = total - sum(spent.get(k, 0.0) for k in ("planning", "sim", "accounting"))
        n = r.summary["samples_simulated"]
        print(f"audit {Path(path).name} on {machine} ({label}): {len(r.segments):,} segments, "
              f"{r.summary['cycle_time_s']['original']:.1f} s of machining, {n:,} axis-samples "
              f"accounted")
        print(f"  CPU total {total:7.1f} s: planning {spent.get('planning', 0.0):6.1f} s, "
              f"simulation {spent.get('sim', 0.0):6.1f} s (kernels "
              f"{spent.get('kernels', 0.0):.1f} s, {spent.get('kernels samples', 0):,} "
              f"axis-samples), account rows {spent.get('accounting', 0.0):5.1f} s, rest "
              f"{rest:5.1f} s", flush=True)
    if full:
        shortcuts = dict(summary_numbers(summaries["shortcuts"]))
        worst = max((abs(shortcuts[key] - value) / abs(value)
                     for key, value in summary_numbers(summaries["full"])
                     if value and key in shortcuts), default=0.0)
        print(f"  largest relative difference of the summary's figures: {worst:.1e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="motion per axis (s)")
    ap.add_argument("--program", help="also time a whole audit of this NC program")
    ap.add_argument("--machine", default="thesis-dc")
    ap.add_argument("--full", action="store_true",
                    help="with --program: also the audit without the simulation shortcuts")
    ap.add_argument("--program-only", action="store_true",
                    help="with --program: skip the kernel benchmarks")
    args = ap.parse_args(argv)
    if args.program:
        bench_program(args.program, args.machine, full=args.full)
        if args.program_only:
            return 0
    bench("DC axis (thesis-dc motor, exact ZOH)", dc_axis(B=1e-4, static=0.03, gravity=0.15),
          dc_reference, args.seconds, 50_000, 2_000)
    bench("PMSM axis (thesis lab motor, RK4)", pmsm_axis(static=0.1), pmsm_reference,
          args.seconds / 2, 20_000, 2_000)
    return 0


if __name__ == "__main__":
    sys.exit(main())
