"""Surface-mounted PMSM axis model in the rotor dq frame (thesis chapter 6) and its limits.

Conventions (the thesis's, and ``planner.machine.PMSMMotor``'s):

* amplitude-invariant Park transform (6.6): dq amplitudes equal phase peak amplitudes, so the current
  limit is the circle |i_dq| <= I_max (6.16) and the voltage limit |v_dq| <= V_max = V_dc/√3 (6.19);
  torque T_e = (3/2)(p/2) λ i_q (6.13); copper loss P_cu = (3/2) R (i_d² + i_q²).
* the state the solvers use is x = [i_d_a, i_q_a, omega_e_rad_s, theta_e_rad] with *electrical* speed
  and angle (electrical = mechanical · p/2), input u = [v_d_v, v_q_v] (6.14).
* load torque T_L (N·m at the motor shaft) = static (Coulomb) torque opposing motion + the axis's
  gravity torque (positive pulls towards negative positions, ``planner.machine.Axis``).

The linearised limits of thesis 6.3.2: the current polygon (6.37) with i_d in [i_d,min, 0] and the
chord from (0, I_max) to (i_d,min, I_max·√(1-α²)); the proposed asymmetric voltage hexagon (6.36),
corner on the q axis, sides touching the circle at v_d = ±v_d,min (6.33)-(6.35).

Functions here are written with plain arithmetic so they work on floats, numpy arrays and CasADi
symbols alike (``planner.pmsm_ocp`` builds its NLPs from the same ``dq_rhs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.machine import Axis, PMSMMotor

# Coulomb friction is smoothed as T_s·ω/(ω + ε) for ω >= 0 (the solvers move in the positive
# direction): a sign() would make the NLP non-smooth and would push a resting axis backwards.
COULOMB_EPS_E_RAD_S = 2.0


@dataclass(frozen=True, slots=True)
class PMSMParams:
    """The numbers of one PMSM axis the solvers need (SI; speeds/angles electrical)."""
    R_ohm: float
    L_h: float
    lambda_v_s_rad: float
    pole_pairs: float
    J_kg_m2: float               # rotor + reflected load
    B_n_m_s_rad: float           # viscous friction, per *mechanical* rad/s (thesis B_fr)
    I_max_a: float
    V_max_v: float
    id_min_a: float
    constraints: str             # "polygon" | "circle"
    field_weakening: bool
    static_torque_n_m: float = 0.0
    gravity_torque_n_m: float = 0.0
    omega_cap_e: float = math.inf        # speed limit: the motor's maximum speed and the axis's
                                         # configured rapid_mm_min, whichever is lower (electrical)
    alpha_cap_e: float = math.inf        # the axis's configured accel_mm_s2 (electrical rad/s²)

    @property
    def capped(self) -> bool:
        return math.isfinite(self.omega_cap_e) or math.isfinite(self.alpha_cap_e)

    @property
    def torque_per_a(self) -> float:
        """T_e / i_q in N·m/A: (3/2)(p/2)λ (6.13)."""
        return 1.5 * self.pole_pairs * self.lambda_v_s_rad

    @property
    def accel_per_a_e(self) -> float:
        """Electrical acceleration per ampere of i_q, (3/2)(p²/4)λ/J (6.14)."""
        return self.torque_per_a * self.pole_pairs / self.J_kg_m2

    @property
    def base_speed_e(self) -> float:
        """ω_b (6.22): the highest electrical speed at full torque without field weakening."""
        return self.V_max_v / math.hypot(self.lambda_v_s_rad, self.L_h * self.I_max_a)

    @property
    def omega_idmin_e(self) -> float:
        """ω at full current with i_d = i_d,min on the voltage limit (6.35), R neglected."""
        L, lam, I, idm = self.L_h, self.lambda_v_s_rad, self.I_max_a, self.id_min_a
        return self.V_max_v / math.sqrt((L * I) ** 2 + 2 * L * idm * lam + lam ** 2)

    @property
    def vd_min_v(self) -> float:
        """v_d,min (6.34): the d voltage at ω_idmin, full current, i_d = i_d,min (negative)."""
        I, idm = self.I_max_a, self.id_min_a
        return -self.omega_idmin_e * self.L_h * math.sqrt(max(I * I - idm * idm, 0.0))


def speed_cap_rad_s(axis: Axis) -> float:
    """The axis's speed limit on the motor shaft (mechanical rad/s): the motor's maximum speed
    and the configured ``rapid_mm_min``, whichever is lower; inf when neither is set."""
    m = axis.motor
    rated = getattr(m, "max_speed_rpm", None)
    return min(axis.speed_cap_rad_s, math.inf if rated is None else rated * 2.0 * math.pi / 60.0)


def params_of(axis: Axis) -> PMSMParams:
    m = axis.motor
    if not isinstance(m, PMSMMotor):
        raise TypeError(f"axis {axis.name}: not a PMSM motor ({m.kind})")
    pp = m.pole_pairs
    return PMSMParams(
        R_ohm=m.R_ohm, L_h=m.L_h, lambda_v_s_rad=m.lambda_v_s_rad, pole_pairs=m.pole_pairs,
        J_kg_m2=axis.J_total_kg_m2, B_n_m_s_rad=m.B_n_m_s_rad, I_max_a=m.I_max_a,
        V_max_v=m.V_max_v, id_min_a=m.id_min, constraints=m.constraints,
        field_weakening=m.field_weakening, static_torque_n_m=axis.static_torque_n_m,
        gravity_torque_n_m=axis.gravity_torque_n_m, omega_cap_e=pp * speed_cap_rad_s(axis),
        alpha_cap_e=pp * axis.accel_cap_rad_s2)


def load_torque(p: PMSMParams, omega_e, direction: float = 1.0):
    """T_L in the solver's frame where the move goes positive (``direction`` = sign of the real
    move): Coulomb opposes the (non-negative) speed; gravity flips sign with the mirror."""
    return (p.static_torque_n_m * omega_e / (omega_e + COULOMB_EPS_E_RAD_S)
            + direction * p.gravity_torque_n_m)


def holding_current_a(p: PMSMParams, direction: float = 1.0) -> float:
    """i_q that holds the axis at rest against gravity (in the solver's mirrored frame)."""
    return direction * p.gravity_torque_n_m / p.torque_per_a


def dq_rhs(p: PMSMParams, x, u, direction: float = 1.0):
    """Time derivative of x = (i_d, i_q, ω_e, θ_e) under u = (v_d, v_q): the dq model (6.14).

    Returns a 4-tuple of expressions (float, numpy or CasADi, whatever ``x``/``u`` hold)."""
    i_d, i_q, w, _ = x
    v_d, v_q = u
    R, L, lam = p.R_ohm, p.L_h, p.lambda_v_s_rad
    di_d = (-R * i_d + w * L * i_q + v_d) / L
    di_q = (-R * i_q - w * L * i_d - w * lam + v_q) / L
    # J dω_m/dt = T_e - B ω_m - T_L, ω_e = (p/2) ω_m
    dw = p.accel_per_a_e * i_q - (p.B_n_m_s_rad / p.J_kg_m2) * w \
        - p.pole_pairs * load_torque(p, w, direction) / p.J_kg_m2
    return di_d, di_q, dw, w


def current_polygon(p: PMSMParams) -> "tuple[np.ndarray, np.ndarray]":
    """(A, b) with A @ [i_d, i_q] <= b: the current polygon (6.37), α = -i_d,min / I_max,
    β = α / (1 - √(1-α²))."""
    I = p.I_max_a
    alpha = min(max(-p.id_min_a / I, 1e-9), 1.0)
    beta = alpha / (1.0 - math.sqrt(1.0 - alpha * alpha))
    A = np.array([[1.0, 0.0], [-1.0, 0.0], [-1.0, beta], [-1.0, -beta]])
    b = np.array([0.0, alpha * I, beta * I, beta * I])
    return A, b


def voltage_hexagon(p: PMSMParams) -> "tuple[np.ndarray, np.ndarray]":
    """(A, b) with A @ [v_d, v_q] <= b: the proposed asymmetric hexagon (6.36),
    c1 = (√(V_max² - v_d,min²) - V_max) / v_d,min."""
    V = p.V_max_v
    vdm = p.vd_min_v
    vdm = max(vdm, -0.999 * V)          # a machine so deep in field weakening: keep the hexagon real
    if vdm > -1e-9:                     # no field weakening room: the hexagon degenerates
        vdm = -1e-6 * V
    c1 = (math.sqrt(V * V - vdm * vdm) - V) / vdm
    A = np.array([[1.0, 0.0], [-1.0, 0.0], [-c1, 1.0], [-c1, -1.0], [c1, 1.0], [c1, -1.0]])
    b = np.array([-vdm, -vdm, V, V, V, V])
    return A, b


def current_violation(p: PMSMParams, i_d, i_q) -> np.ndarray:
    """How far (A, relative to the limit set of the axis's constraint mode) each sample is outside
    the current limits: max(0, worst row). Zero inside."""
    i_d = np.asarray(i_d, float)
    i_q = np.asarray(i_q, float)
    if p.constraints == "circle":
        return np.maximum(0.0, np.hypot(i_d, i_q) - p.I_max_a)
    A, b = current_polygon(p)
    rows = A @ np.vstack([i_d, i_q]) - b[:, None]
    # rows 2, 3 carry the factor β: normalise to amperes
    rows[2:] /= A[2:, 1:2].clip(min=1.0)
    return np.maximum(0.0, rows.max(axis=0))


def voltage_violation(p: PMSMParams, v_d, v_q) -> np.ndarray:
    v_d = np.asarray(v_d, float)
    v_q = np.asarray(v_q, float)
    if p.constraints == "circle":
        return np.maximum(0.0, np.hypot(v_d, v_q) - p.V_max_v)
    A, b = voltage_hexagon(p)
    rows = A @ np.vstack([v_d, v_q]) - b[:, None]
    rows /= np.hypot(A[:, 0], A[:, 1])[:, None]
    return np.maximum(0.0, rows.max(axis=0))


def simulate_zoh(p: PMSMParams, x0, v_d, v_q, Ts: float, substeps: int = 4,
                 direction: float = 1.0, decouple_d: bool = False, copper: bool = False):
    """Integrate the continuous model with inputs held over each step of ``Ts`` (ZOH, n values),
    classic RK4 with ``substeps`` per step. Returns the states at the step boundaries, (n+1, 4);
    with ``copper``, also the copper loss (3/2) R ∫(i_d² + i_q²) dt in J, trapezoidal over the
    RK4 substeps (the current inside a step, which samples at the steps miss: a voltage held over
    a step bends it there).

    ``decouple_d`` (field weakening off): v_d is not an input but follows -ω L i_q continuously, so
    i_d stays 0 as in a conventional drive with decoupling feed-forward."""
    v_d = np.ascontiguousarray(v_d, float)      # one array type for numba: one compile of _simulate
    v_q = np.ascontiguousarray(v_q, float)
    X, sq = _simulate(np.asarray(x0, float), v_d, v_d, v_q, v_q,
                      np.full(len(v_d), float(Ts)), int(substeps),
                      param_vector(p, direction), bool(decouple_d))
    return (X, 1.5 * p.R_ohm * sq) if copper else X


def simulate_foh(p: PMSMParams, x0, v_d, v_q, Ts, substeps: int = 4,
                 direction: float = 1.0, decouple_d: bool = False, copper: bool = False):
    """As :func:`simulate_zoh`, but the n+1 input samples are joined linearly (first-order hold).
    ``Ts`` may be an array of the n step lengths (a non-uniform grid)."""
    v_d = np.ascontiguousarray(v_d, float)
    v_q = np.ascontiguousarray(v_q, float)
    X, sq = _simulate(np.asarray(x0, float), v_d[:-1], v_d[1:], v_q[:-1], v_q[1:],
                      np.broadcast_to(np.asarray(Ts, float), (len(v_d) - 1,)).copy(),
                      int(substeps), param_vector(p, direction), bool(decouple_d))
    return (X, 1.5 * p.R_ohm * sq) if copper else X


def param_vector(p: PMSMParams, direction: float) -> np.ndarray:
    return np.array([p.R_ohm, p.L_h, p.lambda_v_s_rad, p.accel_per_a_e,
                     p.B_n_m_s_rad / p.J_kg_m2, p.pole_pairs / p.J_kg_m2,
                     p.static_torque_n_m, direction * p.gravity_torque_n_m, COULOMB_EPS_E_RAD_S])


try:                                    # numba makes the fine re-simulation ~100x faster
    from planner.compiled import njit_cached
    njit_cached()                       # numba itself imports here
except ImportError:                     # pragma: no cover - numba is a runtime dependency
    def njit_cached(**k):
        return lambda f: f


@njit_cached()
def derivative(i_d, i_q, w, vd, vq, pv, decouple):
    """(6.14) in scalars: (di_d/dt, di_q/dt, dω/dt, dθ/dt) at (i_d, i_q, ω) under (v_d, v_q)
    (``decouple``: v_d = -ω L i_q instead), ``pv`` from :func:`param_vector`. The compiled loops
    take millions of these: scalars, not small arrays, keep them free of allocations."""
    R, L, lam, kq, bj, pj, ts, tg, eps = pv
    if decouple:
        vd = -w * L * i_q
    return ((-R * i_d + w * L * i_q + vd) / L,
            (-R * i_q - w * L * i_d - w * lam + vq) / L,
            kq * i_q - bj * w - pj * (ts * w / (abs(w) + eps) + tg),
            w)


@njit_cached()
def state_derivative(x, vd, vq, pv, decouple):
    """:func:`derivative` of the state array x (4,), as an array."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = derivative(x[0], x[1], x[2], vd, vq, pv, decouple)
    return out


@njit_cached()
def rk4_step(x0, x1, x2, x3, d0, q0, dm, qm, d1, q1, h, pv, decouple):
    """One classic RK4 step of length h from the state (x0..x3), with the inputs (v_d, v_q) at
    the step's start (d0, q0), middle and end: the next state."""
    a0, a1, a2, a3 = derivative(x0, x1, x2, d0, q0, pv, decouple)
    b0, b1, b2, b3 = derivative(x0 + 0.5 * h * a0, x1 + 0.5 * h * a1, x2 + 0.5 * h * a2,
                                dm, qm, pv, decouple)
    c0, c1, c2, c3 = derivative(x0 + 0.5 * h * b0, x1 + 0.5 * h * b1, x2 + 0.5 * h * b2,
                                dm, qm, pv, decouple)
    e0, e1, e2, e3 = derivative(x0 + h * c0, x1 + h * c1, x2 + h * c2, d1, q1, pv, decouple)
    k = h / 6.0
    return (x0 + k * (a0 + 2.0 * b0 + 2.0 * c0 + e0), x1 + k * (a1 + 2.0 * b1 + 2.0 * c1 + e1),
            x2 + k * (a2 + 2.0 * b2 + 2.0 * c2 + e2), x3 + k * (a3 + 2.0 * b3 + 2.0 * c3 + e3))


@njit_cached()
def _simulate(x0, vd_a, vd_b, vq_a, vq_b, hs, substeps, pv, decouple):
    n = vd_a.shape[0]
    X = np.empty((n + 1, 4))
    X[0] = x0
    s0, s1, s2, s3 = x0[0], x0[1], x0[2], x0[3]
    sq = 0.0                            # ∫(i_d² + i_q²) dt, trapezoidal over the substeps
    for k in range(n):
        h = hs[k] / substeps
        for s in range(substeps):
            f0 = s / substeps
            fm = (s + 0.5) / substeps
            f1 = (s + 1.0) / substeps
            d0 = vd_a[k] + (vd_b[k] - vd_a[k]) * f0
            dm = vd_a[k] + (vd_b[k] - vd_a[k]) * fm
            d1 = vd_a[k] + (vd_b[k] - vd_a[k]) * f1
            q0 = vq_a[k] + (vq_b[k] - vq_a[k]) * f0
            qm = vq_a[k] + (vq_b[k] - vq_a[k]) * fm
            q1 = vq_a[k] + (vq_b[k] - vq_a[k]) * f1
            n0, n1, n2, n3 = rk4_step(s0, s1, s2, s3, d0, q0, dm, qm, d1, q1, h, pv, decouple)
            sq += 0.5 * h * (s0 * s0 + s1 * s1 + n0 * n0 + n1 * n1)
            s0, s1, s2, s3 = n0, n1, n2, n3
        X[k + 1, 0], X[k + 1, 1], X[k + 1, 2], X[k + 1, 3] = s0, s1, s2, s3
    return X, sq
