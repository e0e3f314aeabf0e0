"""The brushed DC axis as a linear plant (thesis eq. 5.5 with the static/gravity torque of 5.18).

State ``x = [i_a (A), ω (rad/s), θ (rad, relative to the move's start)]``, input ``u = v_a (V)``::

    L di/dt = −R i − λ ω + v
    J dω/dt = λ i − B ω − T_d
    dθ/dt   = ω

``T_d`` is the disturbance torque of the move, constant over a monotone move (5.18 augments it as
a constant state): ``T_d = T_gravity + T_static · sign(distance)``. At rest the drive holds the
current ``T_d / λ`` (the breakaway current: static friction absorbs the ``T_static`` part while
the shaft stands still, so that state is physical and motion can start at once); for a move with
no static torque and no gravity this is the thesis's ``x_0 = 0``.

``zoh`` discretises exactly with a zero-order hold at ``Ts`` (matrix exponential of the augmented
system, the disturbance as a constant input), which is what the QP (5.16) and every fast path use.
Limits: ``|i| ≤ I_max`` and ``|v| ≤ V_max`` (5.6); and the machine's configured axis limits, when
set: ``|ω| ≤ ω_cap`` (``rapid_mm_min``) and ``|ω_{k+1} − ω_k| ≤ α_cap·Ts`` (``accel_mm_s2``, the
acceleration of each step as the trajectories record it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from planner.matrix_exp import expm

from planner.machine import Axis


@dataclass(frozen=True)
class DCPlant:
    """Continuous parameters of one axis for one direction of motion (SI, motor side)."""
    R_ohm: float
    L_h: float
    lam: float                   # V·s/rad = N·m/A
    J_kg_m2: float               # rotor + reflected load
    B_n_m_s_rad: float
    T_dist_n_m: float            # T_gravity + T_static·sign(distance)
    I_max_a: float
    V_max_v: float
    omega_cap_rad_s: float = math.inf      # the axis's configured speed limit (rapid_mm_min)
    alpha_cap_rad_s2: float = math.inf     # the axis's configured acceleration limit (accel_mm_s2)

    @property
    def capped(self) -> bool:
        """Whether a configured speed or acceleration limit applies beyond the motor's own."""
        return math.isfinite(self.omega_cap_rad_s) or math.isfinite(self.alpha_cap_rad_s2)

    @property
    def A(self) -> np.ndarray:
        return np.array([[-self.R_ohm / self.L_h, -self.lam / self.L_h, 0.0],
                         [self.lam / self.J_kg_m2, -self.B_n_m_s_rad / self.J_kg_m2, 0.0],
                         [0.0, 1.0, 0.0]])

    @property
    def B(self) -> np.ndarray:
        return np.array([1.0 / self.L_h, 0.0, 0.0])

    @property
    def E(self) -> np.ndarray:
        """Effect of the disturbance torque (N·m) on dx/dt."""
        return np.array([0.0, -1.0 / self.J_kg_m2, 0.0])

    @property
    def i_rest_a(self) -> float:
        """Current that holds the shaft still against T_d (the start and end current)."""
        return self.T_dist_n_m / self.lam

    @property
    def v_rest_v(self) -> float:
        return self.R_ohm * self.i_rest_a

    @property
    def omega_top_rad_s(self) -> float:
        """Steady speed at full voltage: λ ω = V − R i with λ i = B ω + T_d."""
        return (self.V_max_v - self.R_ohm * self.T_dist_n_m / self.lam) / (
            self.lam + self.R_ohm * self.B_n_m_s_rad / self.lam)

    @property
    def accel_max_rad_s2(self) -> float:
        """Acceleration at I_max and standstill (thesis 5.8, less the disturbance)."""
        return (self.lam * self.I_max_a - abs(self.T_dist_n_m)) / self.J_kg_m2


@dataclass(frozen=True)
class DCDiscrete:
    """ZOH model ``x[k+1] = Ad x[k] + Bd u[k] + ed`` at ``Ts`` (ed = the disturbance's effect)."""
    plant: DCPlant
    Ts: float
    Ad: np.ndarray
    Bd: np.ndarray
    ed: np.ndarray


def plant(axis: Axis, direction: float) -> DCPlant:
    """The axis's plant for a move in ``direction`` (sign of the shaft distance; 0 = standing)."""
    m = axis.motor
    if m.kind != "dc":
        raise ValueError(f"axis {axis.name}: dc_model needs a DC motor, got {m.kind!r}")
    sgn = 0.0 if direction == 0 else math.copysign(1.0, direction)
    return DCPlant(R_ohm=m.R_ohm, L_h=m.L_h, lam=m.lambda_v_s_rad, J_kg_m2=axis.J_total_kg_m2,
                   B_n_m_s_rad=m.B_n_m_s_rad,
                   T_dist_n_m=axis.gravity_torque_n_m + axis.static_torque_n_m * sgn,
                   I_max_a=m.I_max_a, V_max_v=m.V_max_v, omega_cap_rad_s=axis.speed_cap_rad_s,
                   alpha_cap_rad_s2=axis.accel_cap_rad_s2)


@lru_cache(maxsize=256)
def _zoh_cached(p: DCPlant, Ts: float) -> DCDiscrete:
    M = np.zeros((5, 5))
    M[:3, :3] = p.A
    M[:3, 3] = p.B
    M[:3, 4] = p.E * p.T_dist_n_m
    Phi = expm(M * Ts)
    return DCDiscrete(plant=p, Ts=Ts, Ad=Phi[:3, :3].copy(), Bd=Phi[:3, 3].copy(),
                      ed=Phi[:3, 4].copy())


def zoh(p: DCPlant, Ts: float) -> DCDiscrete:
    """Exact zero-order-hold discretisation (cached per plant and step)."""
    return _zoh_cached(p, float(Ts))


def _simulate_py(Ad, Bd, ed, u, x0, X):
    """Fills X (n+1, 3) (the caller's: an ``np.empty`` here is one more function for numba to
    compile on a fresh install) and returns it."""
    n = len(u)
    X[0, 0], X[0, 1], X[0, 2] = x0[0], x0[1], x0[2]    # not X[0] = x0: see dc_riccati._end_state_py
    for k in range(n):
        for r in range(3):
            X[k + 1, r] = (Ad[r, 0] * X[k, 0] + Ad[r, 1] * X[k, 1] + Ad[r, 2] * X[k, 2]
                           + Bd[r] * u[k] + ed[r])
    return X


try:                                   # the loop is the hot path of every OT plan: compile it
    from planner.compiled import njit_cached
    _simulate = njit_cached()(_simulate_py)
except ImportError:                    # pragma: no cover - numba is a runtime dependency
    _simulate = _simulate_py


def simulate(d: DCDiscrete, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States x[0..N] (shape (N+1, 3)) for inputs u[0..N-1] from x0 (exact ZOH recursion)."""
    u = np.ascontiguousarray(u, dtype=float)
    return _simulate(np.ascontiguousarray(d.Ad), np.ascontiguousarray(d.Bd),
                     np.ascontiguousarray(d.ed), u, np.ascontiguousarray(x0, dtype=float),
                     np.empty((len(u) + 1, 3)))


def rest_state(p: DCPlant, theta_rad: float = 0.0) -> np.ndarray:
    return np.array([p.i_rest_a, 0.0, theta_rad])


def first_order_recursion(f: float, x0: float, drive: np.ndarray) -> np.ndarray:
    """x[1..N] of ``x[k+1] = f·x[k] + drive[k]`` from ``x[0] = x0`` (``scipy.signal.lfilter`` of
    ``[1], [1, -f]``, without importing scipy.signal, which costs a second at start-up).

    Vectorised by blocks: inside a block of length b starting at x_s,
    ``x[s+k] = f^k·(x_s + Σ_{j<k} drive[s+j]·f^{-(j+1)})``. The rounding error of the cumulative
    sum, scaled back by f^k, is that of the recursion itself; blocks keep |f|^-b below 1e150."""
    d = np.asarray(drive, dtype=float)
    n = len(d)
    out = np.empty(n)
    a = abs(f)
    if a == 0.0:
        out[:] = d
        return out
    block = n if a >= 1.0 else max(1, min(n, int(150.0 * math.log(10.0) / -math.log(a))))
    powers = f ** np.arange(1, block + 1, dtype=float)          # f^1..f^b
    x = float(x0)
    for s in range(0, n, block):
        b = min(block, n - s)
        fk = powers[:b]
        out[s:s + b] = fk * (x + np.cumsum(d[s:s + b] / fk))
        x = float(out[s + b - 1])
    return out
