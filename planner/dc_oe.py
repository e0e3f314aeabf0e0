"""Optimal-energy (OE) move of a DC axis: the QP of thesis (5.16) (``planner.dc_common``) and its
fast exact paths.

* ``solve_fast`` — exact without a general QP solver. Eliminating the input, ``u_k`` is fixed by
  ``i_{k+1}`` and the state, and the mechanical state ``[ω, θ]`` is affine in the current sequence,
  so the end conditions are two linear equations ``W c = r`` on the free currents ``c``. Dropping
  the voltage and speed constraints leaves ``min ‖c‖² s.t. W c = r, |c| ≤ I_max``, whose solution is
  ``c = clip(Wᵀμ, ±I_max)`` with ``μ ∈ ℝ²`` found by a (semismooth) Newton method on the concave
  dual. If that relaxed optimum also satisfies ``|u| ≤ V_max`` and ``ω ≥ 0`` it is the optimum of
  the full problem (the optimum of a relaxation that is feasible for the original is optimal for
  it); otherwise the violated rows join the dual (a few, else it gives up).
* ``solve_active_set`` — a primal-dual active set on the sparse formulation, for the nearly
  time-optimal moves with long stretches at the voltage limit.
* the fallbacks: Clarabel on the sparse QP, a blend with the OT move, OSQP. Tests check the exact
  paths against Clarabel.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from planner import dc_ot, dc_riccati
from planner.dc_common import (SOLVED, V_WEIGHT, CurrentForm, clarabel_states, copper_loss_j,
                               current_form, make_trajectory, oe_qp, oriented_plant,
                               sparse_constraints)
from planner.dc_model import (DCDiscrete, DCPlant, first_order_recursion, rest_state, simulate,
                              zoh)
from planner.machine import Axis
from planner.plan import AxisSolution

CLARABEL_MAX_STEPS = 8000  # beyond this the interior-point fallback takes many seconds: blend

# ---------------------------------------------------------------------------------------------
# The fast exact path
# ---------------------------------------------------------------------------------------------

def states_from_currents(cf: CurrentForm, i: np.ndarray, omega0: float = 0.0):
    """ω and θ (from 0) for a current sequence i[0..N]; and the inputs u[0..N-1]."""
    drive_w = cf.g0w * i[:-1] + cf.g1w * i[1:] + cf.hw
    w_rest = first_order_recursion(cf.f, omega0, drive_w)      # ω_{k+1} = f ω_k + drive_w[k]
    omega = np.concatenate([[omega0], w_rest])
    dtheta = cf.m * omega[:-1] + cf.g0t * i[:-1] + cf.g1t * i[1:] + cf.ht
    theta = np.concatenate([[0.0], np.cumsum(dtheta)])
    u = (i[1:] - cf.a11 * i[:-1] - cf.a12 * omega[:-1] - cf.e1) / cf.b1
    return omega, theta, u


@lru_cache(maxsize=4)          # 2 x N floats each: only the fallback paths use it
def _end_map(p: DCPlant, Ts: float, n_steps: int):
    """W (2 x (N-1)): effect of the free currents i_1..i_{N-1} on (ω_N, θ_N); and the response
    (ω_N, θ_N) to i_0 = i_N = i_rest alone (all free currents zero)."""
    cf = current_form(zoh(p, Ts))
    N = n_steps
    # ω_N = Σ_k f^{N-1-k} (g0 i_k + g1 i_{k+1} + h);  powers f^0..f^{N-1}
    fp = cf.f ** np.arange(N)                 # fp[j] = f^j
    # coefficient of i_j in ω_N: g0 f^{N-1-j} (j<=N-1) + g1 f^{N-j} (j>=1)
    j = np.arange(1, N)
    Ww = cf.g0w * fp[N - 1 - j] + cf.g1w * fp[N - j]
    # θ_N = Σ_k [m ω_k + g0t i_k + g1t i_{k+1} + ht]; ω_k depends on i_j for j <= k:
    # coefficient of i_j in Σ_{k=0}^{N-1} ω_k = g0w S(N-1-j) + g1w S(N-j),  S(n) = Σ_{l<n} f^l
    S = np.concatenate([[0.0], np.cumsum(fp)])          # S[n] = Σ_{l<n} f^l, n = 0..N
    Wt = cf.m * (cf.g0w * S[N - 1 - j] + cf.g1w * S[N - j]) + cf.g0t + cf.g1t
    W = np.vstack([Ww, Wt])
    return cf, W


class _Rows:
    """Rows of the voltage and speed constraints as affine functions of the free currents.

    ``u_k = (i_{k+1} − a11 i_k − a12 ω_k − e1)/b1`` and ``ω_k`` are affine in c = i_1..i_{N-1};
    ``row(kind, k)`` returns the coefficient vector (the base values come from c = 0).
    """

    def __init__(self, cf: CurrentForm, N: int):
        self.cf, self.N = cf, N
        self.fp = cf.f ** np.arange(N + 1)
        self.j = np.arange(1, N)

    def domega(self, k: int) -> np.ndarray:
        """∂ω_k/∂i_j for j = 1..N-1."""
        cf, j, fp = self.cf, self.j, self.fp
        g = np.zeros(self.N - 1)
        m1 = j <= k - 1
        g[m1] += cf.g0w * fp[k - 1 - j[m1]]
        m2 = j <= k
        g[m2] += cf.g1w * fp[k - j[m2]]
        return g

    def du(self, k: int) -> np.ndarray:
        cf = self.cf
        g = -cf.a12 * self.domega(k)
        if 1 <= k + 1 <= self.N - 1:
            g[k] += 1.0                      # i_{k+1} is c[k]
        if 1 <= k <= self.N - 1:
            g[k - 1] -= cf.a11               # i_k is c[k-1]
        return g / cf.b1


def _dual_box_qp(M: np.ndarray, b: np.ndarray, n_eq: int, bound: float, y0: np.ndarray,
                 tol: float, max_iter: int = 200):
    """max_y q(y) = ½‖c‖² − yᵀ(M c − b), c = clip(Mᵀy, ±bound), y[n_eq:] ≥ 0: the dual of
    min ½‖c‖² s.t. M[:n_eq] c = b[:n_eq], M[n_eq:] c ≥ b[n_eq:], |c| ≤ bound.
    Projected Newton with backtracking. Returns (y, c, converged)."""
    m = len(b)
    y = y0.copy()
    y[n_eq:] = np.maximum(y[n_eq:], 0.0)
    bs = np.abs(b) + 1.0

    def q_of(yy):
        z = M.T @ yy
        cc = np.clip(z, -bound, bound)
        return 0.5 * (cc @ cc) - yy @ (M @ cc - b), cc, z

    q, c, z = q_of(y)
    for _ in range(max_iter):
        g = b - M @ c                               # ∇q
        # optimality: equality residual, and for ν: g ≤ 0 where ν = 0, g = 0 where ν > 0
        pg = g.copy()
        ineq = np.arange(m) >= n_eq
        at0 = ineq & (y <= 0.0) & (g <= 0.0)
        pg[at0] = 0.0
        if np.all(np.abs(pg) <= tol * bs):
            return y, c, True
        free_c = np.abs(z) < bound
        act = ~at0
        Mf = M[act][:, free_c]
        H = Mf @ Mf.T
        # Levenberg-Marquardt safeguard: a row that only touches clipped currents makes the
        # generalised Hessian singular (the dual is linear along it); a larger damping turns the
        # step towards the gradient, which always ascends.
        scale_h = np.trace(H) / max(len(H), 1) + 1e-300
        damping = 1e-12
        moved = False
        while damping < 1e6:
            try:
                d_act = np.linalg.solve(H + damping * scale_h * np.eye(len(H)), g[act])
            except np.linalg.LinAlgError:
                damping *= 100.0
                continue
            d = np.zeros(m)
            d[act] = d_act
            t = 1.0
            while t >= 1e-8:
                y1 = y + t * d
                y1[n_eq:] = np.maximum(y1[n_eq:], 0.0)
                q1, c1, z1 = q_of(y1)
                if q1 > q:
                    moved = True
                    break
                t *= 0.5
            if moved:
                break
            damping *= 100.0
        if not moved:        # stalled at rounding level: accept a residual of 1e-9 (relative)
            pg_ok = np.all(np.abs(pg) <= 1e-9 * (np.abs(b).max() + 1.0))
            return y, c, bool(pg_ok)
        y, q, c, z = y1, q1, c1, z1
    g = b - M @ c
    g[(np.arange(m) >= n_eq) & (y <= 0.0) & (g <= 0.0)] = 0.0
    return y, c, bool(np.all(np.abs(g) <= 1e-9 * (np.abs(b).max() + 1.0)))


MAX_ACTIVE_ROWS = 240


def blend_with_ot(p: DCPlant, Ts: float, X: float, n_steps: int, i_relaxed: np.ndarray):
    """A feasible OE move when the exact fast path gives up (nearly time-optimal moves).

    Both the axis's own OT move over X followed by standing at the target until step N, and the
    relaxed optimum (voltage rows dropped) satisfy the dynamics and the end conditions, so every
    convex combination does; the largest weight on the relaxed optimum that keeps |u| <= V_max and
    ω >= 0 gives a move within every limit whose copper loss is at most the OT move's (convexity).
    Not the exact optimum (measured: 5-120 % above it when the relaxed optimum is far from
    feasible), only used without Clarabel. Returns (states, inputs) or None."""
    try:
        n_own, S1, U1 = dc_ot.ot_search(p, Ts, X)
    except (ValueError, RuntimeError):
        return None
    if n_own > n_steps:
        return None
    # the axis's own OT move, then standing at the target (rest is an equilibrium) until N
    pad = n_steps - n_own
    S1 = np.vstack([S1, np.repeat(S1[-1:], pad, axis=0)])
    U1 = np.concatenate([U1, np.full(pad, p.v_rest_v)])
    cf, _ = _end_map(p, float(Ts), int(n_steps))
    w2, t2, U2 = states_from_currents(cf, i_relaxed)
    S2 = np.column_stack([i_relaxed, w2, t2])
    V = p.V_max_v
    alpha = 1.0
    dU = U2 - U1
    with np.errstate(divide="ignore", invalid="ignore"):
        hi = np.where(dU > 0, (V - U1) / dU, np.inf)
        lo = np.where(dU < 0, (-V - U1) / dU, np.inf)
        dw = S2[:, 1] - S1[:, 1]
        wl = np.where(dw < 0, -S1[:, 1] / dw, np.inf)
    alpha = float(np.clip(min(alpha, hi.min(), lo.min(), wl.min()), 0.0, 1.0))
    S = alpha * S2 + (1 - alpha) * S1
    U = np.clip(alpha * U2 + (1 - alpha) * U1, -V, V)
    S[:, 1] = np.maximum(S[:, 1], 0.0)
    return S, U


def solve_fast(p: DCPlant, Ts: float, X: float, n_steps: int, tol: float = 1e-9):
    """``(solution, relaxed)``: the exact OE optimum (states (N+1,3), inputs (N,)) by the
    current-form dual active set, or None when it does not converge or would need more than
    MAX_ACTIVE_ROWS voltage/speed rows (a move that is nearly time-optimal itself); in that last
    case ``relaxed`` holds the currents (N+1,) of the last relaxed iterate (the start of
    ``solve_active_set``), else None."""
    N = n_steps
    if N < 3:
        return None, None
    cf, W = _end_map(p, float(Ts), int(N))
    ir = p.i_rest_a
    base = np.zeros(N + 1)
    base[0] = base[-1] = ir
    w0, t0, u0 = states_from_currents(cf, base)
    r = np.array([0.0 - w0[-1], X - t0[-1]])
    rows = _Rows(cf, N)
    V = p.V_max_v
    vtol = tol * V + 1e-9
    wtol = 1e-9 * max(p.omega_top_rad_s, 1.0)
    M = W.copy()
    b = r.copy()
    keys: "set[tuple[str, int]]" = set()
    y = np.linalg.solve(W @ W.T, r)
    i = base.copy()
    for _ in range(12):
        y, c, ok = _dual_box_qp(M, b, 2, p.I_max_a, y, tol=1e-11)
        if not ok:
            return None, None
        i[1:-1] = c
        omega, theta, u = states_from_currents(cf, i)
        viol_hi = np.flatnonzero(u > V + vtol)
        viol_lo = np.flatnonzero(u < -V - vtol)
        viol_w = np.flatnonzero(omega < -wtol)
        if not (len(viol_hi) or len(viol_lo) or len(viol_w)):
            if abs(omega[-1]) > 1e-6 or abs(theta[-1] - X) > 1e-8 * max(abs(X), 1.0):
                return None, None
            return (np.column_stack([i, np.maximum(omega, 0.0), theta]), u), None
        # a long saturated stretch: give up before building hundreds of O(N) rows (measured:
        # up to 0.9 s wasted at N = 13000 before the budget check below tripped)
        n_new = sum(1 for kind, idx in (("u+", viol_hi), ("u-", viol_lo), ("w", viol_w))
                    for k in idx if (kind, int(k)) not in keys)
        if len(keys) + n_new > MAX_ACTIVE_ROWS:
            return None, i.copy()
        new_rows, new_b = [], []
        for kind, idx in (("u+", viol_hi), ("u-", viol_lo), ("w", viol_w)):
            for k in idx:
                key = (kind, int(k))
                if key in keys:
                    continue
                keys.add(key)
                if kind == "u+":          # u_k <= V  ->  -du·c >= -(V - u0_k)
                    new_rows.append(-rows.du(k)); new_b.append(-(V - u0[k]))
                elif kind == "u-":        # u_k >= -V ->  du·c >= -V - u0_k
                    new_rows.append(rows.du(k)); new_b.append(-V - u0[k])
                else:                     # ω_k >= 0  ->  dω·c >= -ω0_k
                    new_rows.append(rows.domega(k)); new_b.append(-w0[k])
        if not new_rows or len(keys) > MAX_ACTIVE_ROWS:
            return None, i.copy()
        M = np.vstack([M, np.array(new_rows)])
        b = np.concatenate([b, new_b])
        y = np.concatenate([y, np.zeros(len(new_rows))])
    return None, None


def solve_active_set(p: DCPlant, Ts: float, X: float, n_steps: int, i_start: np.ndarray,
                     max_iter: int = 15):
    """Exact OE optimum of the sparse QP (5.16) by a primal-dual active set (semismooth Newton),
    for the nearly time-optimal moves the dual fast path gives up on; or None.

    Each iteration fixes the active bounds and solves the equality-constrained KKT system of the
    sparse formulation (banded; SuperLU), then moves every bound whose multiplier has the wrong
    sign out and every violated bound in. It starts from the relaxed optimum's violated voltage
    rows (the long saturated stretch), so measured it ends in 5-7 iterations; when it stops with
    unchanged sets the KKT conditions hold to rounding, i.e. it is the optimum. None when the
    KKT system is singular (an over-determined guess) or it does not settle: Clarabel decides.
    Same cost as the Clarabel path (including the V_WEIGHT conditioning term)."""
    import scipy.sparse.linalg as spla
    N = n_steps
    d = zoh(p, Ts)
    w_top = max(p.omega_top_rad_s, 1e-9)
    scale = np.array([p.I_max_a, w_top, w_top * N * Ts])
    A, nx = sparse_constraints(d, N, scale, p.V_max_v)
    n = nx + N
    n_eq = 3 * (N + 1) + 3
    E = A[:n_eq].tocsc()
    beq = np.concatenate([rest_state(p) / scale, np.tile(d.ed / scale, N),
                          [p.i_rest_a / scale[0], 0.0, X / scale[2]]])
    # cost Σ i² + V_WEIGHT Σ u² in scaled variables, divided by I_max²
    diag = np.zeros(n)
    diag[0:nx:3] = 2.0
    diag[nx:] = 2.0 * V_WEIGHT * (p.V_max_v / p.I_max_a) ** 2
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    lo_s, hi_s = lo[:nx].reshape(-1, 3), hi[:nx].reshape(-1, 3)
    lo_s[1:N, 0], hi_s[1:N, 0], lo_s[1:N, 1] = -1.0, 1.0, 0.0   # x_0, x_N fixed by equalities
    lo[nx:], hi[nx:] = -1.0, 1.0
    cf, _ = _end_map(p, float(Ts), int(N))
    _, _, u_start = states_from_currents(cf, i_start)
    up = np.zeros(n, bool)
    dn = np.zeros(n, bool)
    up[nx:], dn[nx:] = u_start > p.V_max_v, u_start < -p.V_max_v
    tol = 1e-10
    for _ in range(max_iter):
        free = np.flatnonzero(~(up | dn))
        z_act = np.zeros(n)
        z_act[up], z_act[dn] = hi[up], lo[dn]
        Ef = E[:, free]
        K = sp.bmat([[sp.diags(diag[free]), Ef.T], [Ef, None]], format="csc")
        rhs = np.concatenate([np.zeros(len(free)), beq - E @ z_act])
        try:
            sol = spla.splu(K).solve(rhs)
        except RuntimeError:                 # singular: the guessed active set over-determines
            return None
        if not np.all(np.isfinite(sol)):
            return None
        z = z_act.copy()
        z[free] = sol[:len(free)]
        g = -(diag * z + E.T @ sol[len(free):])      # bound multipliers: μ_hi − μ_lo
        new_up = np.where(up, g > 0, z > hi + tol)
        new_dn = np.where(dn, g < 0, z < lo - tol)
        if np.array_equal(new_up, up) and np.array_equal(new_dn, dn):
            U = np.clip(z[nx:] * p.V_max_v, -p.V_max_v, p.V_max_v)
            S = simulate(d, U, rest_state(p))
            ok = (np.abs(S[:, 0]).max() <= p.I_max_a * (1 + 1e-9)
                  and S[:, 1].min() >= -1e-9 * w_top
                  and abs(S[-1, 1]) <= 1e-6 and abs(S[-1, 2] - X) <= 1e-8 * max(X, 1.0)
                  and abs(S[-1, 0] - p.i_rest_a) <= 1e-6 * p.I_max_a)
            return (S, U) if ok else None
        up, dn = new_up, new_dn
    return None


def solve_oe_states(axis: Axis, distance_rad: float, n_steps: int, Ts: float, *,
                    method: str = "auto", riccati_iter: "int | None" = None):
    """OE states (N+1,3) and inputs (N,) in the move's own sign, θ from 0; and the solver name.

    ``method``: "auto" — when N is this axis's own OT horizon, the OT trajectory (the feasible set
    is then a sliver around it); else the O(N) Riccati active set (``planner.dc_riccati``, exact);
    if it gives up, the other exact paths (the current-form dual, the sparse active set, Clarabel
    when installed), then ``blend_with_ot`` (feasible, not minimal), last OSQP; the paths that do
    not know the configured speed/acceleration caps only for an axis without them. "sparse" is
    that chain without the Riccati path (the benchmark's baseline); "riccati", "fast",
    "active-set", "clarabel" and "osqp" force one solver (the tests' oracles). Raises
    RuntimeError when nothing works. ``riccati_iter``: the Riccati active set's iterations before
    it hands over to its interior point (default ``dc_riccati.MAX_ITER``).
    """
    p, sgn = oriented_plant(axis, distance_rad)
    X = abs(distance_rad)
    N = int(n_steps)
    auto = method == "auto"
    plain = not p.capped
    out = None
    name = ""
    try:
        at_ot_horizon = (auto and dc_ot.estimate_steps_plant(p, Ts, X) >= N - 2
                         and dc_ot.min_steps_plant(p, Ts, X) == N)
    except (ValueError, RuntimeError):          # no fast OT for this plant: the QPs decide
        at_ot_horizon = False
    if at_ot_horizon:
        out = dc_ot.ot_states(p, Ts, X, N)
        name = "oe-at-ot-horizon"
    if out is None and method in ("auto", "riccati"):
        out = dc_riccati.solve(p, float(Ts), X, N, max_iter=riccati_iter or dc_riccati.MAX_ITER)
        name = "oe-riccati"
    if method == "sparse":                      # the same chain without the Riccati path
        auto = True
    relaxed = None
    if out is None and (method in ("fast", "active-set") or (auto and plain)):
        out, relaxed = solve_fast(p, Ts, X, N)
        name = "oe-fast"
    if out is None and relaxed is not None and (method == "active-set" or auto):
        out = solve_active_set(p, float(Ts), X, N, relaxed)
        name = "oe-active-set"
    # with configured caps Clarabel is the only other solver that knows them: at any horizon
    if out is None and (method == "clarabel" or (auto and (N <= CLARABEL_MAX_STEPS or not plain))):
        out = clarabel_states(p, float(Ts), X, N)
        name = "oe-clarabel"
    if out is None and auto and plain and relaxed is not None:
        out = blend_with_ot(p, Ts, X, N, relaxed)
        name = "oe-blend"
    if out is None and (method == "osqp" or (auto and plain)):
        qp = oe_qp(p, float(Ts), N)
        status, Z, U = qp.solve(X)
        if status in SOLVED and Z is not None:
            out = (Z, U)
            name = "oe-osqp"
    if out is None:
        raise RuntimeError(f"axis {axis.name}: no OE solution for {distance_rad:.6g} rad in "
                           f"{n_steps} steps")
    Xs, U = out
    return Xs * sgn, U * sgn, name


def solve_oe(axis: Axis, distance_rad: float, n_steps: int, Ts: float, *, method: str = "auto"):
    """OE move of ``axis`` over ``distance_rad`` (signed shaft rad) in exactly ``n_steps`` of Ts
    (``method`` as in :func:`solve_oe_states`).

    Trajectory angles start at 0 (``planner.rapid`` offsets them by the start position)."""
    t0 = time.perf_counter()
    S, U, name = solve_oe_states(axis, distance_rad, n_steps, Ts, method=method)
    traj = make_trajectory(axis, S, U, Ts)
    return AxisSolution(role="OE", n_steps=int(n_steps), trajectory=traj,
                        copper_loss_j=copper_loss_j(axis.motor.R_ohm, S[:, 0], Ts), solver=name,
                        solve_time_s=time.perf_counter() - t0)
