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
from planner.conventional import rapid_trajectories
from planner.errors import PlanRejected, Reason
from planner.inverse_dynamics import standing_trajectory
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
    """(current, voltage) whose absolute values are the magnitudes: a DC axis's own arrays, a
    PMSM's dq vector lengths."""
    i, v = tr.current_a, tr.voltage_v
    if tr.current_d_a is not None:
        i = np.hypot(tr.current_a, tr.current_d_a)
    if tr.voltage_d_v is not None:
        v = np.hypot(tr.voltage_v, tr.voltage_d_v)
    return i, v


#: rows of :func:`_peaks`'s results
P_CURRENT, P_VOLTAGE, P_SPEED, P_ACCEL, P_RPM, P_MOTION = range(6)


def _peaks_py(i, v, speed, alpha, omega, position, per_mm, sgn, start, out, arg):
    """Every sample of one axis in one pass, for the checks: ``out[P_*]`` the largest of ``|i|``,
    ``|v|``, ``|speed|``, ``|alpha|/per_mm``, ``|omega|·60/(2π)`` and ``arg`` the first sample
    where it is (numpy's ``max``/``argmax``: a NaN wins, the first one); ``out[P_MOTION]``: an
    axis moving in direction ``sgn`` (±1) the largest step against it, ``−min(sgn·Δposition)``
    (0 with one sample), a still one (``sgn = 0``) its largest ``|position − start|``. The
    expressions are numpy's, so the values are the same to the bit."""
    n = len(i)
    for r in range(5):
        out[r] = -np.inf
        arg[r] = 0
    for k in range(n):
        for r in range(5):
            if r == 0:
                x = abs(i[k])
            elif r == 1:
                x = abs(v[k])
            elif r == 2:
                x = abs(speed[k])
            elif r == 3:
                x = abs(alpha[k]) / per_mm
            else:
                x = abs(omega[k]) * 60.0 / (2.0 * np.pi)
            best = out[r]
            if x > best or (x != x and best == best):
                out[r] = x
                arg[r] = k
    if sgn == 0.0:
        worst = -np.inf
        for k in range(n):
            x = abs(position[k] - start)
            if x > worst or (x != x and worst == worst):
                worst = x
        out[P_MOTION] = worst
    elif n < 2:
        out[P_MOTION] = 0.0
    else:
        low = np.inf
        for k in range(1, n):
            x = sgn * (position[k] - position[k - 1])
            if x < low or (x != x and low == low):
                low = x
        out[P_MOTION] = -low


def _peaks_numpy(i, v, speed, alpha, omega, position, per_mm, sgn, start, out, arg):
    """:func:`_peaks_py` in numpy expressions (a pass per figure, no compile)."""
    n = len(i)
    rows = (np.abs(i), np.abs(v), np.abs(speed), np.abs(alpha) / per_mm,
            np.abs(omega) * 60.0 / (2.0 * np.pi))
    for r, x in enumerate(rows):
        k = int(np.argmax(x)) if n else 0
        out[r], arg[r] = (x[k] if n else -np.inf), k
    if sgn == 0.0:
        out[P_MOTION] = np.max(np.abs(position - start)) if n else -np.inf
    else:
        out[P_MOTION] = -np.min(sgn * np.diff(position)) if n >= 2 else 0.0


#: plans checked with numpy before the one-pass loop is compiled (it saves ~0.1 ms a plan and
#: takes ~0.4 s to compile)
PEAKS_COMPILED_AFTER = 2000

try:                                   # every sample of every plan: compile it, once it pays
    from planner.compiled import Tiered, njit_cached
    _peaks_kernel = Tiered(_peaks_numpy, njit_cached()(_peaks_py), PEAKS_COMPILED_AFTER)
except ImportError:                    # pragma: no cover - numba is a runtime dependency
    _peaks_kernel = _peaks_numpy


def _peaks(axis: Axis, tr: AxisTrajectory, sgn: float = 0.0, start: float = 0.0
           ) -> "tuple[np.ndarray, np.ndarray]":
    """:func:`_peaks_py` of ``axis``'s trajectory ``tr``: (values, first sample of each)."""
    i, v = _magnitudes(tr)
    out, arg = np.empty(6), np.zeros(6, dtype=np.int64)
    _peaks_kernel(i, v, tr.speed_mm_s, tr.alpha_rad_s2, tr.omega_rad_s, tr.position_mm,
                  float(axis.rad_per_mm), float(sgn), float(start), out, arg)
    return out, arg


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
        if not len(tr.t_s):
            continue
        I, V = _limits(axis)
        peak, _ = _peaks(axis, tr)
        if peak[P_VOLTAGE] > V * (1 + LIMIT_RTOL):
            worst = f"axis {name} needs {peak[P_VOLTAGE]:.3g} V > {V:.3g} V"
            break
        if peak[P_CURRENT] > I * (1 + LIMIT_RTOL):
            worst = f"axis {name} needs {peak[P_CURRENT]:.3g} A > {I:.3g} A"
            break
    return worst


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
    # every sample of every axis once (compiled), after the snapping; then the checks in order
    peaks = {}
    for name, tr in plan.trajectories.items():
        d = end[name] - start[name]
        peaks[name] = _peaks(machine.axes[name], tr, 0.0 if abs(d) <= _EPS_MM else float(np.sign(d)),
                             start[name])
    for name, tr in plan.trajectories.items():
        I, V = _limits(machine.axes[name])
        peak, at = peaks[name]
        if peak[P_CURRENT] > I * (1 + LIMIT_RTOL) + 1e-9:
            k = int(at[P_CURRENT])
            raise PlanRejected(f"axis {name} current {peak[P_CURRENT]:.4f} A exceeds {I:g} A at "
                               f"t = {tr.t_s[k]:.4f} s", Reason.CURRENT_LIMIT,
                               value=float(peak[P_CURRENT]), limit=I)
        if peak[P_VOLTAGE] > V * (1 + LIMIT_RTOL) + 1e-9:
            k = int(at[P_VOLTAGE])
            raise PlanRejected(f"axis {name} voltage {peak[P_VOLTAGE]:.4f} V exceeds {V:g} V at "
                               f"t = {tr.t_s[k]:.4f} s", Reason.VOLTAGE_LIMIT,
                               value=float(peak[P_VOLTAGE]), limit=V)
    checks.append("current and voltage within limits at every sample")
    configured = False
    for name, tr in plan.trajectories.items():
        axis = machine.axes[name]
        peak, at = peaks[name]
        if axis.rapid_mm_min is not None:
            configured = True
            v_max = axis.rapid_mm_min / 60.0
            if peak[P_SPEED] > v_max * (1 + LIMIT_RTOL) + 1e-9:
                raise PlanRejected(f"axis {name} speed {peak[P_SPEED]:.4f} mm/s exceeds its "
                                   f"configured {v_max:g} mm/s at t = "
                                   f"{tr.t_s[int(at[P_SPEED])]:.4f} s", Reason.AXIS_LIMIT)
        if axis.accel_mm_s2 is not None:
            configured = True
            if peak[P_ACCEL] > axis.accel_mm_s2 * (1 + LIMIT_RTOL) + 1e-9:
                raise PlanRejected(f"axis {name} acceleration {peak[P_ACCEL]:.4f} mm/s² exceeds "
                                   f"its configured {axis.accel_mm_s2:g} mm/s² at t = "
                                   f"{tr.t_s[int(at[P_ACCEL])]:.4f} s", Reason.AXIS_LIMIT)
    if configured:
        checks.append("speed and acceleration within the configured axis limits at every sample")
    rated = False
    for name, tr in plan.trajectories.items():
        rpm = getattr(machine.axes[name].motor, "max_speed_rpm", None)
        if rpm is None:
            continue
        rated = True
        peak, at = peaks[name]
        if peak[P_RPM] > rpm * (1 + LIMIT_RTOL) + 1e-9:
            raise PlanRejected(f"axis {name} motor turns at {peak[P_RPM]:.1f} rpm, above its "
                               f"maximum {rpm:g} rpm, at t = {tr.t_s[int(at[P_RPM])]:.4f} s",
                               Reason.AXIS_LIMIT)
    if rated:
        checks.append("motor speeds within their rated maximum at every sample")
    for name in plan.trajectories:
        d = end[name] - start[name]
        motion = peaks[name][0][P_MOTION]
        if abs(d) <= _EPS_MM:
            if motion > MONOTONE_TOL_MM:
                raise PlanRejected(f"still axis {name} moves", Reason.NOT_MONOTONE)
            continue
        if motion > MONOTONE_TOL_MM:
            raise PlanRejected(f"axis {name} reverses by {motion:.2e} mm: the path would leave "
                               f"the box of the end points", Reason.NOT_MONOTONE,
                               value=float(motion))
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
