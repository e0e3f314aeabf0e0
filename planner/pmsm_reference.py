"""The straightforward PMSM OT formulation, kept as the slow reference (``bench/bench_pmsm.py``).

Thesis 6.4 as written, with nothing tuned: CasADi ``Opti`` + IPOPT (default options, output
silenced), forward-Euler model (6.39) at the planning step Ts over every step of the move, polygon
(6.40)/(6.41) or circle limits, a simple linear-ramp initial guess. OT as the issue describes the
method that reproduced the thesis: a free-final-time NLP (decision T, Euler step h = T/N,
N = the trapezoid estimate / Ts; minimise T in seconds), then N* = ceil(T/Ts) and fixed-step
feasibility checks at N* and N*-1 to pin the discrete optimum. Seconds to tens of seconds per
move; never used by the planner.

Why T and not h is the decision: minimising h (~1e-4) directly gives IPOPT an objective and a
variable at 1e-4 scale, and it stopped "successfully" at T = 5.8 s for the 0.53 s lab move; the
fixed-N checks then started from N = 57,862 steps and never finished.
"""

from __future__ import annotations

import math

import numpy as np

from planner.pmsm_model import PMSMParams, current_polygon, voltage_hexagon
from planner.pmsm_ocp import base_speed_trapezoid_s, ipopt_options

# IPOPT defaults otherwise; $OFFCUT_IPOPT_PRINT_LEVEL shows its log (planner.pmsm_ocp)
_OPTS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}


def _opti(p: PMSMParams, theta_e: float, N: int, T_fixed: "float | None", T_guess: float):
    import casadi as ca

    opti = ca.Opti()
    X = opti.variable(4, N + 1)
    U = opti.variable(2, N)
    T = opti.variable() if T_fixed is None else T_fixed
    h = T / N
    R, L, lam = p.R_ohm, p.L_h, p.lambda_v_s_rad
    kq, bj = p.accel_per_a_e, p.B_n_m_s_rad / p.J_kg_m2
    i_d, i_q, w, th = X[0, :-1], X[1, :-1], X[2, :-1], X[3, :-1]
    vd, vq = U[0, :], U[1, :]
    if not p.field_weakening:
        opti.subject_to(X[0, :] == 0)
    opti.subject_to(X[0, 1:] == i_d + h * ((-R * i_d + w * L * i_q + vd) / L))
    opti.subject_to(X[1, 1:] == i_q + h * ((-R * i_q - w * L * i_d - w * lam + vq) / L))
    opti.subject_to(X[2, 1:] == w + h * (kq * i_q - bj * w))
    opti.subject_to(X[3, 1:] == th + h * w)
    opti.subject_to(X[:, 0] == 0)
    opti.subject_to(X[:, N] == ca.vertcat(0, 0, 0, theta_e))
    if p.constraints == "circle":
        opti.subject_to(X[0, :] ** 2 + X[1, :] ** 2 <= p.I_max_a ** 2)
        opti.subject_to(vd ** 2 + vq ** 2 <= p.V_max_v ** 2)
    else:
        Ai, bi = current_polygon(p)
        Av, bv = voltage_hexagon(p)
        for r in range(4):
            opti.subject_to(Ai[r, 0] * X[0, :] + Ai[r, 1] * X[1, :] <= bi[r])
        for r in range(6):
            opti.subject_to(Av[r, 0] * vd + Av[r, 1] * vq <= bv[r])
    # the simple guess: angle a linear ramp to the target, speed its constant slope
    opti.set_initial(X[3, :], np.linspace(0.0, theta_e, N + 1))
    opti.set_initial(X[2, :], theta_e / (T_fixed or T_guess))
    if T_fixed is None:
        opti.set_initial(T, T_guess)
        opti.subject_to(T >= 1e-3)
        opti.minimize(T)
    else:
        opti.minimize(0)                              # pure feasibility check at the fixed step
    opti.solver("ipopt", ipopt_options(_OPTS))
    return opti, T


def ot_free_time(p: PMSMParams, theta_e: float, Ts: float) -> float:
    """Free-time T (s) of the forward-Euler OT with N = trapezoid estimate / Ts steps."""
    T0 = base_speed_trapezoid_s(p, theta_e)
    N0 = max(10, int(round(T0 / Ts)))
    opti, T = _opti(p, theta_e, N0, None, T0)
    return float(opti.solve().value(T))


def feasible(p: PMSMParams, theta_e: float, n: int, Ts: float) -> bool:
    o, _ = _opti(p, theta_e, n, n * Ts, n * Ts)
    try:
        o.solve()
        return True
    except RuntimeError:
        return False


def ot_reference(p: PMSMParams, theta_e: float, Ts: float) -> "tuple[int, float]":
    """(N*, free-time T) of the forward-Euler OT at Ts: the free-time NLP, then fixed-step checks
    (N* = ceil(T/Ts) feasible, N*-1 infeasible; steps up/down when not)."""
    T = ot_free_time(p, theta_e, Ts)
    n = math.ceil(T / Ts - 1e-9)
    if feasible(p, theta_e, n, Ts):
        while n > 1 and feasible(p, theta_e, n - 1, Ts):
            n -= 1
    else:
        n += 1
        while not feasible(p, theta_e, n, Ts):
            n += 1
    return n, T
