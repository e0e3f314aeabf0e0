"""Closed-form reference trajectories and test axes for the simulator tests (independent of the
planner's code: inverse dynamics written out here from (5.5) and (6.14))."""

from __future__ import annotations

import json
import math

import numpy as np

from planner.machine import Axis, DCMotor, PMSMMotor
from planner.trajectory import AxisTrajectory

DT = 1e-4

#: Thesis Table 5.2 motor with J = 1.4e-4 (see THESIS_GUIDE: 14e-4 cannot do the 5.4 example).
M642TE = DCMotor(R_ohm=0.8, L_h=0.42e-3, lambda_v_s_rad=0.095, J_kg_m2=1.4e-4, B_n_m_s_rad=0.0,
                 I_max_a=8.0, V_max_v=24.0)
#: Thesis Table 6.3 lab PMSM.
LAB_PMSM = PMSMMotor(R_ohm=0.86, L_h=6.65e-3, lambda_v_s_rad=0.356, poles=6, J_kg_m2=0.011,
                     B_n_m_s_rad=4.65e-4, I_max_a=5.0, V_dc_v=250.0)


def dc_axis(name="x", *, B=0.0, static=0.0, gravity=0.0, J=None, mm_per_rev=5.0) -> Axis:
    m = DCMotor(R_ohm=M642TE.R_ohm, L_h=M642TE.L_h, lambda_v_s_rad=M642TE.lambda_v_s_rad,
                J_kg_m2=M642TE.J_kg_m2 if J is None else J, B_n_m_s_rad=B,
                I_max_a=M642TE.I_max_a, V_max_v=M642TE.V_max_v)
    return Axis(name, m, mm_per_rev, static_torque_n_m=static, gravity_torque_n_m=gravity)


def pmsm_axis(name="x", *, static=0.0, gravity=0.0) -> Axis:
    return Axis(name, LAB_PMSM, 10.0, static_torque_n_m=static, gravity_torque_n_m=gravity)


def min_jerk_profile(X_rad: float, T_s: float, dt: float = DT, theta0: float = 0.0):
    """Quintic rest-to-rest profile (smooth current: a feasible reference for a closed loop)."""
    n = int(round(T_s / dt))
    t = np.arange(n + 1) * dt
    u = t / T_s
    th = theta0 + X_rad * (10 * u**3 - 15 * u**4 + 6 * u**5)
    w = X_rad / T_s * (30 * u**2 - 60 * u**3 + 30 * u**4)
    a = X_rad / T_s**2 * (60 * u - 180 * u**2 + 120 * u**3)
    j = X_rad / T_s**3 * (60 - 360 * u + 360 * u**2)
    return t, th, w, a, j


def dc_reference(axis: Axis, X_rad: float, T_s: float, dt: float = DT, theta0: float = 0.0
                 ) -> AxisTrajectory:
    """Inverse dynamics of (5.5) on a quintic: i = (Jα + Bω + T)/λ, v = R i + L di/dt + λω
    (static friction by the sign of the reference speed)."""
    m = axis.motor
    t, th, w, a, j = min_jerk_profile(X_rad, T_s, dt, theta0)
    J = axis.J_total_kg_m2
    T = axis.gravity_torque_n_m + axis.static_torque_n_m * np.sign(w)
    i = (J * a + m.B_n_m_s_rad * w + T) / m.lambda_v_s_rad
    di = (J * j + m.B_n_m_s_rad * a) / m.lambda_v_s_rad
    v = m.R_ohm * i + m.L_h * di + m.lambda_v_s_rad * w
    k = axis.mm_per_rev / (2 * math.pi)
    return AxisTrajectory(t, th, w, a, i, v, th * k, w * k)


def pmsm_reference(axis: Axis, X_rad: float, T_s: float, dt: float = DT) -> AxisTrajectory:
    """Inverse dynamics of (6.14) with i_d = 0 on a quintic (mechanical angle X_rad)."""
    m = axis.motor
    t, th, w, a, j = min_jerk_profile(X_rad, T_s, dt)
    pp = m.pole_pairs
    kt = 1.5 * pp * m.lambda_v_s_rad
    J = axis.J_total_kg_m2
    T = axis.gravity_torque_n_m + axis.static_torque_n_m * np.sign(w)
    iq = (J * a + m.B_n_m_s_rad * w + T) / kt
    diq = (J * j + m.B_n_m_s_rad * a) / kt
    we = pp * w
    vq = m.R_ohm * iq + m.L_h * diq + we * m.lambda_v_s_rad
    vd = -we * m.L_h * iq
    k = axis.mm_per_rev / (2 * math.pi)
    z = np.zeros_like(t)
    return AxisTrajectory(t, th, w, a, iq, vq, th * k, w * k, current_d_a=z, voltage_d_v=vd)


def trapezoid_reference(axis: Axis, X_rad: float, V: float, A: float, n: "int | None" = None,
                        dt: float = DT, scale: float = 1.0) -> AxisTrajectory:
    """The thesis's conventional profile (Fig. 5.7): trapezoidal speed with limits V, A (rad/s,
    rad/s²), inverse dynamics of (5.5) sample by sample (L di/dt by differences). ``n`` pads the
    profile with standing samples to a common length; ``scale`` shrinks V and A (G01)."""
    m = axis.motor
    V, A = V * scale, A * scale
    if X_rad <= V * V / A:
        t1 = math.sqrt(X_rad / A)
        tf = 2 * t1
        V = A * t1
    else:
        t1 = V / A
        tf = X_rad / V + V / A
    steps = int(math.ceil(tf / dt - 1e-9))
    n = steps if n is None else max(n, steps)
    t = np.arange(n + 1) * dt
    tc = np.minimum(t, tf)
    th = np.where(tc < t1, 0.5 * A * tc**2,
                  np.where(tc < tf - t1, 0.5 * A * t1**2 + V * (tc - t1),
                           X_rad - 0.5 * A * (tf - tc) ** 2))
    w = np.where(t < t1, A * t, np.where(t < tf - t1, V, np.maximum(A * (tf - t), 0.0)))
    a = np.where(t < t1, A, np.where(t < tf - t1, 0.0, np.where(t < tf, -A, 0.0)))
    th[-1] = X_rad
    w[-1] = 0.0
    a[-1] = 0.0
    J = axis.J_total_kg_m2
    i = (J * a + m.B_n_m_s_rad * w) / m.lambda_v_s_rad
    di = np.append(np.diff(i), 0.0) / dt
    v = m.R_ohm * i + m.L_h * di + m.lambda_v_s_rad * w
    k = axis.mm_per_rev / (2 * math.pi)
    return AxisTrajectory(t, th, w, a, i, v, th * k, w * k)


def summary_items(summary: dict) -> dict:
    """An audit summary as ``{dotted.key[i]: value}`` (through JSON, as the CLI writes it), for
    comparing two summaries figure by figure."""
    def flat(value, key=""):
        if isinstance(value, dict):
            for k, v in value.items():
                yield from flat(v, f"{key}.{k}")
        elif isinstance(value, (list, tuple)):
            for k, v in enumerate(value):
                yield from flat(v, f"{key}[{k}]")
        else:
            yield key, value
    return dict(flat(json.loads(json.dumps(summary, default=str))))


def assert_tables_close(ta, tb, *, rtol: float, atol: float) -> None:
    """Two audits' segment tables (pandas) alike: the same columns and rows, float columns within
    ``rtol``/``atol``, the others equal."""
    assert list(ta.columns) == list(tb.columns) and len(ta) == len(tb)
    for column in ta.columns:
        if ta[column].dtype.kind == "f":
            assert np.allclose(ta[column], tb[column], rtol=rtol, atol=atol), column
        else:
            assert ta[column].tolist() == tb[column].tolist(), column
