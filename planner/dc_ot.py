"""Optimal-time (OT) move of a DC axis: the literal TOMPC (thesis Algorithm 1) and a fast exact OT.

Both answer: the smallest ``N`` such that the axis can go from rest to rest over ``X`` shaft radians
in ``N`` steps of ``Ts`` under the ZOH model and the limits of ``planner.dc_oe`` (|i| ≤ I_max,
|v| ≤ V_max, ω ≥ 0), and a trajectory that does it.

* ``tompc_min_steps`` — Algorithm 1 literally: the feasibility of the QP (5.16) decides, searched
  over N by bisection (the thesis steps one at a time; bisection finds the same N in fewer QPs).
  The QP backend is Clarabel when installed, else OSQP; OSQP is not a dependable feasibility
  oracle here (it stops at its iteration limit even far from the boundary). This is the slow oracle.
* ``reach_lp`` — the farthest distance reachable in N steps (an LP over the whole horizon, HiGHS);
  it grows monotonically with N, so ``min N: reach(N) ≥ X`` is the OT horizon. Exact but ~1 s at
  N = 3500; kept as a second oracle.
* ``min_steps`` / ``solve_ot`` — the fast path. A time-optimal move is an acceleration as hard as
  the limits allow, a switch, and a braking as hard as they allow (thesis 7.3: for long moves a
  cruise at top speed lies between). The greedy acceleration from rest (``forward``: at each step the
  largest voltage that keeps i ≤ I_max) and the greedy braking into rest (``backward``, built
  backwards from the end: at each step the predecessor with the highest speed) are computed once
  per plant and cached; they meet near the step where their speeds cross. Only a short window
  around the switch (``WINDOW`` steps) is left to an exact LP, which joins the two fixed pieces and
  maximises the distance. ``reach(N) = θ_fwd(a) + θ_window + θ_back(b)`` is thus the farthest reach
  of a family that contains every bang-bang move; tests check its N against the oracles (equal or one
  step longer). The trajectory for the actual X solves the same window LP with the end position
  fixed, so it ends exactly on target and respects every limit by construction.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from planner.dc_common import (OEQP, SOLVED, clarabel_states, copper_loss_j, make_trajectory,
                               oriented_plant, sparse_constraints)
from planner.dc_model import DCDiscrete, DCPlant, rest_state, simulate, zoh
from planner.machine import Axis
from planner.plan import AxisSolution

WINDOW = 48                 # steps left free around the switch (≈ 10 current time constants);
                            # with a configured acceleration, the braking ramp's steps too
MAX_GREEDY_S = 5.0          # stop the greedy pieces after this long (top speed long reached)
MEMO_ENTRIES = 4096         # reach(N) values remembered per plant
REACH_GAP_RAD = 1e-5        # the greedy/window family's farthest reach lies at most this far
                            # (relative, ≥ 1 rad) below the exact LP's (tests: ~2e-6 with an
                            # acceleration cap, 1e-9 without): closer calls go to the exact LP
ESTIMATE_SLACK = 2           # steps past the greedy estimate the family's N may lie before the
                            # search checks the steps between them with the exact LP
OT_CACHE_BYTES = 16 << 20   # the OT moves kept (states and inputs): bounded in bytes, whatever
                            # the move lengths


# ---------------------------------------------------------------------------------------------
# The greedy pieces (once per plant and Ts)
# ---------------------------------------------------------------------------------------------

@dataclass
class GreedyPieces:
    """``fx``: states of the greedy acceleration from rest (fx[a] after a steps), ``fu`` its inputs;
    beyond the end the state is the full-voltage fixed point (cruise, +ω_top·Ts per step).
    ``bx``: states of the greedy braking into rest, counted backwards (bx[b] = b steps before the
    end, θ relative to the end, so ≤ 0), ``bu[b-1]`` the input applied at that state."""
    d: DCDiscrete
    fx: np.ndarray
    fu: np.ndarray
    bx: np.ndarray
    bu: np.ndarray
    cruise: np.ndarray           # fixed-point state [i, ω] and speed
    window: int = 48             # steps the window LP leaves free around the switch
    memo: dict = field(default_factory=dict)   # N -> (reach, a0, b0)
    shortfall: "float | None" = None           # cruise_shortfall, once computed (nan: none)

    def fwd(self, a: int) -> np.ndarray:
        n = len(self.fx) - 1
        if a <= n:
            return self.fx[a]
        x = self.fx[n].copy()
        x[2] += (a - n) * (self.fx[n, 2] - self.fx[n - 1, 2])
        return x

    def fwd_u(self, a: int) -> np.ndarray:
        n = len(self.fu)
        if a <= n:
            return self.fu[:a]
        return np.concatenate([self.fu, np.full(a - n, self.fu[-1])])

    def fwd_states(self, a: int) -> np.ndarray:
        n = len(self.fx) - 1
        if a <= n:
            return self.fx[:a + 1]
        step = self.fx[n, 2] - self.fx[n - 1, 2]
        ext = np.repeat(self.fx[n][None, :], a - n, axis=0)
        ext[:, 2] = self.fx[n, 2] + step * np.arange(1, a - n + 1)
        return np.vstack([self.fx, ext])

    def fwd_omega(self, a: np.ndarray) -> np.ndarray:
        n = len(self.fx) - 1
        return self.fx[np.minimum(a, n), 1]

    def fwd_theta(self, a: np.ndarray) -> np.ndarray:
        n = len(self.fx) - 1
        step = self.fx[n, 2] - self.fx[n - 1, 2]
        return self.fx[np.minimum(a, n), 2] + np.maximum(a - n, 0) * step


def _forward(d: DCDiscrete, n_max: int):
    p = d.plant
    Ad, Bd, ed = d.Ad, d.Bd, d.ed
    x = rest_state(p)
    xs = [x]
    us = []
    w_cap, dw_cap = p.omega_cap_rad_s, p.alpha_cap_rad_s2 * d.Ts
    for _ in range(n_max):
        u = min(p.V_max_v, (p.I_max_a - Ad[0] @ x - ed[0]) / Bd[0])
        w_free = Ad[1] @ x + ed[1]                   # ω_{k+1} = w_free + Bd[1] u, Bd[1] > 0
        u = min(u, (w_cap - w_free) / Bd[1], (x[1] + dw_cap - w_free) / Bd[1])
        u = max(u, -p.V_max_v)
        xn = Ad @ x + Bd * u + ed
        xs.append(xn)
        us.append(u)
        # settled: top speed (or the configured one) and the current with it
        done = (abs(xn[1] - x[1]) <= 1e-12 * max(abs(xn[1]), 1.0)
                and abs(xn[0] - x[0]) <= 1e-12 * p.I_max_a)
        x = xn
        if done:
            break
    return np.array(xs), np.array(us)


def _backward(d: DCDiscrete, n_max: int, omega_stop: float):
    p = d.plant
    if np.linalg.cond(d.Ad) > 1e12:
        raise ValueError(f"the current loop is too fast for Ts = {d.Ts:g} s (L/R = "
                         f"{p.L_h / p.R_ohm:.3g} s): the braking piece cannot be built backwards")
    Pinv = np.linalg.inv(d.Ad)
    q = Pinv @ d.Bd
    x = rest_state(p)
    xs = [x]
    us = []
    dw_cap = p.alpha_cap_rad_s2 * d.Ts
    for _ in range(n_max):
        c = Pinv @ (x - d.ed)
        lo, hi = -p.V_max_v, p.V_max_v
        # i_pred = c0 - q0 u in [-I, I];  ω_pred = c1 - q1 u in [0, ω_cap] and within a step's
        # acceleration of ω
        w_lo, w_hi = max(0.0, x[1] - dw_cap), min(p.omega_cap_rad_s, x[1] + dw_cap)
        for (cc, qq, blo, bhi) in ((c[0], q[0], -p.I_max_a, p.I_max_a), (c[1], q[1], w_lo, w_hi)):
            if qq > 0:
                lo, hi = max(lo, (cc - bhi) / qq), min(hi, (cc - blo) / qq)
            elif qq < 0:
                lo, hi = max(lo, (cc - blo) / qq), min(hi, (cc - bhi) / qq)
        if lo > hi:
            break
        u = lo if q[1] > 0 else hi
        xp = c - q * u
        xs.append(xp)
        us.append(u)
        x = xp
        if xp[1] >= omega_stop * (1.0 - 1e-12):
            break
    return np.array(xs), np.array(us)


@lru_cache(maxsize=64)
def greedy_pieces(p: DCPlant, Ts: float) -> GreedyPieces:
    d = zoh(p, Ts)
    n_max = int(MAX_GREEDY_S / Ts)
    fx, fu = _forward(d, n_max)
    omega_stop = min(1.02 * fx[-1, 1] + 1e-9, p.omega_cap_rad_s)
    bx, bu = _backward(d, n_max, omega_stop=omega_stop)
    window = WINDOW
    if math.isfinite(p.alpha_cap_rad_s2):
        # braking at exactly the configured acceleration, built backwards from rest, rings up
        # (the current that holds ω on the ramp oscillates, growing backwards): it stops after a
        # few steps or drifts off the fastest braking. Built forwards from cruise the ramp's
        # current settles, so the braking piece is the fastest stop from cruise, one LP over the
        # ramp per plant
        got = _stop_from_cruise(p, Ts, fx[-1])
        if got is not None:
            bx, bu = got
        else:                         # the window then covers the whole braking ramp
            window += int(math.ceil(fx[-1, 1] / (p.alpha_cap_rad_s2 * Ts)))
    g = GreedyPieces(d=d, fx=fx, fu=fu, bx=bx, bu=bu, cruise=fx[-1, :2].copy(), window=window)
    if math.isfinite(p.alpha_cap_rad_s2):
        # under an acceleration cap the family falls short of the exact reach (~1e-6 relative)
        # and long moves need that shortfall (cruise_shortfall): one more LP per plant, here
        g.shortfall = _shortfall(g, p, float(Ts))
    return g


def _stop_from_cruise(p: DCPlant, Ts: float, cruise: np.ndarray):
    """The braking piece as ``_backward`` returns it (states counted backwards from rest, θ
    relative to the end, and their inputs), taken from the farthest move that starts in the
    cruise state and ends at rest within the braking ramp and two windows: it cruises as long as
    it can, then stops as fast as the limits allow. None when that LP fails."""
    ramp = int(math.ceil(cruise[1] / (p.alpha_cap_rad_s2 * Ts)))
    M = ramp + 4 * WINDOW
    x0 = np.array([cruise[0], cruise[1], 0.0])
    out = _window_lp(p, Ts, x0, np.array([p.i_rest_a, 0.0]), M)
    if out is None:
        return None
    _, Xw, Uw = out
    # the cruise ends where the speed first leaves it; a few cruise steps stay in the piece
    left = np.flatnonzero(Xw[:, 1] < cruise[1] * (1.0 - 1e-9))
    first = max(0, (int(left[0]) if len(left) else 0) - WINDOW // 4)
    S = simulate(zoh(p, Ts), Uw[first:], Xw[first])
    S[-1, :2] = p.i_rest_a, 0.0             # the end is rest to the LP's precision
    bx = S[::-1].copy()
    bx[:, 2] -= S[-1, 2]
    return bx, Uw[first:][::-1].copy()


# ---------------------------------------------------------------------------------------------
# The window LP
# ---------------------------------------------------------------------------------------------

def _build_window_matrix(p: DCPlant, Ts: float, W: int):
    """Equality rows of x_{k+1} = Ad x_k + Bd u_k + ed for k = 0..W-1 over the variables
    x_1..x_W (3 each) and u_0..u_{W-1}; x_0 enters the right-hand side."""
    d = zoh(p, Ts)
    nxv = 3 * W
    eye = sp.identity(W, format="csr")
    sub = sp.eye(W, k=-1, format="csr")
    Ax = sp.kron(eye, sp.identity(3)) - sp.kron(sub, sp.csr_matrix(d.Ad))
    Au = sp.kron(eye, sp.csr_matrix(d.Bd.reshape(3, 1)))
    end = sp.csr_matrix((np.ones(2), ([0, 1], [nxv - 3, nxv - 2])), shape=(2, nxv + W))
    A = sp.vstack([sp.hstack([Ax, -Au]), end]).tocsc()
    lb = np.empty(nxv + W)
    ub = np.empty(nxv + W)
    lb[:nxv].reshape(-1, 3)[:] = [-p.I_max_a, 0.0, -np.inf]
    ub[:nxv].reshape(-1, 3)[:] = [p.I_max_a, p.omega_cap_rad_s, np.inf]
    lb[nxv:], ub[nxv:] = -p.V_max_v, p.V_max_v
    return A, lb, ub, accel_rows(p, Ts, W, 3 * W + W, -3)


# the short windows repeat (one per plant); a long one (the whole move) is built for its solve only
_window_matrix_cached = lru_cache(maxsize=16)(_build_window_matrix)


def _window_matrix(p: DCPlant, Ts: float, W: int):
    return (_window_matrix_cached(p, Ts, W) if W <= 2 * WINDOW
            else _build_window_matrix(p, Ts, W))


def accel_rows(p: DCPlant, Ts: float, n_steps: int, n_vars: int, first: int):
    """``(A_ub, d)``: the configured acceleration limit as rows ``A_ub z ≤ b`` over variables whose
    speeds are ``z[first + 1 + 3 j]`` for the states j = 0..n_steps (state 0 is ``first``'s; with
    ``first = -3`` it is fixed outside the vector: its speed enters ``b`` through ``d``, which
    holds each row's coefficient on it). None when no acceleration limit is configured."""
    if not math.isfinite(p.alpha_cap_rad_s2):
        return None
    rows = np.arange(n_steps)
    col_next = first + 1 + 3 * (rows + 1)
    col_prev = first + 1 + 3 * rows
    D = sp.csr_matrix((np.ones(n_steps), (rows, col_next)), shape=(n_steps, n_vars))
    inside = col_prev >= 0
    D = D - sp.csr_matrix((np.ones(inside.sum()), (rows[inside], col_prev[inside])),
                          shape=(n_steps, n_vars))
    d = np.where(inside, 0.0, -1.0)          # ω_0's coefficient, when ω_0 is fixed outside
    return sp.vstack([D, -D]).tocsr(), np.concatenate([d, -d])


class _WindowModel:
    """The window LP of one (plant, Ts, W) built once in HiGHS: between calls only the right-hand
    side (the start and end states) and θ_W's bound change (1-2 ms a solve against 5 ms through
    ``scipy.optimize.linprog``, which rebuilds and checks the model every time)."""

    def __init__(self, p: DCPlant, Ts: float, W: int, ipm: bool = False):
        import highspy
        A, lb, ub, acc = _window_matrix(p, Ts, W)
        self.n_eq = A.shape[0]
        rows = A if acc is None else sp.vstack([A, acc[0]]).tocsc()
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = rows.shape[1], rows.shape[0]
        c = np.zeros(rows.shape[1])
        c[3 * W - 1] = -1.0
        lp.col_cost_ = c
        lp.col_lower_ = np.where(np.isfinite(lb), lb, -inf)
        lp.col_upper_ = np.where(np.isfinite(ub), ub, inf)
        row_lower = np.zeros(rows.shape[0])
        row_lower[self.n_eq:] = -inf            # the acceleration rows: only an upper bound
        lp.row_lower_ = row_lower
        lp.row_upper_ = np.zeros(rows.shape[0])
        rows = rows.tocsc()
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = rows.indptr
        lp.a_matrix_.index_ = rows.indices
        lp.a_matrix_.value_ = rows.data
        self.h = highspy.Highs()
        self.h.setOptionValue("output_flag", False)
        self.h.setOptionValue("presolve", "off")   # a small LP: presolve costs more than it saves
        if ipm:
            self.h.setOptionValue("solver", "ipm")
        self.h.passModel(lp)
        self.optimal = highspy.HighsModelStatus.kOptimal
        self.theta_col = 3 * W - 1
        self.theta_ub = float(lp.col_upper_[self.theta_col])
        self.acc = acc
        self.rows_eq = np.arange(self.n_eq, dtype=np.int32)
        self.rows_ub = np.arange(self.n_eq, rows.shape[0], dtype=np.int32)
        self.lock = threading.Lock()

    def solve(self, b_eq: np.ndarray, b_ub: "np.ndarray | None", theta_cap: float):
        """The LP's solution vector, or None when it is not optimal (infeasible)."""
        with self.lock:
            h = self.h
            h.changeRowsBounds(self.n_eq, self.rows_eq, b_eq, b_eq)
            if b_ub is not None:
                h.changeRowsBounds(len(b_ub), self.rows_ub, np.full(len(b_ub), -np.inf), b_ub)
            h.changeColBounds(self.theta_col, -np.inf,
                              min(theta_cap, self.theta_ub) if np.isfinite(theta_cap)
                              else self.theta_ub)
            # from the same start every time: the optimal inputs of this LP are not unique, and a
            # start from the last call's basis would make the move depend on the calls before
            h.clearSolver()
            h.run()
            if h.getModelStatus() != self.optimal:
                return None
            return np.array(h.getSolution().col_value)


@lru_cache(maxsize=16)
def _window_model(p: DCPlant, Ts: float, W: int) -> _WindowModel:
    return _WindowModel(p, Ts, W)


def _window_lp(p: DCPlant, Ts: float, x0: np.ndarray, x_end_iw: np.ndarray, W: int,
               theta_cap: float = np.inf):
    """max θ_W (≤ theta_cap) over W steps from x0 to (i, ω) = x_end_iw. Returns (θ_W, X (W+1,3),
    U (W,)) or None when infeasible."""
    d = zoh(p, Ts)
    A, lb, ub, acc = _window_matrix(p, Ts, W)
    nxv = 3 * W
    b = np.empty(nxv + 2)
    b[:nxv] = np.tile(d.ed, W)
    b[:3] += d.Ad @ x0
    b[nxv:] = x_end_iw
    A_ub = b_ub = None
    if acc is not None:                  # |ω_{k+1} − ω_k| ≤ α_cap Ts, ω_0 = x0's
        A_ub, coef = acc
        b_ub = p.alpha_cap_rad_s2 * Ts - coef * x0[1]
    # a long window (the braking ramp of a configured acceleration, the cruise horizon's LP) is a
    # degenerate LP on which the interior point is 4x faster than the simplex (0.4 s against
    # 1.7 s, 1048 steps), built for the one call; without HiGHS's presolve, which on this banded
    # LP only costs (the cruise horizon's LP, 3631 steps on thesis-dc: 0.67 s against 0.84 s and
    # 59 MB of peak memory against 90), and through highspy itself, not scipy.optimize.linprog
    # (whose import alone is ~26 MB of an audit's peak)
    model = (_window_model(p, float(Ts), W) if W <= 2 * WINDOW
             else _WindowModel(p, float(Ts), W, ipm=True))
    z = model.solve(b, b_ub, theta_cap)
    if z is None:
        return None
    Xw = np.vstack([x0, z[:nxv].reshape(-1, 3)])
    return float(Xw[-1, 2]), Xw, z[nxv:]


def _split(g: GreedyPieces, N: int, window: "int | None" = None) -> "tuple[int, int, int]":
    """(a0, W, b0): greedy steps before the window, window length, greedy steps after it."""
    nb = len(g.bx) - 1
    window = g.window if window is None else window
    W = min(window, N)
    if N <= window + 2:
        return 0, N, 0
    a = np.arange(N + 1)
    b = N - a
    wf = g.fwd_omega(a)
    wb = np.where(b <= nb, g.bx[np.minimum(b, nb), 1], np.inf)
    ac = int(np.argmax(wf - wb >= 0.0)) if np.any(wf - wb >= 0.0) else N
    a0 = max(0, ac - W // 2)
    b0 = N - W - a0
    if b0 < 0:
        b0, a0 = 0, N - W
    if b0 > nb:                      # the braking piece is too short: move the window later
        b0 = nb
        a0 = N - W - b0
    return a0, W, b0


def reach(p: DCPlant, Ts: float, N: int) -> float:
    """Farthest forward distance (rad) of the greedy/window family in N steps (memoised)."""
    return _family_reach(greedy_pieces(p, float(Ts)), p, Ts, N)


def _family_reach(g: GreedyPieces, p: DCPlant, Ts: float, N: int) -> float:
    hit = g.memo.get(N)
    if hit is not None:
        return hit
    a0, W, b0 = _split(g, N)
    out = _window_lp(p, Ts, g.fwd(a0), g.bx[b0, :2], W)
    val = -np.inf if out is None else out[0] - g.bx[b0, 2]
    if len(g.memo) >= MEMO_ENTRIES:
        g.memo.clear()
    g.memo[N] = val
    return val


def _estimate_steps(g: GreedyPieces, X: float) -> int:
    """First N at which the greedy pieces joined at their speed crossing reach X (no window).

    For a given N the crossing a_c = min{a : ω_fwd(a) ≥ ω_back(N − a)} is found by bisection (the
    difference grows with a), and the joined distance grows with N: bisection again."""
    fx, bx = g.fx, g.bx
    if g.window > WINDOW:
        # the backward piece stopped early (a configured acceleration): brake as the forward
        # piece accelerates, both at that acceleration
        bx = fx * np.array([1.0, 1.0, -1.0])
    nb = len(bx) - 1
    nf = len(fx) - 1
    step = fx[nf, 2] - fx[nf - 1, 2] if nf >= 1 else 0.0

    def wf(a):
        return fx[min(a, nf), 1]

    def tf(a):
        return fx[min(a, nf), 2] + max(a - nf, 0) * step

    def wb(b):
        return bx[b, 1] if b <= nb else np.inf

    def d0(N):
        lo, hi = 0, N
        if wf(N) < wb(0):
            return -np.inf
        while lo < hi:
            mid = (lo + hi) // 2
            if wf(mid) >= wb(N - mid):
                hi = mid
            else:
                lo = mid + 1
        bc = N - lo
        return -np.inf if bc > nb else tf(lo) - bx[bc, 2]

    lo, hi = 1, 64
    while d0(hi) < X:
        lo, hi = hi, hi * 2
        if hi > 1e15:
            raise RuntimeError(f"no OT estimate for {X:.6g} rad: the greedy pieces never meet")
    while lo < hi:
        mid = (lo + hi) // 2
        if d0(mid) >= X:
            hi = mid
        else:
            lo = mid + 1
    return lo


def estimate_steps_plant(p: DCPlant, Ts: float, X: float) -> int:
    """Cheap estimate of the OT horizon of a forward move over X rad (the greedy pieces joined at
    their speed crossing, no LP)."""
    return 0 if X <= 0.0 else _estimate_steps(greedy_pieces(p, float(Ts)), X)


def estimate_steps(axis: Axis, distance_rad: float, Ts: float) -> int:
    """Cheap estimate of ``min_steps``; ``planner.rapid`` uses it to pick the axes worth an exact
    search."""
    p, _ = oriented_plant(axis, distance_rad)
    return estimate_steps_plant(p, Ts, abs(distance_rad))


def _capped(p: DCPlant, Ts: float, X: float, N: int, window: "int | None" = None):
    """The window LP for exactly X in N steps: (states, inputs) or None if N is too short, or if
    X lies below what the window can shed from the family's farthest reach."""
    g = greedy_pieces(p, float(Ts))
    if N <= 0:
        return None
    a0, W, b0 = _split(g, N, window)
    target = X + g.bx[b0, 2]
    out = _window_lp(p, Ts, g.fwd(a0), g.bx[b0, :2], W, theta_cap=target)
    if out is None or out[0] < target - 1e-9 * max(X, 1.0):
        if out is not None and window in (None, g.window):
            g.memo.setdefault(N, out[0] - g.bx[b0, 2])
        return None
    _, Xw, Uw = out
    U = np.concatenate([g.fwd_u(a0), Uw, g.bu[:b0][::-1]])
    S = simulate(g.d, U, rest_state(p))       # one consistent trajectory through the ZOH model
    return S, U


def _reaching(p: DCPlant, Ts: float, X: float, N: int):
    """A move over exactly X in N steps when the family reaches at least X in N: the window LP,
    widened until it can shed the difference (the farthest reach grows by about a step of top
    speed per step of N, more than a short window can shed when the braking is weak — a
    downward move with gravity — so the capped LP at the fewest N can need a wider window; at
    W = N it is the LP over the whole horizon, whose reachable distances are an interval)."""
    W = greedy_pieces(p, float(Ts)).window
    while True:
        sol = _capped(p, Ts, X, N, W)
        if sol is not None or W >= N:
            return sol
        W = min(2 * W, N)


def _ot_search(p: DCPlant, Ts: float, X: float):
    """(N, states, inputs) of the OT move: the estimate is tried with the end position fixed (one
    LP gives feasibility and the trajectory), then N-1 must be out of reach (a second LP)."""
    if X <= 0.0:
        return 0, rest_state(p)[None, :], np.zeros(0)
    g = greedy_pieces(p, float(Ts))
    tol = 1e-9 * max(X, 1.0)
    N = max(1, _estimate_steps(g, X))
    sol = _capped(p, Ts, X, N)
    n_est = N
    while sol is None:                       # estimate too short: step up
        if reach(p, Ts, N) >= X - tol:       # ... or X is in reach, but not for this window
            sol = _reaching(p, Ts, X, N)
            break
        N += 1
        if N > n_est + 2 * g.window + 100:
            raise RuntimeError(f"OT search for {X:.6g} rad found no feasible N near {n_est}")
        sol = _capped(p, Ts, X, N)
    while N > 1 and reach(p, Ts, N - 1) >= X - tol:    # estimate too long: step down
        N -= 1
        sol = _reaching(p, Ts, X, N)
    while N > 1 and reach(p, Ts, N - 1) >= X - REACH_GAP_RAD * max(X, 1.0):
        # within the family's shortfall of the exact reach: the LP over the whole horizon decides,
        # unless N-1 steps hold a cruise: then the shortfall is the plant's constant one
        lift = cruise_shortfall(p, Ts) if N - 1 >= cruise_horizon(g) else None
        if lift is not None and reach(p, Ts, N - 1) + lift + tol < X - tol:
            break
        shorter = _reaching(p, Ts, X, N - 1)
        if shorter is None:
            break
        N, sol = N - 1, shorter
    if sol is not None and N > n_est + ESTIMATE_SLACK:
        # the family fell far short of the exact reach (a slow electrical time constant against
        # the window: a random machine with L/R = 16 ms needed 1710 steps where 1621 reach): the
        # fewest N lies between the estimate and N, and reachability is monotone in N, so bisect
        # with the LP widened to the whole horizon where needed
        lo = n_est - 1                       # taken as out of reach: the estimate is optimistic
        while N - lo > 1:
            mid = (lo + N) // 2
            shorter = _reaching(p, Ts, X, mid)
            if shorter is None:
                lo = mid
            else:
                N, sol = mid, shorter
    if sol is None:
        raise RuntimeError(f"OT search for {X:.6g} rad: {N} steps reach it, yet no move of "
                           f"exactly that length was found")
    S, U = sol
    S.setflags(write=False)
    U.setflags(write=False)
    return N, S, U


def cruise_horizon(g: GreedyPieces) -> "int | float":
    """The fewest steps from which the family's move holds a cruise at the fixed point, with the
    window inside it: the forward piece settled, the braking piece and the window after it (inf
    when the forward piece never settles)."""
    nf, nb = len(g.fx) - 1, len(g.bx) - 1
    if g.window > WINDOW or nf >= int(MAX_GREEDY_S / g.d.Ts):
        return math.inf
    return nf + nb + 2 * g.window


_shortfall_lock = threading.Lock()


def cruise_shortfall(p: DCPlant, Ts: float) -> "float | None":
    """How far (rad) the family's farthest reach lies below the exact LP's at every horizon of at
    least ``cruise_horizon`` steps; None when there is no such horizon or the LP fails.

    From that horizon on both reaches grow by one cruise step per step: the family's because only
    its forward piece's cruise lengthens (the window LP is translation-invariant in θ), the exact
    LP's because its optimum then cruises at the fixed point too, where a step more adds a cruise
    step (inserting fixed-point steps keeps it feasible; over a stretch that starts and ends in the
    same (i, ω) the summed dynamics tie Σi and Σv to Σω, so no wiggle goes farther than the cruise
    under a speed cap). So the difference is a constant of the plant: one LP over the whole horizon
    at ``cruise_horizon`` instead of one per long move (tests check the constant against the exact
    LP at longer horizons, capped and not, up and down a gravity axis)."""
    g = greedy_pieces(p, float(Ts))
    with _shortfall_lock:
        if g.shortfall is None:
            g.shortfall = _shortfall(g, p, Ts)
    return None if math.isnan(g.shortfall) else g.shortfall


def _shortfall(g: GreedyPieces, p: DCPlant, Ts: float) -> float:
    Nc = cruise_horizon(g)
    if not math.isfinite(Nc):
        return math.nan
    out = _window_lp(p, Ts, rest_state(p), np.array([p.i_rest_a, 0.0]), int(Nc))
    return math.nan if out is None else max(out[0] - _family_reach(g, p, Ts, int(Nc)), 0.0)


_ot_cache: "OrderedDict[tuple, tuple]" = OrderedDict()
_ot_cache_bytes = [0]
_ot_cache_lock = threading.Lock()


def ot_search(p: DCPlant, Ts: float, X: float):
    """(N, states (N+1,3), inputs (N,)) of the OT move forward over X rad (cached by bytes,
    read-only; ``planner.rapid`` keeps the solutions themselves, this spares the second search
    when an OE axis sits at its own OT horizon or a plan asks for N and then the move)."""
    key = (p, float(Ts), round(float(X), 12))
    with _ot_cache_lock:
        hit = _ot_cache.get(key)
        if hit is not None:
            _ot_cache.move_to_end(key)
            return hit
    out = _ot_search(*key)
    size = out[1].nbytes + out[2].nbytes
    with _ot_cache_lock:
        if key not in _ot_cache:
            _ot_cache[key] = out
            _ot_cache_bytes[0] += size
        while len(_ot_cache) > 1 and _ot_cache_bytes[0] > OT_CACHE_BYTES:
            _, old = _ot_cache.popitem(last=False)
            _ot_cache_bytes[0] -= old[1].nbytes + old[2].nbytes
    return out


def clear_cache() -> None:
    """Forget the cached OT moves (the greedy pieces per plant stay)."""
    with _ot_cache_lock:
        _ot_cache.clear()
        _ot_cache_bytes[0] = 0


def min_steps_plant(p: DCPlant, Ts: float, X: float) -> int:
    """OT horizon of a forward move over X rad."""
    return ot_search(p, Ts, X)[0]


def min_steps(axis: Axis, distance_rad: float, Ts: float) -> int:
    """OT horizon: the smallest N in which the axis goes rest to rest over ``distance_rad``."""
    p, _ = oriented_plant(axis, distance_rad)
    return min_steps_plant(p, Ts, abs(distance_rad))


def ot_states(p: DCPlant, Ts: float, X: float, N: int):
    """States (N+1,3) and inputs (N,) of a forward move over X in N steps (N >= min_steps)."""
    n_min, S, U = ot_search(p, Ts, X)
    if N == n_min:
        return S.copy(), U.copy()
    sol = _capped(p, Ts, X, N)
    if sol is None:
        raise RuntimeError(f"OT window infeasible for X={X:.6g} rad in N={N}")
    return sol


def solve_ot(axis: Axis, distance_rad: float, Ts: float):
    """OT move of ``axis`` over ``distance_rad`` (signed shaft rad): AxisSolution, angles from 0."""
    t0 = time.perf_counter()
    p, sgn = oriented_plant(axis, distance_rad)
    N, S, U = ot_search(p, Ts, abs(float(distance_rad)))
    S, U = S * sgn, U * sgn
    traj = make_trajectory(axis, S, U, Ts)
    return AxisSolution(role="OT", n_steps=N, trajectory=traj,
                        copper_loss_j=copper_loss_j(axis.motor.R_ohm, S[:, 0], Ts),
                        solver="ot-greedy-window", solve_time_s=time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# The oracles
# ---------------------------------------------------------------------------------------------

def reach_lp(p: DCPlant, Ts: float, N: int) -> float:
    """Exact farthest forward distance in N steps: the LP over the whole horizon (HiGHS)."""
    d = zoh(p, Ts)
    A, nx = sparse_constraints(d, N, np.ones(3), 1.0)
    n = nx + N
    n_eq = 3 * (N + 1) + 2                      # x_0, dynamics, end i and ω (θ_N free)
    Aeq = A[:n_eq]
    beq = np.concatenate([rest_state(p), np.tile(d.ed, N), [p.i_rest_a, 0.0]])
    lb = np.empty(n)
    ub = np.empty(n)
    lb[:nx].reshape(-1, 3)[:] = [-p.I_max_a, 0.0, -np.inf]
    ub[:nx].reshape(-1, 3)[:] = [p.I_max_a, p.omega_cap_rad_s, np.inf]
    lb[nx:], ub[nx:] = -p.V_max_v, p.V_max_v
    c = np.zeros(n)
    c[3 * N + 2] = -1.0
    A_ub = b_ub = None
    acc = accel_rows(p, Ts, N, n, 0)
    if acc is not None:
        A_ub, coef = acc
        b_ub = np.full(A_ub.shape[0], p.alpha_cap_rad_s2 * Ts)
    from scipy.optimize import linprog
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=Aeq, b_eq=beq, bounds=np.column_stack([lb, ub]),
                  method="highs")
    return -res.fun if res.status == 0 else -np.inf


def qp_feasible_osqp(p: DCPlant, Ts: float, N: int, X: float) -> bool:
    """Feasibility of the QP (5.16) as OSQP reports it (the thesis's TOMPC test)."""
    status, _, _ = OEQP(p, Ts, N).solve(X)
    return status in SOLVED


def qp_feasible_clarabel(p: DCPlant, Ts: float, N: int, X: float) -> bool:
    """Feasibility of the QP (5.16) by Clarabel (interior point): infeasible only when Clarabel
    certifies it (status PrimalInfeasible). Near the boundary it sometimes stops with
    InsufficientProgress on a feasible N; counting only certificates keeps the test monotone in N."""
    return clarabel_states(p, float(Ts), X, int(N), want_status=True) != "PrimalInfeasible"


def default_feasibility():
    """Clarabel when installed (a dependable infeasibility certificate), else OSQP."""
    try:
        import clarabel  # noqa: F401
        return qp_feasible_clarabel
    except ImportError:
        return qp_feasible_osqp


def tompc_min_steps(axis: Axis, distance_rad: float, Ts: float, *, feasible=None,
                    n_guess: "int | None" = None) -> int:
    """Algorithm 1 (TOMPC): smallest N for which the QP (5.16) is feasible, by bisection over N.

    ``feasible(p, Ts, N, X) -> bool`` is the QP feasibility test (default: Clarabel's status when
    installed, else OSQP's; OSQP 1.x hits its iteration limit on this QP at every N tried here)."""
    feasible = feasible or default_feasibility()
    p, _ = oriented_plant(axis, distance_rad)
    X = abs(distance_rad)
    if X == 0.0:
        return 0
    n = n_guess or max(2, int(round(2.0 * math.sqrt(X / p.accel_max_rad_s2) / Ts)))
    lo, hi = 1, n
    while not feasible(p, Ts, hi, X):
        lo, hi = hi + 1, hi * 2
    while lo < hi:
        mid = (lo + hi) // 2
        if feasible(p, Ts, mid, X):
            hi = mid
        else:
            lo = mid + 1
    return lo
