"""Conventional profiles: how the machine moves each segment today (the "original program").

- G00 (:func:`rapid_trajectories`), ``[controller] g00_reference = "thesis"``: trapezoidal velocity
  (thesis 5.2, Fig. 5.7) with the limits of (5.8), ``V = V_max/λ`` and ``A = λ·I_max/J``, less
  what the static, gravity and viscous torques need, and the axis's ``rapid_mm_min`` /
  ``accel_mm_s2``. ``"executable"``: the current-slew-limited S-curve within (5.9) and those
  limits (:func:`axis_limits`) as a move of the drive's zero-order-hold model
  (:mod:`planner.conventional_zoh`), so the drive follows it exactly and OT is never slower.
  ``machine.g00_mode == "independent"``: every axis runs its own profile and stops when done
  (Fanuc's "dogleg", the thesis's G00); ``"linear"``: straight-line interpolation with the path
  speed/acceleration limited by the slowest axis (LinuxCNC, grbl).
- G01 and arcs (:func:`segment_trajectories`): a trapezoid along the path at the programmed feed,
  the path acceleration limited by the slowest axis (arcs: half of it tangential and a centripetal
  speed limit ``v ≤ √(A/2 · r)``, as LinuxCNC's planner does).
- Every block ends with an exact stop (``[controller] kind = "exact-stop"``, G61 behaviour);
  :mod:`planner.controller` plans lookahead and blending between blocks for the other kinds.
- Dwell: the axes stand for its duration; tool change: they stand for ``machine.tool_change_time_s``.
- Repeated relative moves reuse one computed profile (:func:`segment_trajectories`'s cache): the
  time, speed, current and voltage arrays of a move may be shared with other segments and are
  read-only; positions are always the segment's own.
- The reference voltage includes ``L·di/dt`` of the trapezoid's current steps (a one-sample spike
  of ``L·ΔI/(2·Ts)``): an infinite-jerk profile really asks for it; the closed loop rounds it off.
  The executable G00's voltage is the one the ZOH model holds over each step.

All axes of a segment share one grid of ``machine.sample_time_s``: ``n + 1`` samples with
``n = ceil(T/Ts)`` (the executable G00: ``+ 2``), so a returned duration is ``n·Ts`` (the
continuous profile's time rounded up to the grid; the last sample is exactly the commanded end
point, at rest).
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from gcode.motion import AXES, PLANE_AXES, Arc, Dwell, Feed, Rapid, ToolChange
from planner.compiled import Tiered
from planner.errors import MachineError
from planner.inverse_dynamics import (axis_trajectories, standing_still, standing_trajectory,
                                      torque_constant_n_m_a)
from planner.machine import Axis, Machine
from planner.trapezoid import trapezoid_phases, trapezoid_time_s
from planner import trajectory
from planner.trajectory import AxisTrajectory, WindowedTrajectory, WindowSource

_EPS_MM = 1e-9


@dataclass(frozen=True, slots=True)
class AxisLimits:
    """An axis's G00 limits, motor side and axis side; ``ramp_s`` is the time the current takes to
    slew from rest to the acceleration current (0: the thesis's trapezoid, a current step)."""
    speed_rad_s: float
    accel_rad_s2: float
    speed_mm_s: float
    accel_mm_s2: float
    ramp_s: float = 0.0


def no_feed_error(machine: Machine, segment) -> MachineError:
    """The error of a feed or arc ``segment`` with no feed rate (a lenient dialect read a G1
    before any F word as F0): it cannot be moved, and what the user does about it."""
    what = "arc" if isinstance(segment, Arc) else "feed move"
    text = (f"line {segment.line}: {what} with feed {segment.feed_mm_min:g} mm/min: no F word "
            "before it; add one (LinuxCNC, grbl (error:22) and Fanuc (alarm PS0011) refuse it too)"
            if segment.feed_mm_min == 0 else
            f"line {segment.line}: {what} with feed {segment.feed_mm_min:g} mm/min")
    return MachineError(text, source=machine.source or machine.name)


def _cruise_speed_rad_s(axis: Axis) -> float:
    """Highest steady speed with the voltage limit while the motor carries the current that holds
    the static + gravity + viscous torque: (5.8)'s V_max/λ
    less the resistive drop (the same in both directions: one rapid rate per axis, as a CNC's
    machine parameters have)."""
    m = axis.motor
    T0 = axis.static_torque_n_m + abs(axis.gravity_torque_n_m)
    kt = torque_constant_n_m_a(axis)
    if m.kind == "dc":
        # v = R i + λ ω with i = (T0 + B ω)/λ
        return (m.V_max_v - m.R_ohm * T0 / kt) / (m.lambda_v_s_rad + m.R_ohm * m.B_n_m_s_rad / kt)
    # PMSM with i_d = 0: (ω_e L i)² + (R i + ω_e λ)² = V_max², i = (T0 + B ω)/kt; fixed point in ω.
    pp, lam, L, R, V = m.pole_pairs, m.lambda_v_s_rad, m.L_h, m.R_ohm, m.V_max_v
    w = V / (pp * lam)
    for _ in range(20):
        i = (T0 + m.B_n_m_s_rad * w) / kt
        a = (L * i) ** 2 + lam ** 2
        b = 2.0 * R * i * lam
        c = (R * i) ** 2 - V ** 2
        w_new = (-b + math.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a) / pp
        if abs(w_new - w) <= 1e-12 * abs(w):
            break
        w = w_new
    return w_new


def _voltage_bounds(axis: Axis, current_a: float) -> "tuple[float, float, float, float]":
    """(V, k_emf, k_brake, ω_cap): the drive's usable q-axis voltage at |i| <= ``current_a`` with
    ``i_d = 0`` and speed ω >= 0 (mechanical rad/s): ``R i + L di/dt + k_emf·ω <= V`` and
    ``−(R i + L di/dt) + k_brake·ω <= V``, ``ω <= ω_cap``. DC: ``V_max``, ``λ``, ``−λ``, no cap.
    PMSM: the solver's voltage hexagon (thesis 6.36, inside the circle and the check's
    2/3·V_dc), whose slanted sides ``±v_q + c1·|v_d| <= V_max`` with ``v_d = −ω_e L i_q`` charge the
    speed ``(p/2)(c1 L I ± λ)``, its flat side ``|v_d| <= −v_d,min`` caps it."""
    m = axis.motor
    if m.kind == "dc":
        return m.V_max_v, m.lambda_v_s_rad, -m.lambda_v_s_rad, math.inf
    from planner.pmsm_model import params_of, voltage_hexagon
    A, b = voltage_hexagon(params_of(axis))
    c1, vd_cap, pp = -A[2, 0], b[0], m.pole_pairs
    cross = c1 * m.L_h * current_a
    return (m.V_max_v, pp * (m.lambda_v_s_rad + cross), pp * (cross - m.lambda_v_s_rad),
            vd_cap / (pp * m.L_h * current_a))


@functools.lru_cache(maxsize=256)
def axis_limits(axis: Axis, reference: str = "thesis") -> AxisLimits:
    """The G00 limits of this axis.

    ``reference = "thesis"``: the trapezoid of thesis (5.8), or the axis's overrides where it sets
    them; ``A = (k_t·I_max − T_static − |T_gravity| − B·V)/J``, the acceleration the peak current
    gives at top speed against the worst-case load (so it holds in every direction and phase), and
    ``V`` the steady speed the voltage allows. Its accelerations end beyond the voltage limit (the
    current I_max at speed V needs ``R·I_max`` more than the supply has) and its current steps
    need an infinite ``L·di/dt``.

    ``reference = "executable"``: a jerk-limited G00 the drive's own voltage can follow (thesis
    (5.9) with the inductance): the current slews at ``s = H/(2L)``, ``H = V − R·I`` the voltage
    left at full current, in the ramp time ``ramp_s``; ``V`` is the speed at which the rest of the
    voltage still drives the acceleration current (DC: ``(V_max − R·I − L·s)/λ`` at the start of a
    current ramp; PMSM: on the solver's voltage hexagon, :func:`_voltage_bounds`), ``A`` as above.
    Half of ``H`` for the slew keeps the reversal of a short move (the current falls at ``2s``)
    and every other phase inside ``±V`` (see :func:`_executable_limits`); the axis's
    ``rapid_mm_min`` / ``accel_mm_s2`` and a PMSM's ``max_speed_rpm`` lower them further
    (configured limits, never raise them).
    (A PMSM whose hexagon side charges braking speed, ``c1·L·I > λ``, keeps less for the slew.)
    :func:`rapid_trajectories` runs it as a ZOH move; the blended controller plans its G0
    trapezoids with ``speed``/``accel`` (``ramp_s`` unused there).
    """
    rad_per_mm = axis.rad_per_mm
    if reference == "executable":
        V, A, ramp = _executable_limits(axis)
        return AxisLimits(V, A, V / rad_per_mm, A / rad_per_mm, ramp)
    m = axis.motor
    V = (axis.rapid_mm_min / 60.0 * rad_per_mm if axis.rapid_mm_min is not None
         else _cruise_speed_rad_s(axis))
    if axis.accel_mm_s2 is not None:
        A = axis.accel_mm_s2 * rad_per_mm
    else:
        A = (torque_constant_n_m_a(axis) * m.I_max_a - axis.static_torque_n_m
             - abs(axis.gravity_torque_n_m) - m.B_n_m_s_rad * V) / axis.J_total_kg_m2
    _usable(axis, V, A)
    return AxisLimits(V, A, V / rad_per_mm, A / rad_per_mm)


def _usable(axis: Axis, V: float, A: float) -> None:
    if not (V > 0 and A > 0):
        raise MachineError(f"no usable G00 limits (V = {V:g} rad/s, A = {A:g} rad/s²): the load "
                           f"torques leave the motor nothing to move with", field=f"axes.{axis.name}")


def _executable_limits(axis: Axis) -> "tuple[float, float, float]":
    """(V rad/s, A rad/s², ramp s) of the executable G00 (:func:`axis_limits`).

    The profile is the trapezoid (V, A) averaged over a window of ``ramp`` (:func:`scurve_samples`),
    so its acceleration, and with it ``J·α/k_t``, ramps linearly over ``ramp``; the current
    ``i = (J α + B ω + T_static + |T_gravity|)/k_t`` stays within ``I`` and, with ``H = V_max −
    R·I``, the voltage within ``±V_max``: rising current ``R·I + L·s + k·ω_ramp <= V_max`` at the
    start (``ω <= A·ramp/2`` there), ``R·I + k·ω <= V_max`` at full current (``ω < V``), falling
    current at up to ``2s`` (a short move's reversal) ``R·I + 2L·s + k_brake·V <= V_max``
    (:func:`_voltage_bounds`)."""
    from planner.pmsm_model import speed_cap_rad_s
    m = axis.motor
    rad_per_mm = axis.rad_per_mm
    kt = torque_constant_n_m_a(axis)
    J = axis.J_total_kg_m2
    T0 = axis.static_torque_n_m + abs(axis.gravity_torque_n_m)
    # the acceleration current: I_max, unless the supply cannot drive it through R with a third of
    # its voltage (then a third for R·i, the rest for the slew and the speed) -- but at least twice
    # what holds the load, while R·i leaves a tenth of the supply (a weak supply against gravity)
    current = min(m.I_max_a, m.V_max_v / (3.0 * m.R_ohm))
    if current < 2.0 * T0 / kt:
        current = min(m.I_max_a, 2.0 * T0 / kt, 0.9 * m.V_max_v / m.R_ohm)
    Vmax, k_emf, k_brake, w_cap = _voltage_bounds(axis, current)
    H = Vmax - m.R_ohm * current
    V = min(H / k_emf, w_cap)                          # R·I + k·ω <= V_max at full current
    V = min(V, speed_cap_rad_s(axis))      # rapid_mm_min and a PMSM's max_speed_rpm, as OT's
    # L·s: the current falling at 2s at speed up to V, R·I + 2L·s + k_brake·V <= V_max
    slew_v = 0.5 * (H - max(k_brake, 0.0) * V)
    A = (kt * current - T0 - m.B_n_m_s_rad * V) / J
    if axis.accel_mm_s2 is not None:
        A = min(A, axis.accel_mm_s2 * rad_per_mm)
    _usable(axis, V, A)
    ramp = m.L_h * (J * A / kt) / slew_v               # ΔI / s
    # the speed reached by the end of the first current ramp uses the other half of H
    if k_emf * A * ramp / 2.0 > H - slew_v:
        # weaken the acceleration until it fits: k·A·(L J A/(kt slew))/2 <= H − slew
        A = math.sqrt((H - slew_v) * 2.0 * kt * slew_v / (k_emf * m.L_h * J))
        ramp = m.L_h * (J * A / kt) / slew_v
    return V, A, ramp


def machine_axis_limits(machine: Machine, axis: Axis) -> AxisLimits:
    """:func:`axis_limits` with the machine's G00 reference (``[controller] g00_reference``)."""
    # by the axis's identity first: hashing the frozen Axis (and its motor) for axis_limits's
    # cache costs more than the rest of the lookup, several times per segment
    reference = machine.controller.g00_reference
    return _by_identity(_LIMITS, (axis,), lambda: axis_limits(axis, reference), reference)


_LIMITS: "dict[tuple, tuple]" = {}


def _by_identity(cache: dict, objs: tuple, make, tag=None):
    """``make()`` for the objects ``objs`` (and ``tag``), remembered by their identities: the
    entry holds the objects, which keeps their ids unique; at most 256 entries."""
    key = (tag, *map(id, objs))
    hit = cache.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], objs)):
        return hit[1]
    value = make()
    if len(cache) >= 256:
        cache.clear()
    cache[key] = (objs, value)
    return value


def trapezoid_samples(t: np.ndarray, distance: float, speed: float, accel: float
                      ) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
    """Position, speed and acceleration of the rest-to-rest trapezoid over ``distance`` (>= 0) at
    times ``t`` (constant at the end after it finishes). Vectorised."""
    if distance <= 0.0:
        z = np.zeros_like(t)
        return z, z.copy(), z.copy()
    if distance >= speed * speed / accel:
        t1 = speed / accel
        vpk = speed
        T = distance / speed + t1
    else:
        t1 = math.sqrt(distance / accel)
        vpk = accel * t1
        T = 2.0 * t1
    # one compiled pass (every feed move of a program comes through here)
    s, v, a = np.empty_like(t), np.empty_like(t), np.empty_like(t)
    _compiled()[1].trapezoid_fill(t, float(distance), float(t1), float(T), float(accel), float(vpk),
                                  s, v, a)
    return s, v, a


def scurve_time_s(distance: float, speed: float, accel: float, ramp_s: float) -> float:
    """Rest-to-rest time of :func:`scurve_samples`: the trapezoid's plus ``ramp_s``."""
    return trapezoid_time_s(distance, speed, accel) + (ramp_s if distance > 0.0 else 0.0)


def scurve_samples(t: np.ndarray, distance: float, speed: float, accel: float, ramp_s: float
                   ) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
    """The trapezoid (``distance``, ``speed``, ``accel``) averaged over a sliding window of
    ``ramp_s``: same distance, peak speed and acceleration no higher, the acceleration ramping
    linearly (jerk ``accel/ramp_s``, twice that where a short move's acceleration reverses); it
    ends ``ramp_s`` after the trapezoid. ``ramp_s = 0`` is the trapezoid itself. Vectorised, on an
    increasing grid ``t``."""
    if ramp_s <= 0.0 or distance <= 0.0:
        return trapezoid_samples(t, distance, speed, accel)
    s1, v1, _ = trapezoid_samples(t, distance, speed, accel)
    s0, v0, _ = trapezoid_samples(t - ramp_s, distance, speed, accel)
    early = t < ramp_s                                  # the trapezoid is at rest before 0
    s0 = np.where(early, 0.0, s0)
    v0 = np.where(early, 0.0, v0)
    return scurve_positions(t, distance, speed, accel, ramp_s), (s1 - s0) / ramp_s, (v1 - v0) / ramp_s


def scurve_positions(t: np.ndarray, distance: float, speed: float, accel: float, ramp_s: float
                     ) -> np.ndarray:
    """The positions of :func:`scurve_samples` alone, on the grid ``t = k·Ts`` (compiled:
    :func:`planner.conventional_zoh.scurve_kernel`)."""
    if ramp_s <= 0.0 or distance <= 0.0:
        return trapezoid_samples(t, distance, speed, accel)[0]
    from planner.conventional_zoh import scurve_kernel
    out = np.empty(len(t))
    Ts = float(t[1] - t[0]) if len(t) > 1 else 1.0
    t1, T0 = trapezoid_phases(float(distance), float(speed), float(accel))
    scurve_kernel(len(t) - 1, Ts, float(distance), float(accel), t1, T0, float(ramp_s), out)
    return out


def _steps(duration_s: float, Ts: float) -> int:
    return max(int(math.ceil(duration_s / Ts - 1e-9)), 1) if duration_s > 0.0 else 0


def _grid(n: int, Ts: float) -> np.ndarray:
    return np.arange(n + 1, dtype=float) * Ts


def axes_of(machine: Machine, start_mm: Mapping[str, float], end_mm: Mapping[str, float],
             what: str) -> "list[tuple[Axis, float, float]]":
    """(axis, start, end) for the machine axes named in either pose; a moving axis the machine does
    not have is an error, a still one is ignored (poses always carry A/B/C)."""
    out = []
    for name in AXES:
        if name not in start_mm and name not in end_mm:
            continue
        s = float(start_mm.get(name, end_mm.get(name)))
        e = float(end_mm.get(name, s))
        if name not in machine.axes:
            if abs(e - s) > _EPS_MM:
                raise MachineError(f"{what} moves axis {name} ({s:g} -> {e:g}), which this machine "
                                   f"does not have (axes: {', '.join(machine.axes)})",
                                   source=machine.source or machine.name, axis=name)
            continue
        out.append((machine.axes[name], s, e))
    return out


def moving_axes(moving: "list[tuple[Axis, float, float]]", Ts: float, delta_mm: np.ndarray,
                 speed_mm_s: np.ndarray, accel_mm_s2: np.ndarray, snap_end: bool = True
                 ) -> "dict[str, AxisTrajectory]":
    """Trajectories of the moving axes from their axis-side position offsets / speeds /
    accelerations (2-D: one row per axis in ``moving``, mm, mm/s, mm/s²); each last sample is
    exactly the axis's commanded end (not start + (end − start)) — unless ``snap_end`` is False
    (a window of a segment that ends later)."""
    axes = [a for a, _, _ in moving]
    pos = np.asarray([s for _, s, _ in moving], dtype=float)[:, None] + delta_mm
    if snap_end:
        pos[:, -1] = [e for _, _, e in moving]
    k = np.asarray([a.rad_per_mm for a in axes])[:, None]
    trajs = axis_trajectories(axes, Ts, pos * k, speed_mm_s * k, accel_mm_s2 * k, pos)
    return {a.name: tr for a, tr in zip(axes, trajs)}


def with_standing(axes, moved: "dict[str, AxisTrajectory]", Ts: float, n: int
                   ) -> "dict[str, AxisTrajectory]":
    """All axes of the segment in machine order: the moved ones, the others standing."""
    return {axis.name: moved[axis.name] if axis.name in moved else standing_trajectory(axis, Ts, s, n)
            for axis, s, _ in axes}


def straight_trajectories(axes, moving, Ts: float, delta_mm: np.ndarray, speed_mm_s: np.ndarray,
                          accel_mm_s2: np.ndarray, snap_end: bool = True
                          ) -> "dict[str, AxisTrajectory]":
    """``with_standing(axes, moving_axes(moving, Ts, delta_mm, speed_mm_s, accel_mm_s2, snap_end),
    Ts, n)`` of a move whose every moving row changes (a line, or a profile per axis, from rest:
    not an arc, whose in-plane axes count as moving), the inverse dynamics of all axes in one
    compiled pass (:func:`planner.controller_kernels.build_segments`, the same formulas in the
    same order: the same values bit for bit). ``moving`` is a sublist of ``axes``; the other
    arguments 2-D (a row per moving axis) or sequences of their rows. The first
    ``STRAIGHT_COMPILED_AFTER`` moves of a process take the numpy path itself (see
    :class:`planner.compiled.Tiered`)."""
    return _STRAIGHT(axes, moving, Ts, delta_mm, speed_mm_s, accel_mm_s2, snap_end)


def _straight_numpy(axes, moving, Ts, delta_mm, speed_mm_s, accel_mm_s2, snap_end):
    delta_mm, speed_mm_s, accel_mm_s2 = (np.asarray(x, dtype=float)
                                         for x in (delta_mm, speed_mm_s, accel_mm_s2))
    return with_standing(axes, moving_axes(moving, Ts, delta_mm, speed_mm_s, accel_mm_s2, snap_end),
                         Ts, delta_mm.shape[1] - 1)


def _straight_compiled(axes, moving, Ts, delta_mm, speed_mm_s, accel_mm_s2, snap_end):
    ck = _compiled()[0]
    n_axes, m = len(axes), len(delta_mm[0])
    pose = np.zeros((3, n_axes, m))
    pos, vel, acc = pose
    j = 0
    rows = []
    for q, (axis, s, e) in enumerate(axes):
        if j < len(moving) and moving[j][0] is axis:
            # start + offset, the end snapped (moving_axes)
            np.add(s, delta_mm[j], out=pos[q])
            if snap_end:
                pos[q, -1] = e
            vel[q] = speed_mm_s[j]
            acc[q] = accel_mm_s2[j]
            rows.append(q)
            j += 1
        else:
            pos[q] = s                       # standing
    out = np.empty((8, n_axes, m))
    # eps 0: a row stands where it is constant and at rest, so exactly the axes not in ``moving``
    ck.build_segments(pose, _ZERO_INDEX, np.array([m - 1], dtype=np.int64), _NO_EDGE, False,
                      _constants(axes), Ts, 0.0, _NO_ROWS, out, _ABSENT)
    theta, omega, alpha, cur, volt, pos_mm, speed, volt_d = out
    # the kernel's moving positions are ``first + (p − first)``: p itself where the first sample
    # is +0.0 (a canonical move); from elsewhere, the rows as moving_axes makes them
    for q in rows:
        if pos[q, 0] != 0.0 or math.copysign(1.0, pos[q, 0]) < 0.0:
            pos_mm[q] = pos[q]
            np.multiply(pos[q], axes[q][0].rad_per_mm, out=theta[q])
    t = np.arange(m, dtype=float) * Ts
    trajs = {}
    for q, (axis, _, _) in enumerate(axes):
        pmsm = axis.motor.kind == "pmsm"
        trajs[axis.name] = AxisTrajectory(t, theta[q], omega[q], alpha[q], cur[q], volt[q],
                                          pos_mm[q], speed[q], np.zeros(m) if pmsm else None,
                                          volt_d[q] if pmsm else None)
    return trajs


_ZERO_INDEX = np.zeros(1, dtype=np.int64)
_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_EDGE = np.zeros((3, len(AXES)))             # (read only with patch_first)
_ABSENT = np.zeros(1, dtype=np.bool_)           # the kernel's verdict, not read here
_CONSTANTS: "dict[tuple, tuple]" = {}


def _constants(axes) -> np.ndarray:
    """:func:`planner.controller_kernels.axis_constants` of the segment's axes (row ``q`` of the
    kernel's inputs for ``axes[q]``), looked up by the axes' identities (hashing frozen Axis
    objects costs more than building a segment's rows)."""
    objs = tuple(a for a, _, _ in axes)
    return _by_identity(_CONSTANTS, objs, lambda: _compiled()[0].axis_constants(
        [(a, q) for q, a in enumerate(objs)]))


_COMPILED: "tuple | None" = None

#: straight moves made with numpy before build_segments is compiled for them (~1.2 s to compile,
#: tens of µs saved a move): a short program's first audit does not wait for it
STRAIGHT_COMPILED_AFTER = 5000
_STRAIGHT = Tiered(_straight_numpy, _straight_compiled, STRAIGHT_COMPILED_AFTER)


def _compiled() -> tuple:
    """(``planner.controller_kernels``, ``planner.conventional_zoh``), the modules of compiled
    loops, imported on first use (they load numba, which importing this module must not) and then
    kept: an import statement in a function costs more than a short segment's bookkeeping."""
    global _COMPILED
    if _COMPILED is None:
        from planner import controller_kernels, conventional_zoh
        _COMPILED = (controller_kernels, conventional_zoh)
    return _COMPILED


def rapid_trajectories(machine: Machine, start_mm: Mapping[str, float], end_mm: Mapping[str, float],
                       *, what: str = "the rapid") -> "tuple[float, dict[str, AxisTrajectory]]":
    """How the machine executes a G00 from ``start_mm`` to ``end_mm`` (axis name -> mm; an axis in
    only one of them does not move): ``(duration_s, {axis: AxisTrajectory})`` on one grid of
    ``machine.sample_time_s``, every axis named in the poses included (still ones standing).
    ``duration_s`` is the longest axis's time rounded up to the grid; ``(0.0, {})`` if nothing moves.
    """
    Ts = machine.sample_time_s
    axes = axes_of(machine, start_mm, end_mm, what)
    moving = [(a, s, e) for a, s, e in axes if abs(e - s) > _EPS_MM]
    if not moving:
        return 0.0, {}
    if machine.g00_mode == "linear":
        delta = np.array([e - s for _, s, e in moving])
        return _linear_path(machine, axes, delta, moving, feed_mm_s=math.inf)
    limits = {a.name: machine_axis_limits(machine, a) for a, _, _ in moving}
    if _executable(machine):
        zoh = [_zoh_path([(a, 1.0 if e > s else -1.0)], abs(e - s), limits[a.name].speed_mm_s,
                         limits[a.name].accel_mm_s2, limits[a.name].ramp_s, Ts)[0]
               for a, s, e in moving]
        n = max(len(inputs) for _, inputs in zoh)
        return n * Ts, with_standing(axes, {a.name: _zoh_trajectory(a, s, e, *mv, Ts, n)
                                            for (a, s, e), mv in zip(moving, zoh)}, Ts, n)
    times = [scurve_time_s(abs(e - s), limits[a.name].speed_mm_s, limits[a.name].accel_mm_s2,
                           limits[a.name].ramp_s) for a, s, e in moving]
    n = _steps(max(times), Ts)
    t = _grid(n, Ts)
    rows = []
    for axis, s, e in moving:
        lim = limits[axis.name]
        sign = 1.0 if e > s else -1.0
        pos, vel, acc = scurve_samples(t, abs(e - s), lim.speed_mm_s, lim.accel_mm_s2, lim.ramp_s)
        rows.append((sign * pos, sign * vel, sign * acc))
    return n * Ts, straight_trajectories(axes, moving, Ts, *zip(*rows))


def _executable(machine: Machine) -> bool:
    """Whether the machine's G00 is the executable one: ZOH moves (:mod:`planner.conventional_zoh`)."""
    return machine.controller.g00_reference == "executable"


def _zoh_path(shares: "list[tuple[Axis, float]]", length: float, speed: float, accel: float,
              ramp_s: float, Ts: float) -> "list[tuple[np.ndarray, np.ndarray]]":
    """(states, inputs) per axis of the executable G00 as ZOH moves
    (:func:`planner.conventional_zoh.zoh_move`) of one S-curve over ``length`` (axis units), each
    axis moving ``share`` of it (±1 for an axis on its own, the direction cosine on a straight
    line). Where a move's samples would leave a limit (the taps' smoothing of a profile that
    touches one), the acceleration is lowered until none does."""
    from planner.conventional_zoh import excess, zoh_move
    for _ in range(ZOH_RETRIES):
        m = _steps(scurve_time_s(length, speed, accel, ramp_s), Ts)
        s = scurve_positions(_grid(m, Ts), length, speed, accel, ramp_s)
        moves = [zoh_move(axis, share * axis.rad_per_mm * s, Ts) for axis, share in shares]
        over = max(excess(axis, *mv, Ts) for (axis, _), mv in zip(shares, moves))
        if over <= 1.0 + LIMIT_SLACK:
            return moves
        # the acceleration's current and voltage scale with it (and the ramp, ΔI/slew, too)
        accel, ramp_s = accel / over * 0.999, ramp_s / over * 0.999
    raise MachineError(f"no executable G00 of {length:g} mm within the drive's limits found",
                       field=f"axes.{shares[0][0].name}")


#: how far a sample of the ZOH G00 may touch a limit, relative: the round-off of its positions'
#: second differences (a per-step acceleration at a configured limit comes out within ~3e-9 of
#: it), below the solvers' own feasibility tolerance (1e-7)
LIMIT_SLACK = 1e-8
ZOH_RETRIES = 8


def _zoh_trajectory(axis: Axis, start_mm: float, end_mm: float, states: np.ndarray,
                    inputs: np.ndarray, Ts: float, n: int) -> AxisTrajectory:
    """AxisTrajectory of a ZOH move (:func:`planner.conventional_zoh.zoh_move`: rows i, ω, θ
    relative to ``start_mm``; inputs held over each step, the last repeated), at rest after its
    end up to ``n`` steps; the last sample is exactly ``end_mm``. The acceleration is each step's
    ``Δω/Ts`` (what the solvers' configured limit bounds)."""
    i, w, th = states
    k = len(inputs)
    if k < n:
        i, w, th = (np.concatenate([x, np.full(n - k, x[-1])]) for x in (i, w, th))
    v = np.empty(n + 1)
    v[:k] = inputs
    v[k:] = axis.motor.R_ohm * i[-1]
    alpha = np.zeros(n + 1)
    np.subtract(w[1:], w[:-1], out=alpha[:-1])
    alpha *= 1.0 / Ts
    mm_per_rad = axis.mm_per_rev / (2.0 * math.pi)
    position = start_mm + th * mm_per_rad
    position[-1] = end_mm
    tr = AxisTrajectory(np.arange(n + 1, dtype=float) * Ts, th + start_mm * axis.rad_per_mm, w,
                        alpha, i, v, position, w * mm_per_rad)
    tr.theta_rad[-1] = end_mm * axis.rad_per_mm
    if axis.motor.kind == "pmsm":
        from planner.conventional_zoh import d_voltage
        tr.current_d_a = np.zeros(n + 1)
        tr.voltage_d_v = d_voltage(axis, i, w)
    return tr


def path_limits(machine: Machine, feed_mm_s: float) -> "tuple[float, float]":
    """Path speed and acceleration caps before the axes' own: the feed (``inf`` for G00) and the
    controller's trajectory limits (``[controller] max_linear_*``)."""
    c = machine.controller
    v = feed_mm_s if c.max_linear_velocity_mm_s is None else min(feed_mm_s, c.max_linear_velocity_mm_s)
    a = math.inf if c.max_linear_accel_mm_s2 is None else c.max_linear_accel_mm_s2
    return v, a


def _linear_path(machine: Machine, axes, delta: np.ndarray, moving, *, feed_mm_s: float
                 ) -> "tuple[float, dict[str, AxisTrajectory]]":
    """:func:`_linear_profile`, whole."""
    out = _linear_profile(machine, axes, delta, moving, feed_mm_s=feed_mm_s)
    return out if isinstance(out, tuple) else out.whole()


def _linear_profile(machine: Machine, axes, delta: np.ndarray, moving, *, feed_mm_s: float
                    ) -> "_Profile | tuple[float, dict[str, AxisTrajectory]]":
    """Straight-line interpolation: one trapezoid along the path (length in the mm/deg space of the
    moving axes), its speed and acceleration limited by the slowest axis and by ``feed_mm_s``."""
    Ts = machine.sample_time_s
    length = float(np.linalg.norm(delta))
    u = delta / length
    v_path, a_path = path_limits(machine, feed_mm_s)
    lims = [machine_axis_limits(machine, axis) for axis, _, _ in moving]
    for lim, ui in zip(lims, u):
        if abs(ui) > 0:
            v_path = min(v_path, lim.speed_mm_s / abs(ui))
            a_path = min(a_path, lim.accel_mm_s2 / abs(ui))
    # G00's current ramps (executable reference): each axis's acceleration u_i·a_path no faster
    # than its own ramp allows for its own acceleration limit
    ramp = 0.0 if math.isfinite(feed_mm_s) else max(
        lim.ramp_s * abs(ui) * a_path / lim.accel_mm_s2 for lim, ui in zip(lims, u))
    if not math.isfinite(feed_mm_s) and _executable(machine):
        zoh = _zoh_path([(axis, ui) for (axis, _, _), ui in zip(moving, u)], length, v_path,
                        a_path, ramp, Ts)
        n = len(zoh[0][1])
        return n * Ts, with_standing(axes, {axis.name: _zoh_trajectory(axis, s, e, *mv, Ts, n)
                                            for (axis, s, e), mv in zip(moving, zoh)}, Ts, n)
    n = _steps(scurve_time_s(length, v_path, a_path, ramp), Ts)
    uc = u[:, None]

    def evaluate(t: np.ndarray, last: bool) -> "dict[str, AxisTrajectory]":
        s, v, a = scurve_samples(t, length, v_path, a_path, ramp)
        return straight_trajectories(axes, moving, Ts, uc * s, uc * v, uc * a, snap_end=last)
    # the S-curve's positions are computed from t = 0 (compiled): only a trapezoid in windows
    return _Profile(n, Ts, evaluate, windowed=ramp <= 0.0)


@dataclass(frozen=True, slots=True)
class ArcGeometry:
    """A programmed arc/helix as a function of its path length ``s`` (mm, 0..``length_mm``): the
    in-plane axes ``i``, ``j`` follow the circle, the radius blended linearly from start to end
    radius (as LinuxCNC tolerates a small mismatch), the other axes move linearly in ``s``."""
    i: int
    j: int
    center: np.ndarray             # pose (6)
    start: np.ndarray              # pose (6)
    r0_mm: float
    dr_ds: float
    a0_rad: float
    dphi_ds: float                 # rad/mm
    lin: np.ndarray                # d(pose)/ds of the off-plane axes (zeros at i, j)
    length_mm: float
    planar_mm: float               # the in-plane part of the length
    radius_mm: float               # mean radius

    def eval(self, s) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
        """Pose (6 × n), its first and second derivatives with respect to ``s`` at lengths ``s``."""
        s = np.asarray(s, dtype=float)
        phi = self.a0_rad + self.dphi_ds * s
        r = self.r0_mm + self.dr_ds * s
        c, sn = np.cos(phi), np.sin(phi)
        pos = self.start[:, None] + self.lin[:, None] * s
        d1 = np.repeat(self.lin[:, None], s.size, axis=1)
        d2 = np.zeros_like(pos)
        i, j, k, q = self.i, self.j, self.dphi_ds, self.dr_ds
        pos[i] = self.center[i] + r * c
        pos[j] = self.center[j] + r * sn
        d1[i] = q * c - r * k * sn
        d1[j] = q * sn + r * k * c
        d2[i] = -2 * q * k * sn - r * k * k * c
        d2[j] = 2 * q * k * c - r * k * k * sn
        return pos, d1, d2

    def tangent(self, s: float) -> np.ndarray:
        """The unit tangent at length ``s``."""
        d1 = self.eval(np.array([s]))[1][:, 0]
        return d1 / max(float(np.linalg.norm(d1)), 1e-300)


def arc_geometry(seg: Arc) -> "ArcGeometry | None":
    """The geometry of an arc segment, ``None`` if it has no length."""
    i, j = PLANE_AXES[seg.plane]
    start = np.asarray(seg.start, dtype=float)
    end = np.asarray(seg.end, dtype=float)
    center = np.asarray(seg.center, dtype=float)
    r0 = math.hypot(start[i] - center[i], start[j] - center[j])
    r1 = math.hypot(end[i] - center[i], end[j] - center[j])
    sweep = seg.sweep_rad
    planar = 0.5 * (r0 + r1) * abs(sweep)
    lin = end - start
    lin[i] = lin[j] = 0.0
    length = math.sqrt(planar ** 2 + float(lin @ lin))
    if length <= _EPS_MM:
        return None
    return ArcGeometry(i, j, center, start, r0, (r1 - r0) / length,
                       math.atan2(start[j] - center[j], start[i] - center[i]), sweep / length,
                       lin / length, length, planar, max(0.5 * (r0 + r1), 1e-12))


def _arc_profile(machine: Machine, seg: Arc) -> "_Profile | tuple[float, dict[str, AxisTrajectory]]":
    """An arc/helix at its feed (:class:`ArcGeometry`), exact stop at both ends."""
    Ts = machine.sample_time_s
    geom = arc_geometry(seg)
    if geom is None:
        return 0.0, {}
    i, j = geom.i, geom.j
    length = geom.length_mm
    start = dict(zip(AXES, seg.start))
    end = dict(zip(AXES, seg.end))
    axes = axes_of(machine, start, end, f"the arc at line {seg.line}")
    names = {a.name for a, _, _ in axes}
    # Path limits: the programmed feed; each in-plane axis can reach the full path speed; linear
    # components scale with their share; half the slowest in-plane acceleration goes tangential and
    # the centripetal acceleration v²/r is held to the other half.
    v_path, a_plane = path_limits(machine, seg.feed_mm_min / 60.0)
    for name in (AXES[i], AXES[j]):
        if name in names:
            lim = machine_axis_limits(machine, machine.axes[name])
            v_path = min(v_path, lim.speed_mm_s)
            a_plane = min(a_plane, lim.accel_mm_s2)
    a_path = 0.5 * a_plane
    if math.isfinite(a_plane) and geom.planar_mm > _EPS_MM:   # (a zero-radius "arc" is a line)
        v_path = min(v_path, math.sqrt(0.5 * a_plane * geom.radius_mm))
    for k in range(len(AXES)):
        name = AXES[k]
        if k not in (i, j) and name in names and abs(geom.lin[k]) * length > _EPS_MM:
            lim = machine_axis_limits(machine, machine.axes[name])
            share = abs(geom.lin[k])
            v_path = min(v_path, lim.speed_mm_s / share)
            a_path = min(a_path, lim.accel_mm_s2 / share)
    if not math.isfinite(a_path):
        a_path = 1e9
    n = _steps(trapezoid_time_s(length, v_path, a_path), Ts)
    moving = [(axis, st, en) for axis, st, en in axes
              if AXES.index(axis.name) in (i, j) or abs(en - st) > _EPS_MM]
    rows = [AXES.index(axis.name) for axis, _, _ in moving]
    starts = np.asarray([st for _, st, _ in moving])[:, None]

    def evaluate(t: np.ndarray, last: bool) -> "dict[str, AxisTrajectory]":
        if not moving:
            return with_standing(axes, {}, Ts, len(t) - 1)
        s, v, a = trapezoid_samples(t, length, v_path, a_path)
        pos, d1, d2 = geom.eval(s)
        delta = pos[rows] - starts
        return with_standing(axes, moving_axes(moving, Ts, delta, d1[rows] * v,
                                               d2[rows] * (v * v) + d1[rows] * a, snap_end=last),
                             Ts, len(t) - 1)
    return _Profile(n, Ts, evaluate)


def _standing(machine: Machine, position, duration_s: float) -> "tuple[float, dict[str, AxisTrajectory]]":
    n = _steps(duration_s, machine.sample_time_s)
    if n == 0:
        return 0.0, {}
    pose = dict(zip(AXES, position))
    # held by constants, not samples: the simulator treats a stand-still in closed form
    return n * machine.sample_time_s, {name: standing_still(axis, machine.sample_time_s, pose[name], n)
                                       for name, axis in machine.axes.items()}


# --- reuse across segments ------------------------------------------------------------------------
# CAM programs repeat the same relative moves (every hole's helix, every raster line): a move's
# profile depends only on its displacement (and feed, and an arc's centre offset), not on where it
# starts. The profile is computed for the move's canonical form, its relative geometry rounded to
# KEY_DECIMALS (1e-9 mm: below any program's resolution, above the float noise of subtracting two
# program coordinates) and started at the origin; the cache is keyed by exactly that form, so a
# hit is what a miss computes, whatever came before. The segment's positions are the canonical
# offsets added to its start, the last sample snapped exactly onto its end. Cached arrays are shared
# between segments and read-only; only the positions (and angles) are fresh arrays. Only short
# moves are kept (per-call overhead dominates them; a long move's cost is its samples), and the
# cache holds at most CACHE_AXIS_SAMPLES samples in all (~8 float64 arrays each: ~32 MB, a tenth of
# an audit's memory goal; a program's repetitions are mostly near each other, which LRU keeps).
_CACHE: "OrderedDict[tuple, tuple]" = OrderedDict()
CACHE_MAX_STEPS = 5000
CACHE_AXIS_SAMPLES = 500_000
KEY_DECIMALS = 9
_cached_samples = 0
_ORIGIN = (0.0,) * len(AXES)


def clear_cache() -> None:
    global _cached_samples
    _CACHE.clear()
    _cached_samples = 0


def _relative(pose, start) -> "tuple[float, ...]":
    # (+ 0.0: no -0.0 in a key; an axis that does not move, most of them, skips the rounding)
    return tuple(round(d, KEY_DECIMALS) + 0.0 if d else 0.0
                 for d in [p - a for p, a in zip(pose, start)])


def _move_key(machine: Machine, segment) -> "tuple | None":
    """The canonical form's key: what the profile is computed from (:func:`_canonical`)."""
    if isinstance(segment, Rapid):
        extra: tuple = ("rapid", machine.g00_mode)
    elif isinstance(segment, Feed):
        extra = ("feed", segment.feed_mm_min)
    elif isinstance(segment, Arc):
        extra = ("arc", segment.feed_mm_min, segment.plane, segment.clockwise, segment.turns,
                 _relative(segment.center, segment.start))
    else:
        return None
    return (id(machine), machine.sample_time_s, extra, _relative(segment.end, segment.start))


def _canonical(segment, key: tuple):
    """``segment`` moved to start at the origin, its end (and an arc's centre) the key's rounded
    offsets: the move whose profile the key names."""
    extra, end = key[2], key[3]
    if isinstance(segment, Arc):
        return replace(segment, start=_ORIGIN, end=end, center=extra[-1])
    return replace(segment, start=_ORIGIN, end=end)


def _freeze(trajs: "dict[str, AxisTrajectory]") -> None:
    for tr in trajs.values():
        for name in trajectory.ARRAY_FIELDS:
            arr = getattr(tr, name)
            if arr is not None:
                arr.flags.writeable = False


def _placed(machine: Machine, offsets: "dict[str, AxisTrajectory]", segment,
            snap_end: bool = True) -> "dict[str, AxisTrajectory]":
    """The canonical profile ``offsets`` (positions from the origin) at the segment's start, the
    last sample exactly on its end (``snap_end``: the window holds the segment's last sample)."""
    out = {}
    start, end, axes = segment.start, segment.end, machine.axes
    for name, tr in offsets.items():
        k = _AXIS_INDEX[name]
        pos = tr.position_mm + start[k]
        if snap_end:
            pos[-1] = end[k]
        out[name] = AxisTrajectory(tr.t_s, pos * axes[name].rad_per_mm, tr.omega_rad_s,
                                   tr.alpha_rad_s2, tr.current_a, tr.voltage_v, pos, tr.speed_mm_s,
                                   tr.current_d_a, tr.voltage_d_v)
    return out


_AXIS_INDEX = {name: k for k, name in enumerate(AXES)}


def segment_trajectories(machine: Machine, segment) -> "tuple[float, dict[str, AxisTrajectory]]":
    """The conventional ``(duration_s, {axis: AxisTrajectory})`` of any canonical segment:
    G00 as :func:`rapid_trajectories`, G01 / arcs at their feed, dwell and tool change standing,
    ``(0.0, {})`` for events without motion or duration.

    Moves are profiled in their canonical form and cached by it (see above): the returned time,
    speed, current and voltage arrays may be shared with other segments and are read-only (copy
    before changing them)."""
    key = _move_key(machine, segment)
    if key is None:
        return _segment_trajectories(machine, segment)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is machine:
        _CACHE.move_to_end(key)
        return hit[1], _placed(machine, hit[2], segment)
    try:
        canonical = _canonical(segment, key)
        profile = _profile(machine, canonical)
        if (isinstance(profile, _Profile) and profile.windowed
                and profile.n > trajectory.PIECE_STEPS):
            # a long feed or arc: sampled a window at a time, when the simulator asks
            return profile.n * profile.Ts, _windowed(machine, profile, segment)
        duration, offsets = (profile.whole() if isinstance(profile, _Profile) else
                             profile if profile is not None else
                             _segment_trajectories(machine, canonical))
    except MachineError:
        return _segment_trajectories(machine, segment)     # raises, with the program's positions
    _freeze(offsets)
    samples = sum(tr.samples for tr in offsets.values())
    if offsets and samples <= CACHE_MAX_STEPS * len(offsets):
        global _cached_samples
        _CACHE[key] = (machine, duration, offsets)
        _cached_samples += samples
        while _cached_samples > CACHE_AXIS_SAMPLES and _CACHE:
            _, (_, _, old) = _CACHE.popitem(last=False)
            _cached_samples -= sum(tr.samples for tr in old.values())
    return duration, _placed(machine, offsets, segment)


class _Profile:
    """A feed's or an arc's profile before it is sampled: ``n`` steps of ``Ts``, and
    ``evaluate(t, last)`` giving every axis at the grid times ``t`` (a stretch of ``k·Ts``; ``last``:
    it ends on the segment's last sample). Every quantity is a function of its sample's time
    except the voltage's ``L·di/dt`` (a central difference): a window is evaluated with one sample
    of margin each side, so its values are the whole segment's. ``windowed``: the profile can be
    evaluated by windows (the executable G00's S-curve is computed from t = 0)."""

    __slots__ = ("n", "Ts", "evaluate", "windowed")

    def __init__(self, n: int, Ts: float, evaluate, windowed: bool = True):
        self.n, self.Ts, self.evaluate, self.windowed = n, Ts, evaluate, windowed

    def whole(self) -> "tuple[float, dict[str, AxisTrajectory]]":
        return self.n * self.Ts, self.evaluate(_grid(self.n, self.Ts), True)

    def window(self, lo: int, hi: int) -> "dict[str, AxisTrajectory]":
        """Samples ``lo..hi`` (both included), ``t_s`` from the segment's start."""
        a, b = max(lo - 1, 0), min(hi + 1, self.n)
        t = np.arange(a, b + 1, dtype=float) * self.Ts
        out = {}
        for name, tr in self.evaluate(t, b == self.n).items():
            w = tr.window(lo - a, hi - a)
            w.t_s = t[lo - a:hi - a + 1]
            out[name] = w
        return out


def _windowed(machine: Machine, profile: _Profile, segment) -> "dict[str, WindowedTrajectory]":
    """The long ``segment``'s trajectories as windows of its canonical ``profile`` placed at its
    start (:func:`_placed`, the last window snapped onto its end), evaluated when asked for."""
    def evaluate(lo: int, hi: int) -> "dict[str, AxisTrajectory]":
        return _placed(machine, profile.window(lo, hi), segment, snap_end=hi == profile.n)
    source = WindowSource(evaluate)
    first = evaluate(0, 0)             # which axes, and which of them PMSM
    return {name: WindowedTrajectory(name, profile.n, profile.Ts, source,
                                     pmsm=tr.current_d_a is not None)
            for name, tr in first.items()}


def _profile(machine: Machine, segment) -> "_Profile | tuple[float, dict[str, AxisTrajectory]] | None":
    """A feed's or an arc's :class:`_Profile` (or its whole result when it has no profile: no
    motion, the executable G00's ZOH path); ``None`` for any other segment."""
    if isinstance(segment, Feed):
        start = dict(zip(AXES, segment.start))
        end = dict(zip(AXES, segment.end))
        axes = axes_of(machine, start, end, f"the feed move at line {segment.line}")
        moving = [(a, s, e) for a, s, e in axes if abs(e - s) > _EPS_MM]
        if not moving:
            return 0.0, {}
        if not segment.feed_mm_min > 0:
            raise no_feed_error(machine, segment)
        delta = np.array([e - s for _, s, e in moving])
        return _linear_profile(machine, axes, delta, moving, feed_mm_s=segment.feed_mm_min / 60.0)
    if isinstance(segment, Arc):
        if not segment.feed_mm_min > 0:
            raise no_feed_error(machine, segment)
        return _arc_profile(machine, segment)
    return None


def _segment_trajectories(machine: Machine, segment) -> "tuple[float, dict[str, AxisTrajectory]]":
    if isinstance(segment, Rapid):
        return rapid_trajectories(machine, dict(zip(AXES, segment.start)), dict(zip(AXES, segment.end)),
                                  what=f"the rapid at line {segment.line}")
    profile = _profile(machine, segment)
    if profile is not None:
        return profile.whole() if isinstance(profile, _Profile) else profile
    if isinstance(segment, Dwell):
        return _standing(machine, segment.position, segment.seconds)
    if isinstance(segment, ToolChange):
        return _standing(machine, segment.position, machine.tool_change_time_s)
    return 0.0, {}
