"""Inverse dynamics: from a sampled motion (shaft angle, and speed/acceleration if known) to the
current and voltage the axis model needs to follow it.

DC (thesis 5.5 with the static/gravity torque of 5.18)::

    i = (J α + B ω + T_static·sign(ω) + T_gravity) / λ
    v = R i + L di/dt + λ ω

PMSM (thesis 6.14, amplitude-invariant dq, the convention of :class:`planner.machine.PMSMMotor`),
driven as a conventional drive with ``i_d = 0``; ω is mechanical, ω_e = (p/2)·ω::

    i_q = (J α + B ω + T_static·sign(ω) + T_gravity) / ((3/2)(p/2) λ),   i_d = 0
    v_d = R i_d + L di_d/dt − ω_e L i_q
    v_q = R i_q + L di_q/dt + ω_e L i_d + ω_e λ

``J`` is the axis's total inertia (rotor + reflected load). ``sign(ω)`` falls back to ``sign(α)`` at
rest, so breakaway friction opposes the motion that is starting. ``di/dt`` is the second-order finite
difference of the sampled current (``numpy.gradient``): a trapezoid's current steps show up as the
voltage spike ``L·Δi/(2·Ts)`` a real drive would need to make them in one sample.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from planner.machine import Axis
from planner.trajectory import AxisTrajectory, StandingTrajectory


def torque_constant_n_m_a(axis: Axis) -> float:
    """Torque per ampere of the torque-producing current (DC: λ; PMSM: (3/2)(p/2)λ)."""
    m = axis.motor
    if m.kind == "pmsm":
        return 1.5 * m.pole_pairs * m.lambda_v_s_rad
    return m.lambda_v_s_rad


def _ddt(x: np.ndarray, Ts: float) -> np.ndarray:
    """``numpy.gradient(x, Ts)`` along the last axis (central inside, one-sided at the ends) without
    its generality: this runs for every axis of every segment."""
    n = x.shape[-1]
    if n < 2:
        return np.zeros_like(x)
    g = np.empty_like(x)
    np.subtract(x[..., 2:], x[..., :-2], out=g[..., 1:-1])
    g[..., 1:-1] *= 0.5 / Ts
    g[..., 0] = (x[..., 1] - x[..., 0]) / Ts
    g[..., -1] = (x[..., -1] - x[..., -2]) / Ts
    return g


@dataclass(frozen=True, slots=True)
class _Coefficients:
    """Per-row model constants of a tuple of axes, as column vectors (computed once per tuple)."""
    J: np.ndarray
    gravity: np.ndarray
    B: "np.ndarray | None"
    static: "np.ndarray | None"
    kt: np.ndarray
    R: np.ndarray
    L: np.ndarray
    emf: np.ndarray
    mm_per_rad: np.ndarray


@functools.lru_cache(maxsize=64)
def _coefficients(axes: "tuple[Axis, ...]") -> _Coefficients:
    def col(values) -> np.ndarray:
        return np.asarray(values, dtype=float)[:, None]
    motors = [a.motor for a in axes]
    B = [m.B_n_m_s_rad for m in motors]
    static = [a.static_torque_n_m for a in axes]
    # DC: v = R i + L di/dt + λ ω; PMSM (i_d = 0): v_q = R i_q + L di_q/dt + (p/2) λ ω
    emf = [m.pole_pairs * m.lambda_v_s_rad if m.kind == "pmsm" else m.lambda_v_s_rad for m in motors]
    return _Coefficients(col([a.J_total_kg_m2 for a in axes]), col([a.gravity_torque_n_m for a in axes]),
                         col(B) if any(B) else None, col(static) if any(static) else None,
                         col([torque_constant_n_m_a(a) for a in axes]), col([m.R_ohm for m in motors]),
                         col([m.L_h for m in motors]), col(emf),
                         col([a.mm_per_rev / (2.0 * math.pi) for a in axes]))


def axis_trajectories(axes: "list[Axis]", Ts: float, theta_rad: np.ndarray, omega_rad_s: np.ndarray,
                      alpha_rad_s2: np.ndarray, position_mm: np.ndarray) -> "list[AxisTrajectory]":
    """Inverse dynamics of several axes on one grid at once: row ``k`` of the 2-D arrays (axes ×
    samples) belongs to ``axes[k]``. The formulas of the module docstring, evaluated with one numpy
    call per quantity for all rows (a segment's axes share the grid). Rows of the result arrays are
    returned as each axis's arrays."""
    theta, omega, alpha = theta_rad, omega_rad_s, alpha_rad_s2
    n = theta.shape[1]
    c = _coefficients(tuple(axes))
    motors = [a.motor for a in axes]
    torque = c.J * alpha
    torque += c.gravity
    if c.B is not None:
        torque += c.B * omega
    if c.static is not None:
        direction = np.sign(omega)
        direction = np.where(direction == 0.0, np.sign(alpha), direction)
        torque += c.static * direction
    i = torque
    i /= c.kt
    v = c.L * _ddt(i, Ts)
    v += c.R * i
    v += c.emf * omega
    speed = omega * c.mm_per_rad
    t = np.arange(n, dtype=float) * Ts
    out = []
    for k, (axis, m) in enumerate(zip(axes, motors)):
        if m.kind == "pmsm":
            v_d = -(m.pole_pairs * m.L_h) * omega[k] * i[k]       # v_d = R i_d + L di_d/dt − ω_e L i_q
            out.append(AxisTrajectory(t, theta[k], omega[k], alpha[k], i[k], v[k], position_mm[k],
                                      speed[k], current_d_a=np.zeros(n), voltage_d_v=v_d))
        else:
            out.append(AxisTrajectory(t, theta[k], omega[k], alpha[k], i[k], v[k], position_mm[k],
                                      speed[k]))
    return out


def axis_trajectory(axis: Axis, Ts: float, theta_rad: np.ndarray,
                    omega_rad_s: "np.ndarray | None" = None,
                    alpha_rad_s2: "np.ndarray | None" = None, *,
                    position_mm: "np.ndarray | None" = None) -> AxisTrajectory:
    """A full :class:`AxisTrajectory` from the sampled shaft angle (absolute, rad) at step ``Ts``.

    Pass the exact ``omega``/``alpha`` when the profile is known in closed form (a trapezoid);
    otherwise they are the finite differences of ``theta``. ``position_mm``, when given, is used as
    is (so a commanded end point stays exact instead of going through rad and back).
    """
    theta = np.asarray(theta_rad, dtype=float)
    omega = _ddt(theta, Ts) if omega_rad_s is None else np.asarray(omega_rad_s, dtype=float)
    alpha = _ddt(omega, Ts) if alpha_rad_s2 is None else np.asarray(alpha_rad_s2, dtype=float)
    pos_mm = theta * (axis.mm_per_rev / (2.0 * math.pi)) if position_mm is None else position_mm
    return axis_trajectories([axis], Ts, theta[None, :], omega[None, :], alpha[None, :],
                             np.asarray(pos_mm, dtype=float)[None, :])[0]


def standing_still(axis: Axis, Ts: float, position_mm: float, n_steps: int) -> StandingTrajectory:
    """The same reference as :func:`standing_trajectory`, held by its constants (no samples): what a
    dwell or a tool change gives the simulator, which treats it in closed form."""
    i_hold = axis.gravity_torque_n_m / torque_constant_n_m_a(axis)
    return StandingTrajectory(Ts, n_steps, position_mm * axis.rad_per_mm, float(position_mm), i_hold,
                              axis.motor.R_ohm * i_hold, pmsm=axis.motor.kind == "pmsm")


def standing_trajectory(axis: Axis, Ts: float, position_mm: float, n_steps: int) -> AxisTrajectory:
    """An axis holding ``position_mm`` for ``n_steps`` steps (holding current against gravity)."""
    n = n_steps + 1
    i_hold = axis.gravity_torque_n_m / torque_constant_n_m_a(axis)
    m = axis.motor
    t = np.arange(n, dtype=float) * Ts
    theta = np.full(n, position_mm * axis.rad_per_mm)
    if m.kind == "pmsm":
        # ω = 0: v_d = 0, v_q = R i_q
        return AxisTrajectory(t, theta, np.zeros(n), np.zeros(n), np.full(n, i_hold),
                              np.full(n, m.R_ohm * i_hold), np.full(n, float(position_mm)), np.zeros(n),
                              current_d_a=np.zeros(n), voltage_d_v=np.zeros(n))
    return AxisTrajectory(t, theta, np.zeros(n), np.zeros(n), np.full(n, i_hold),
                          np.full(n, m.R_ohm * i_hold), np.full(n, float(position_mm)), np.zeros(n))
