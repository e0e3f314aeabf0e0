"""One rapid as an OT/OE set (thesis 2.4, 5.4): ``plan_rapid(machine, start_mm, end_mm)``.

Every moving axis's own minimum time is computed by the solver of its motor kind
(``planner.solver.solver_for``: ``planner.dc_solver`` for DC, ``planner.pmsm_ocp`` for PMSM, one
interface, ``planner.solver.MotorSolver``). The axis that needs the most steps moves optimal-time (OT); every other moving axis
moves optimal-energy (OE) over the same number of steps; still axes stand (holding current against
gravity) on the same grid. All trajectories start at ``t = 0`` and share one grid of
``machine.sample_time_s``.

Safety checks run on every plan (not only in tests); a failure raises :class:`PlanRejected` with a
readable reason, and ``planner.replan`` keeps the conventional G00:

* every axis ends exactly on its target (within 1e-6 mm, then snapped), at rest;
* current and voltage within the motor's limits at every sample (DC: ``|i| ≤ I_max``,
  ``|v| ≤ V_max``; PMSM: current vector ``≤ I_max``, voltage vector ``≤ 2/3·V_dc``, the SVPWM
  hexagon's corner — the solver enforces its own tighter polygon), within a relative 1e-6;
* speed and acceleration (per step, as the trajectories record it) within the axis's configured
  ``rapid_mm_min`` / ``accel_mm_s2`` at every sample, where the machine file sets them;
* every axis moves monotonically, so the tool path stays inside the box of the end points;
* never slower than the machine's G00 (``planner.conventional.rapid_trajectories``), with no
  exception for the executable G00 (``[controller] g00_reference = "executable"``, every preset
  but ``thesis-dc``): it is a move of the same zero-order-hold model within the same limits
  (``planner.conventional_zoh``), and the OT horizon is the fewest such steps. The thesis's
  reference (``g00_reference = "thesis"``) keeps two exceptions, stated in the check text: it
  needs more voltage or current than the motor has (thesis (5.8)'s ``V = V_max/λ`` with
  ``A = λ I_max/J`` asks for ``R·I_max + V_max`` at the end of the acceleration), and a
  continuous-time profile up to one step shorter than the OT horizon is a time no sampled drive
  can execute.

Solutions are cached by (axis, |distance| rounded to 1e-9 rad, direction when the axis is not
symmetric, N, role): programs repeat the same move lengths, and a backward move of a symmetric axis
is the mirror image of the forward one. A move is solved for its key's rounded distance, so a
cached answer does not depend on which move solved it first; ``planner.plan_cache`` keeps them on
disk across processes when enabled.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict
from typing import Mapping

import numpy as np

from planner import plan_cache
from planner.errors import PlanRejected, Reason
from planner.machine import Axis, Machine
from planner.plan import AxisSolution, RapidPlan
from planner.solver import MotorSolver, solver_for
from planner.trajectory import AxisTrajectory

__all__ = ["PlanRejected", "plan_rapid", "check_plan", "clear_cache", "solutions_by_solver",
           "copper_loss_of", "path_deviation_mm"]

END_TOL_MM = 1e-6
LIMIT_RTOL = 1e-6
MONOTONE_TOL_MM = 1e-6       # sub-micron: rounding in blended/re-simulated profiles
_EPS_MM = 1e-9
CACHE_SIZE = 512
CACHE_BYTES = 48 << 20      # the solution cache's trajectories: a bound on memory, whatever the
                            # move lengths (512 two-second moves at 10 kHz would be ~600 MB)
MAX_PLAN_STEPS = 600_000   # 60 s at 10 kHz: ~40 MB of trajectory per axis
ESTIMATE_SLACK_STEPS = 3    # exact search for axes within the solvers' ESTIMATE_REL_ERROR and
                            # this many steps of the slowest estimate


# ---------------------------------------------------------------------------------------------
# Cache (shared by threads: every access under one lock; the solves run outside it)
# ---------------------------------------------------------------------------------------------

_steps_cache: "OrderedDict[tuple, int]" = OrderedDict()
_estimate_cache: "OrderedDict[tuple, int]" = OrderedDict()
_solution_cache: "OrderedDict[tuple, AxisSolution]" = OrderedDict()
_cache_lock = threading.Lock()


def clear_cache() -> None:
    with _cache_lock:
        _steps_cache.clear()
        _estimate_cache.clear()
        _solution_cache.clear()
        _cache_bytes[0] = 0


def solutions_by_solver() -> "Counter[str]":
    """How many cached axis solutions each solver produced (the benchmarks report it)."""
    with _cache_lock:
        return Counter(sol.solver for sol in _solution_cache.values())


def _symmetric(axis: Axis) -> bool:
    """A backward move is the mirror of a forward one unless gravity pulls one way."""
    return axis.gravity_torque_n_m == 0.0


def _key(axis: Axis, distance_rad: float, Ts: float, *rest) -> "tuple[tuple, float]":
    """Cache key and the sign that maps the cached (canonical) solution to this move."""
    sgn = -1.0 if distance_rad < 0 else 1.0
    canon = 1.0 if _symmetric(axis) else sgn
    return (axis, float(Ts), round(abs(distance_rad), 9), canon) + rest, (sgn if canon > 0 else 1.0)


def _lookup(cache: OrderedDict, key):
    with _cache_lock:
        hit = cache.get(key)
        if hit is not None:
            cache.move_to_end(key)
        return hit


def _solution_bytes(sol: AxisSolution) -> int:
    tr = sol.trajectory
    return sum(a.nbytes for a in (tr.t_s, tr.theta_rad, tr.omega_rad_s, tr.alpha_rad_s2,
                                  tr.current_a, tr.voltage_v, tr.position_mm, tr.speed_mm_s,
                                  tr.current_d_a, tr.voltage_d_v) if a is not None)


_cache_bytes = [0]      # the solution cache's trajectory bytes (under _cache_lock)


def _remember(cache: OrderedDict, key, value):
    solutions = cache is _solution_cache
    with _cache_lock:
        if solutions:
            old = cache.get(key)
            _cache_bytes[0] += _solution_bytes(value) - (_solution_bytes(old) if old is not None
                                                         else 0)
        cache[key] = value
        cache.move_to_end(key)
        while len(cache) > CACHE_SIZE or (solutions and len(cache) > 1
                                          and _cache_bytes[0] > CACHE_BYTES):
            _, dropped = cache.popitem(last=False)
            if solutions:
                _cache_bytes[0] -= _solution_bytes(dropped)


def _min_steps(solver: MotorSolver, axis: Axis, distance_rad: float, Ts: float) -> int:
    key, _ = _key(axis, distance_rad, Ts, solver)
    hit = _lookup(_steps_cache, key)
    if hit is None:
        hit = plan_cache.lookup(key)                  # the on-disk store, when enabled
        if hit is None:
            canon_d = key[2] * key[3]  # the key's own distance: a cached value depends on its key only
            hit = int(solver.min_steps(axis, canon_d, Ts))
            plan_cache.store(key, hit)
        _remember(_steps_cache, key, hit)
    return hit


def _estimated_steps(solver: MotorSolver, axis: Axis, distance_rad: float, Ts: float) -> int:
    """``solver.estimate_steps`` for the key's rounded distance, cached like :func:`_min_steps`
    (in memory only): it ranks the axes of every plan, a repeated move need not pay for it."""
    key, _ = _key(axis, distance_rad, Ts, solver)
    hit = _lookup(_estimate_cache, key)
    if hit is None:
        hit = int(solver.estimate_steps(axis, key[2] * key[3], Ts))
        _remember(_estimate_cache, key, hit)
    return hit


def _mirror(traj: AxisTrajectory, sgn: float) -> AxisTrajectory:
    def f(a):
        return None if a is None else (a * sgn if sgn < 0 else a.copy())
    return AxisTrajectory(t_s=traj.t_s.copy(), theta_rad=f(traj.theta_rad),
                          omega_rad_s=f(traj.omega_rad_s), alpha_rad_s2=f(traj.alpha_rad_s2),
                          current_a=f(traj.current_a), voltage_v=f(traj.voltage_v),
                          position_mm=f(traj.position_mm), speed_mm_s=f(traj.speed_mm_s),
                          current_d_a=None if traj.current_d_a is None else traj.current_d_a.copy(),
                          voltage_d_v=None if traj.voltage_d_v is None else traj.voltage_d_v.copy())


def _solution(solver: MotorSolver, axis: Axis, distance_rad: float, Ts: float, role: str,
              n_steps: int) -> "tuple[AxisSolution, bool]":
    """(solution for this move with angles from 0, cache hit?)."""
    key, sgn = _key(axis, distance_rad, Ts, solver, role, n_steps if role == "OE" else None)
    sol = _lookup(_solution_cache, key)
    if sol is None:
        sol = plan_cache.lookup(key)                  # the on-disk store, when enabled
        if sol is not None:
            _remember(_solution_cache, key, sol)
    hit = sol is not None
    if sol is None:
        canon_d = key[2] * key[3]
        try:
            if role == "OT":
                sol = solver.solve_ot(axis, canon_d, Ts)
            else:
                sol = solver.solve_oe(axis, canon_d, n_steps, Ts)
        except PlanRejected:
            raise
        except Exception as exc:          # a solver failure keeps the conventional G00
            raise PlanRejected(f"axis {axis.name}: {role} solve failed: {exc}",
                               Reason.SOLVE_FAILED) from exc
        plan_cache.store(key, sol)
        _remember(_solution_cache, key, sol)
    traj = _mirror(sol.trajectory, sgn)
    return AxisSolution(role=sol.role, n_steps=sol.n_steps, trajectory=traj,
                        copper_loss_j=sol.copper_loss_j, solver=sol.solver + ("+cache" if hit else ""),
                        solve_time_s=0.0 if hit else sol.solve_time_s), hit


# ---------------------------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------------------------

def _limits(axis: Axis) -> "tuple[float, float]":
    m = axis.motor
    if m.kind == "dc":
        return m.I_max_a, m.V_max_v
    return m.I_max_a, m.V_dc_v * 2.0 / 3.0


def _magnitudes(tr: AxisTrajectory) -> "tuple[np.ndarray, np.ndarray]":
    i, v = np.abs(tr.current_a), np.abs(tr.voltage_v)
    if tr.current_d_a is not None:
        i = np.hypot(tr.current_a, tr.current_d_a)
    if tr.voltage_d_v is not None:
        v = np.hypot(tr.voltage_v, tr.voltage_d_v)
    return i, v


def copper_loss_of(axis: Axis, tr: AxisTrajectory, Ts: float) -> float:
    """∫ R i² dt (DC) or (3/2) R ∫ (i_d² + i_q²) dt (PMSM, amplitude-invariant dq), trapezoidal."""
    i2 = tr.current_a ** 2
    factor = 1.0
    if axis.motor.kind == "pmsm":
        factor = 1.5
        if tr.current_d_a is not None:
            i2 = i2 + tr.current_d_a ** 2
    if len(i2) < 2:
        return 0.0
    return float(factor * axis.motor.R_ohm * Ts * (i2.sum() - 0.5 * (i2[0] + i2[-1])))


def path_deviation_mm(trajs: Mapping[str, AxisTrajectory], start: Mapping[str, float],
                      end: Mapping[str, float]) -> float:
    """Largest distance of the sampled tool path from the straight line between the end points
    (over the moving axes; rotary axes count their degrees as mm)."""
    names = [n for n in trajs if abs(end[n] - start[n]) > _EPS_MM]
    if len(names) < 2:
        return 0.0
    P = np.column_stack([trajs[n].position_mm - start[n] for n in names])
    d = np.array([end[n] - start[n] for n in names])
    e = d / np.linalg.norm(d)
    along = P @ e
    perp = P - along[:, None] * e[None, :]
    return float(np.sqrt((perp ** 2).sum(axis=1)).max())


def _reference_excess(machine: Machine, conv: Mapping[str, AxisTrajectory]) -> str:
    """Why the G00 reference cannot be followed ('' if it stays within every limit)."""
    worst = ""
    for name, tr in conv.items():
        axis = machine.axes[name]
        I, V = _limits(axis)
        i, v = _magnitudes(tr)
        if len(v) and v.max() > V * (1 + LIMIT_RTOL):
            worst = f"axis {name} needs {v.max():.3g} V > {V:.3g} V"
            break
        if len(i) and i.max() > I * (1 + LIMIT_RTOL):
            worst = f"axis {name} needs {i.max():.3g} A > {I:.3g} A"
            break
    return worst


def _check_rated_speed(machine: Machine, plan: RapidPlan) -> bool:
    """Raise PlanRejected where a motor turns faster than its data sheet's maximum speed
    (``max_speed_rpm``); whether any moving axis has one."""
    rated = False
    for name, tr in plan.trajectories.items():
        rpm = getattr(machine.axes[name].motor, "max_speed_rpm", None)
        if rpm is None:
            continue
        rated = True
        w = np.abs(tr.omega_rad_s) * 60.0 / (2.0 * np.pi)
        if w.max() > rpm * (1 + LIMIT_RTOL) + 1e-9:
            k = int(w.argmax())
            raise PlanRejected(f"axis {name} motor turns at {w[k]:.1f} rpm, above its maximum "
                               f"{rpm:g} rpm, at t = {tr.t_s[k]:.4f} s", Reason.AXIS_LIMIT)
    return rated


def check_plan(machine: Machine, plan: RapidPlan, conventional: Mapping[str, AxisTrajectory]
               ) -> "list[str]":
    """Run the safety checks; return their descriptions, raise PlanRejected on the first failure.
    Snaps the last sample of each axis exactly onto its target (after checking it is within
    END_TOL_MM)."""
    checks = []
    start, end = plan.start_mm, plan.end_mm
    n = {len(tr.t_s) for tr in plan.trajectories.values()}
    if len(n) != 1:
        raise PlanRejected(f"axes are on different time grids ({sorted(n)} samples)",
                           Reason.SOLVE_FAILED)
    checks.append("one time grid")
    worst_end = 0.0
    for name, tr in plan.trajectories.items():
        err = abs(tr.position_mm[-1] - end[name])
        worst_end = max(worst_end, err)
        if not err <= END_TOL_MM:
            raise PlanRejected(f"axis {name} ends at {tr.position_mm[-1]:.6f} mm, not on its "
                               f"target {end[name]:.6f} mm", Reason.OFF_TARGET)
        if abs(tr.speed_mm_s[-1]) > 1e-6:
            raise PlanRejected(f"axis {name} does not end at rest ({tr.speed_mm_s[-1]:.3g} mm/s)",
                               Reason.OFF_TARGET)
        tr.position_mm[-1] = end[name]
        tr.theta_rad[-1] = end[name] * machine.axes[name].rad_per_mm
    checks.append(f"ends on target (worst {worst_end:.1e} mm before snapping)")
    for name, tr in plan.trajectories.items():
        axis = machine.axes[name]
        I, V = _limits(axis)
        i, v = _magnitudes(tr)
        if i.max() > I * (1 + LIMIT_RTOL) + 1e-9:
            k = int(i.argmax())
            raise PlanRejected(f"axis {name} current {i[k]:.4f} A exceeds {I:g} A at "
                               f"t = {tr.t_s[k]:.4f} s", Reason.CURRENT_LIMIT, value=float(i[k]),
                               limit=I)
        if v.max() > V * (1 + LIMIT_RTOL) + 1e-9:
            k = int(v.argmax())
            raise PlanRejected(f"axis {name} voltage {v[k]:.4f} V exceeds {V:g} V at "
                               f"t = {tr.t_s[k]:.4f} s", Reason.VOLTAGE_LIMIT, value=float(v[k]),
                               limit=V)
    checks.append("current and voltage within limits at every sample")
    configured = False
    for name, tr in plan.trajectories.items():
        axis = machine.axes[name]
        if axis.rapid_mm_min is not None:
            configured = True
            v_max = axis.rapid_mm_min / 60.0
            v = np.abs(tr.speed_mm_s)
            if v.max() > v_max * (1 + LIMIT_RTOL) + 1e-9:
                k = int(v.argmax())
                raise PlanRejected(f"axis {name} speed {v[k]:.4f} mm/s exceeds its configured "
                                   f"{v_max:g} mm/s at t = {tr.t_s[k]:.4f} s",
                                   Reason.AXIS_LIMIT)
        if axis.accel_mm_s2 is not None:
            configured = True
            a = np.abs(tr.alpha_rad_s2) / axis.rad_per_mm
            if a.max() > axis.accel_mm_s2 * (1 + LIMIT_RTOL) + 1e-9:
                k = int(a.argmax())
                raise PlanRejected(f"axis {name} acceleration {a[k]:.4f} mm/s² exceeds its "
                                   f"configured {axis.accel_mm_s2:g} mm/s² at t = "
                                   f"{tr.t_s[k]:.4f} s", Reason.AXIS_LIMIT)
    if configured:
        checks.append("speed and acceleration within the configured axis limits at every sample")
    if _check_rated_speed(machine, plan):
        checks.append("motor speeds within their rated maximum at every sample")
    for name, tr in plan.trajectories.items():
        d = end[name] - start[name]
        steps = np.diff(tr.position_mm)
        if abs(d) <= _EPS_MM:
            if np.max(np.abs(tr.position_mm - start[name])) > MONOTONE_TOL_MM:
                raise PlanRejected(f"still axis {name} moves", Reason.NOT_MONOTONE)
            continue
        back = -(np.sign(d) * steps).min() if len(steps) else 0.0
        if back > MONOTONE_TOL_MM:
            raise PlanRejected(f"axis {name} reverses by {back:.2e} mm: the path would leave the "
                               f"box of the end points", Reason.NOT_MONOTONE, value=float(back))
    checks.append("monotone motion: path inside the end-point box")
    if plan.duration_s <= plan.conventional_duration_s + 1e-12:
        checks.append(f"duration {plan.duration_s:.4f} s <= G00 {plan.conventional_duration_s:.4f} s")
    else:
        # only the thesis's (5.8) reference has an exception: it breaks the limits itself, and as
        # a continuous-time profile a zero-order-hold drive (the OT horizon is the fewest such
        # steps) may need up to one more step to follow it. The executable G00 is a move of the
        # ZOH model within the same limits (planner.conventional_zoh): OT is never longer.
        why = ""
        if machine.controller.g00_reference == "thesis":
            why = _reference_excess(machine, conventional)
            if not why and (plan.duration_s
                            <= plan.conventional_duration_s + machine.sample_time_s + 1e-12):
                why = (f"it is within one {machine.sample_time_s * 1e3:g} ms planning step, "
                       f"shorter than any zero-order-hold drive can move")
        if not why:
            raise PlanRejected(f"slower than G00: {plan.duration_s:.4f} s > "
                               f"{plan.conventional_duration_s:.4f} s", Reason.SLOWER_THAN_G00,
                               value=(plan.duration_s - plan.conventional_duration_s) * 1e3)
        checks.append(f"duration {plan.duration_s:.4f} s > G00 reference "
                      f"{plan.conventional_duration_s:.4f} s, but that reference cannot be followed "
                      f"({why}); OT is the minimum time within the limits, so no executable G00 is "
                      f"faster")
    return checks


# ---------------------------------------------------------------------------------------------
# plan_rapid
# ---------------------------------------------------------------------------------------------

def plan_rapid(machine: Machine, start_mm: Mapping[str, float], end_mm: Mapping[str, float], *,
               solvers: "Mapping[str, MotorSolver] | None" = None) -> RapidPlan:
    """Replan one rapid from ``start_mm`` to ``end_mm`` (lower-case axis name -> mm; an axis in
    only one of them, or in neither, does not move) as an OT/OE set. Raises PlanRejected.
    ``solvers`` (motor kind -> solver) replaces the registry's solver of a kind."""
    from planner.conventional import rapid_trajectories
    from planner.inverse_dynamics import standing_trajectory

    t0 = time.perf_counter()
    Ts = machine.sample_time_s
    names = [n for n in machine.axes if n in start_mm or n in end_mm]
    start = {n: float(start_mm.get(n, end_mm.get(n, 0.0))) for n in names}
    end = {n: float(end_mm.get(n, start[n])) for n in names}
    moving = [n for n in names if abs(end[n] - start[n]) > _EPS_MM]
    roles = {n: "still" for n in machine.axes}
    if not moving:
        raise PlanRejected("nothing moves", Reason.ZERO_LENGTH)
    dist = {n: (end[n] - start[n]) * machine.axes[n].rad_per_mm for n in moving}
    try:
        # exact minimum-time searches only for the axes that may be the slowest: an axis left out
        # that were slower could not reach in N steps, and its OE solve would fail
        solver = {n: solver_for(machine.axes[n], solvers) for n in moving}
        est = {n: _estimated_steps(solver[n], machine.axes[n], dist[n], Ts) for n in moving}
        top = max(est.values())
        if top > MAX_PLAN_STEPS:
            # a typo like X10000000 must not cost minutes and gigabytes: refuse before sampling
            slow = max(est, key=est.get)
            raise PlanRejected(f"axis {slow} needs about {top * Ts:.4g} s for this rapid, more "
                               f"than the {MAX_PLAN_STEPS * Ts:g} s ({MAX_PLAN_STEPS} steps) a "
                               f"replanned rapid may take; check the move's length",
                               Reason.TOO_LONG)
        margin = max(solver[n].ESTIMATE_REL_ERROR for n in moving)
        steps = {n: _min_steps(solver[n], machine.axes[n], dist[n], Ts) for n in moving
                 if est[n] >= top * (1.0 - margin) - ESTIMATE_SLACK_STEPS}
    except PlanRejected:
        raise
    except Exception as exc:
        raise PlanRejected(f"minimum-time search failed: {exc}", Reason.SOLVE_FAILED) from exc
    conv_T, conv = rapid_trajectories(machine, start_mm, end_mm)
    ot = max(steps, key=lambda n: (steps[n], abs(dist[n])))
    N = steps[ot]
    sols = {ot: _solution(solver[ot], machine.axes[ot], dist[ot], Ts, "OT", N)[0]}
    if sols[ot].n_steps != N:
        raise PlanRejected(f"axis {ot}: OT solution has {sols[ot].n_steps} steps, expected {N}",
                           Reason.SOLVE_FAILED)
    for n in moving:
        if n != ot:
            sols[n] = _solution(solver[n], machine.axes[n], dist[n], Ts, "OE", N)[0]
    trajs: "dict[str, AxisTrajectory]" = {}
    copper: "dict[str, float]" = {}
    for n in names:
        axis = machine.axes[n]
        if n in sols:
            roles[n] = sols[n].role
            tr = sols[n].trajectory
            if len(tr.t_s) != N + 1:
                raise PlanRejected(f"axis {n}: {len(tr.t_s)} samples, expected {N + 1}",
                                   Reason.SOLVE_FAILED)
            off_rad = start[n] * axis.rad_per_mm
            tr.theta_rad = tr.theta_rad + off_rad
            tr.position_mm = tr.position_mm + start[n]
            trajs[n] = tr
            copper[n] = sols[n].copper_loss_j
        else:
            trajs[n] = standing_trajectory(axis, Ts, start[n], N)
            copper[n] = copper_loss_of(axis, trajs[n], Ts)
    plan = RapidPlan(start_mm=start, end_mm=end, duration_s=N * Ts, roles=roles,
                     trajectories=trajs, copper_loss_j=copper, conventional_duration_s=conv_T)
    plan.checks = check_plan(machine, plan, conv)
    plan.max_path_deviation_mm = path_deviation_mm(trajs, start, end)
    plan.solve_time_s = time.perf_counter() - t0
    return plan
