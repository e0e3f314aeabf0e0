"""Minimum-copper-loss PMSM moves with field weakening by sequential convex programming (SCP).

The OE problem of one axis on the planning grid itself (N steps of Ts, voltages held over each
step — the input class that :func:`planner.pmsm_model.simulate_zoh` and the fast-path check
re-simulate):

    min  Σ_k (i_d,k² + i_q,k²)                      (copper loss, (3/2) R Ts of it)
    s.t. x_{k+1} = F(x_k, u_k)                      (RK4 of the dq model (6.14) over Ts)
         current polygon (6.37) at every sample, voltage hexagon (6.36) on every input,
         ω >= 0 (monotone), ω <= ω_cap, |ω_{k+1} - ω_k| <= α_cap Ts (the axis's speed and
         acceleration limits, ``planner.pmsm_limits``), rest at both ends.

The limits are linear in (x, u); only the dynamics are not (the products ω·i of (6.14)). Each
iteration linearises F around the current trajectory (exact Jacobians of the RK4 step,
propagated through its stages) and solves the resulting convex QP with Clarabel (sparse, banded
in time); the defects F(x̄, ū) - x̄⁺ stay in the QP (multiple shooting), so the iterate becomes
dynamically consistent as it converges. A proximal term keeps the steps inside the region where
the linearisation holds (on a slow move's speeds, at its own speed scale: :func:`prox_weights`;
that weight is a trust region's radius, set by the ratio of the merit's actual to predicted
decrease; such a move's defects are judged at its speed scale, a restoration QP closes them). The start is the i_d = 0 QP optimum
(``planner.pmsm_linear``) where it exists, else the axis's own time-optimal move followed by rest
(feasible by construction).

Long moves hold the inputs over blocks of steps (at most MAX_BLOCKS blocks, laid out along the
current's path, so the QP's size does not grow with the move); the limits hold at the block ends,
and where the re-simulated current bulges out of the polygon between them the blocks are laid out
again, then those ends pulled in. The objective is scaled to O(1) (at its natural size Clarabel
left the pinned end state 6e-5 off on long moves and the SCP stalled).

Every candidate is re-simulated from rest and checked by the caller
(``planner.pmsm_fast.verify_held``), exactly like the phase-plane OT; when none passes, the NLP
answers.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from planner.compiled import njit_cached
from planner.pmsm_check import CURRENT_MARGIN_REL as CHECK_MARGIN_REL
from planner.pmsm_check import CURRENT_TOL_REL as CHECK_CIRCLE_TOL_REL
from planner.pmsm_model import (COULOMB_EPS_E_RAD_S, PMSMParams, current_polygon,
                                holding_current_a, param_vector, rk4_step, simulate_zoh,
                                voltage_hexagon)

SUBSTEPS = 4                # RK4 steps per Ts, as the re-simulation check (FINE_SUBSTEPS)
JAC_SUBSTEPS = 1            # ... and for the Jacobians alone: the step (0.1 ms) is 1/70 of the
                            # electrical time constant and ω_e Ts <= 0.2, so RK4 over Ts gives
                            # them to ~1e-6 relative; the defects, hence the answer's dynamics,
                            # stay at SUBSTEPS (_shoot). A quarter of _linearise's cost
MAX_ITER = 10
MAX_ITER_SLOW = 16          # ... on a slow move (prox_weights): its steps are held short
DEFECT_TOL_REL = 1e-6       # a candidate: largest defect below this x the state scale ...
COST_TOL_REL = 5e-4         # ... and the copper loss changed by less than this (the re-simulation
                            # from rest, not the QP's states, is what the caller checks and uses;
                            # at 1e-4 moves whose cost crept by 1-2e-4 per QP took 4 QPs for a
                            # copper loss 1e-4 lower)
PROX_WEIGHT = 1e-3          # proximal weight (per scaled variable², relative to the cost's scale)
SLOW_PEAK_EPS = 50.0        # a move is slow (prox_weights) up to this x ε: the mill's failing Z moves
                            # peaked at 1-23 ε; a lab Z move of 250 mm that is not slow, held so,
                            # went to the NLP
PROX_RELAX = 10.0           # the speeds' proximal weight (prox_weights) a trust region's radius:
                            # lowered by this after a QP whose step the model predicted well ...
RATIO_GOOD = 0.75           # ... (actual / predicted decrease of the merit, cost + MERIT_MU x the
RATIO_POOR = 0.25           # duals' largest x Σ |defect|, above this), raised by it below this,
RATIO_REJECT = 0.1          # and the step rejected below this
MERIT_MU = 2.0
RESTORE_GAIN = 1e4        # a slow move settled but off its dynamics: one QP with every proximal
                            # weight this much higher, whose step closes the defects (the creeping
                            # steps of a slow move each leave ~1e-4 of its speed scale behind)
CAP_MARGIN_REL = 1e-4      # the speed and acceleration limits kept this far inside
CURRENT_MARGIN_REL = 1e-3   # the polygon shrunk by this (the samples are checked, the circle too)
QP_TOL = 1e-8
BULGE_TOL_REL = CURRENT_MARGIN_REL + CHECK_MARGIN_REL - 5e-4   # the current may leave the
                            # shrunk polygon between block ends by this (x I_max, rows normalised
                            # as planner.pmsm_model.current_violation) before those ends are
                            # pulled in: 5e-4 inside what the caller's check allows
U_WEIGHT = 1e-9             # keeps idle inputs determined
EARLY_DEFECT_REL = 1e-3     # an iterate this consistent (largest defect x the state scale) shows
                            # its candidate's bulge: the blocks laid out again, or their ends
                            # pulled in, from it (after convergence, two QPs more each time)
MAX_BLOCKS = 600            # QP size: inputs held over blocks of steps beyond this many
UNIFORM_SHARE = 0.5         # ... laid out by time (this share) and by the current's path


@njit_cached()
def _stage(x, Sm, vd, vq, pv, dx, D):
    """One RK4 stage: dx = f(x, u) of (6.14) (as planner.pmsm_model.state_derivative, ω >= 0
    branch of the Coulomb smoothing) and D = ∂f/∂x · Sm + ∂f/∂u, Sm (4 x 6) = ∂x/∂(x_k, u_k)."""
    R, L, lam, kq, bj, pj, ts, tg, eps = pv
    i_d, i_q, w = x[0], x[1], x[2]
    aw = abs(w) + eps
    dx[0] = (-R * i_d + w * L * i_q + vd) / L
    dx[1] = (-R * i_q - w * L * i_d - w * lam + vq) / L
    dx[2] = kq * i_q - bj * w - pj * (ts * w / aw + tg)
    dx[3] = w
    rl = R / L
    c12 = -i_d - lam / L
    c22 = -bj - pj * ts * eps / (aw * aw)
    for j in range(6):
        s0, s1, s2 = Sm[0, j], Sm[1, j], Sm[2, j]
        D[0, j] = -rl * s0 + w * s1 + i_q * s2
        D[1, j] = -w * s0 - rl * s1 + c12 * s2
        D[2, j] = kq * s1 + c22 * s2
        D[3, j] = s2
    D[0, 4] += 1.0 / L
    D[1, 5] += 1.0 / L


@njit_cached()
def _linearise(X, U, steps, pv, Ts, S):
    """For every block k (``steps[k]`` steps of Ts, input held): the Jacobians of F(x_k, u_k),
    A_k (M, 4, 4) and B_k (M, 4, 2), by propagating the sensitivities through the RK4 stages (the
    same RK4, S substeps per Ts, as simulate_zoh; F itself, at the defects' SUBSTEPS, is
    :func:`_shoot`'s)."""
    M = U.shape[0]
    A = np.empty((M, 4, 4))
    B = np.empty((M, 4, 2))
    h = Ts / S
    x = np.empty(4)
    xt = np.empty(4)
    Sm = np.empty((4, 6))
    St = np.empty((4, 6))
    k1, k2, k3, k4 = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    D1, D2, D3, D4 = np.empty((4, 6)), np.empty((4, 6)), np.empty((4, 6)), np.empty((4, 6))
    for k in range(M):
        x[:] = X[k]
        vd, vq = U[k, 0], U[k, 1]
        Sm[:] = 0.0
        for r in range(4):
            Sm[r, r] = 1.0
        for _ in range(S * steps[k]):
            _stage(x, Sm, vd, vq, pv, k1, D1)
            for r in range(4):
                xt[r] = x[r] + 0.5 * h * k1[r]
                for j in range(6):
                    St[r, j] = Sm[r, j] + 0.5 * h * D1[r, j]
            _stage(xt, St, vd, vq, pv, k2, D2)
            for r in range(4):
                xt[r] = x[r] + 0.5 * h * k2[r]
                for j in range(6):
                    St[r, j] = Sm[r, j] + 0.5 * h * D2[r, j]
            _stage(xt, St, vd, vq, pv, k3, D3)
            for r in range(4):
                xt[r] = x[r] + h * k3[r]
                for j in range(6):
                    St[r, j] = Sm[r, j] + h * D3[r, j]
            _stage(xt, St, vd, vq, pv, k4, D4)
            for r in range(4):
                x[r] = x[r] + (h / 6.0) * (k1[r] + 2.0 * k2[r] + 2.0 * k3[r] + k4[r])
                for j in range(6):
                    Sm[r, j] = Sm[r, j] + (h / 6.0) * (D1[r, j] + 2.0 * D2[r, j]
                                                       + 2.0 * D3[r, j] + D4[r, j])
        A[k] = Sm[:, :4]
        B[k] = Sm[:, 4:]
    return A, B


@njit_cached()
def _shoot(X, U, steps, pv, Ts, S):
    """F(x_k, u_k) (M, 4), the RK4 that :func:`_linearise` differentiates, without the
    sensitivities: the defects of an iterate that may be the answer."""
    M = U.shape[0]
    Fx = np.empty((M, 4))
    h = Ts / S
    for k in range(M):
        x0, x1, x2, x3 = X[k, 0], X[k, 1], X[k, 2], X[k, 3]
        vd, vq = U[k, 0], U[k, 1]
        for _ in range(S * steps[k]):
            x0, x1, x2, x3 = rk4_step(x0, x1, x2, x3, vd, vq, vd, vq, vd, vq, h, pv, False)
        Fx[k, 0], Fx[k, 1], Fx[k, 2], Fx[k, 3] = x0, x1, x2, x3
    return Fx


def _jacobians(X, U, steps, pv, Ts: float):
    """A_k, B_k of :func:`_linearise` at JAC_SUBSTEPS."""
    return _linearise(X, U, steps, pv, Ts, JAC_SUBSTEPS)


class _Structure:
    """The sparsity pattern and constant rows of the QP for one axis over N blocks (of
    ``block_s`` seconds each): variables z = [x_1..x_N (4 each, scaled), u_0..u_{N-1} (2 each,
    scaled)], x_k the state at the start of block k."""

    def __init__(self, p: PMSMParams, N: int, theta_e: float, omega_cap_e: float,
                 alpha_cap_e: float, block_s: np.ndarray):
        self.N = N
        I, V = p.I_max_a, p.V_max_v
        W = max(p.omega_idmin_e, p.base_speed_e, 1.0)
        self.xs = np.array([I, I, W, max(theta_e, 1.0)])        # state scale
        self.us = np.array([V, V])
        nx, nu = 4 * N, 2 * N
        self.nx, self.n = nx, nx + nu
        # limit rows G z <= h (scaled variables)
        Ai, bi = current_polygon(p)
        bi = bi - CURRENT_MARGIN_REL * I * np.hypot(Ai[:, 0], Ai[:, 1]) * (bi > 0)
        Av, bv = voltage_hexagon(p)
        rows, cols, vals, h = [], [], [], []
        r = 0
        ks = np.arange(N - 1)                   # x_1..x_{N-1} (x_N is fixed)
        self.Ai, self.bi = Ai, bi               # the shrunk polygon; its rows first, row j of
                                                # the polygon at x_k is G row j (N-1) + k - 1
        for a, b in zip(Ai, bi):                # polygon on (i_d, i_q)
            for j in (0, 1):
                if a[j] != 0.0:
                    rows.append(r + ks)
                    cols.append(4 * ks + j)
                    vals.append(np.full(N - 1, a[j] * I))
            h.append(np.full(N - 1, b))
            r += N - 1
        rows.append(r + ks)                     # -ω <= 0
        cols.append(4 * ks + 2)
        vals.append(np.full(N - 1, -W))
        h.append(np.zeros(N - 1))
        r += N - 1
        if math.isfinite(omega_cap_e):          # ω <= ω_cap
            rows.append(r + ks)
            cols.append(4 * ks + 2)
            vals.append(np.full(N - 1, W))
            h.append(np.full(N - 1, omega_cap_e))
            r += N - 1
        if math.isfinite(alpha_cap_e):          # ±(ω_{k+1} - ω_k) <= α_cap Ts, k = 0..N-1
            kk = np.arange(N)
            for sgn in (1.0, -1.0):
                # ω_{k+1}: x index k (x_{k+1} is the k-th state block); ω_k: block k-1 (k >= 1)
                rows.append(r + kk)
                cols.append(4 * kk + 2)
                vals.append(np.full(N, sgn * W))
                rows.append(r + kk[1:])
                cols.append(4 * (kk[1:] - 1) + 2)
                vals.append(np.full(N - 1, -sgn * W))
                h.append(alpha_cap_e * block_s)
                r += N
        ku = np.arange(N)
        for a, b in zip(Av, bv):                # hexagon on (v_d, v_q)
            for j in (0, 1):
                if a[j] != 0.0:
                    rows.append(r + ku)
                    cols.append(nx + 2 * ku + j)
                    vals.append(np.full(N, a[j] * V))
            h.append(np.full(N, b))
            r += N
        self.G = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                       np.concatenate(cols))), shape=(r, self.n))
        self.h = np.concatenate(h)
        # where the fixed end state x_N sits in the polygon/ω rows: nowhere (rows cover 1..N-1);
        # in the acceleration rows its ω (0) enters as a constant: nothing to add
        # objective: Σ (i_d² + i_q²) over x_1..x_{N-1} (x_0, x_N are fixed), scaled
        q = np.zeros(self.n)
        diag = np.zeros(self.n)
        steps = block_s / block_s.min()
        w = 0.5 * (steps[:-1] + steps[1:])      # node k's share of the time (trapezoid)
        diag[0:4 * (N - 1):4] = 2.0 * I * I * w
        diag[1:4 * (N - 1):4] = 2.0 * I * I * w
        diag[nx:] = 2.0 * U_WEIGHT * I * I * np.repeat(steps, 2)
        self.cost_diag = diag
        self.q = q
        # the dynamics' sparsity: row block k: x_{k+1} - A_k x_k - B_k u_k = c_k
        kb = np.arange(N)
        r_i, c_i = [], []
        for i in range(4):                      # + x_{k+1}
            r_i.append(4 * kb + i)
            c_i.append(4 * kb + i)
        for i in range(4):                      # - A_k x_k, k >= 1
            for j in range(4):
                r_i.append(4 * kb[1:] + i)
                c_i.append(4 * (kb[1:] - 1) + j)
        for i in range(4):                      # - B_k u_k
            for j in range(2):
                r_i.append(4 * kb + i)
                c_i.append(nx + 2 * kb + j)
        self.eq_rows = np.concatenate(r_i)
        self.eq_cols = np.concatenate(c_i)


def _cost(X: np.ndarray, steps: np.ndarray) -> float:
    """Σ i² over the block ends, weighted by the blocks' lengths (the objective's scale)."""
    w = 0.5 * (steps[:-1] + steps[1:])
    return float(np.sum(w * (X[1:-1, 0] ** 2 + X[1:-1, 1] ** 2)))


def blocks(n_steps: int, max_blocks: int, current: np.ndarray) -> np.ndarray:
    """Steps per block, at most ``max_blocks`` blocks: single steps when there are no more steps
    than that; else blocks that each hold an equal share of UNIFORM_SHARE · time +
    (1 - UNIFORM_SHARE) · the current's path length (``current``: (N+1, 2) i_d, i_q at the
    steps). Where the current moves fast (its ramps at the ends) the blocks are short; equal blocks
    with the first and last 100 steps single bulged out of the polygon between block ends."""
    N = int(n_steps)
    if N <= max_blocks:
        return np.ones(N, dtype=np.int64)
    move = np.hypot(*np.diff(current, axis=0).T)
    density = UNIFORM_SHARE / N + (1.0 - UNIFORM_SHARE) * move / max(move.sum(), 1e-300)
    cum = np.concatenate([[0.0], np.cumsum(density)])
    edge = np.unique(np.searchsorted(cum, np.linspace(0.0, cum[-1], max_blocks + 1)[1:-1]))
    edge = np.concatenate([[0], edge[(edge > 0) & (edge < N)], [N]])
    return np.diff(edge).astype(np.int64)


def solve(p: PMSMParams, theta_e: float, direction: float, n_steps: int, Ts: float,
          X0: np.ndarray, U0: np.ndarray, omega_cap_e: float = math.inf,
          alpha_cap_e: float = math.inf, accept=None):
    """:func:`solve_scp` with Clarabel's iterative refinement of its KKT solves off (the same
    answers, copper within 1e-5, in ~60 % of the time on the mill's long field-weakening moves),
    and on again when that finds nothing (a tenth of the bench's SCP moves)."""
    for refine in (False, True):
        out = solve_scp(p, theta_e, direction, n_steps, Ts, X0, U0, omega_cap_e, alpha_cap_e,
                        accept, refine)
        if out is not None:
            return out
    return None


def solve_scp(p: PMSMParams, theta_e: float, direction: float, n_steps: int, Ts: float,
              X0: np.ndarray, U0: np.ndarray, omega_cap_e: float = math.inf,
              alpha_cap_e: float = math.inf, accept=None, refine: bool = True):
    """The SCP optimum from the start (states X0 (N+1, 4) at k·Ts, held inputs U0 (N, 2)):
    (X, U) at k·Ts, X re-simulated from rest with U held, or None when it does not converge.
    Inputs change at most every block (:func:`blocks`, MAX_BLOCKS, laid out along the start's
    current), the limits hold at the block ends. Where the re-simulated current of a converged
    candidate, or of a nearly consistent iterate (EARLY_DEFECT_REL), bulges out of the polygon
    between block ends (:func:`_bulge`), the blocks are laid out again along its current and the
    SCP goes on from it; after that, the ends of the blocks that still bulge are pulled in by the
    bulge.

    ``accept(X, U)``: the caller's check of a candidate (its answer, or None to go on
    iterating); without one, the first candidate is returned."""
    try:
        import clarabel
    except ImportError:                 # pragma: no cover - clarabel is a dependency
        return None
    N = int(n_steps)
    if N < 3 or X0.shape != (N + 1, 4) or U0.shape != (N, 2):
        return None
    pv = param_vector(p, direction)
    i_hold = holding_current_a(p, direction)
    x_first = np.array([0.0, i_hold, 0.0, 0.0])
    x_last = np.array([0.0, i_hold, 0.0, theta_e])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = QP_TOL
    settings.tol_feas = QP_TOL
    settings.iterative_refinement_enable = bool(refine)
    settings.presolve_enable = False    # (no rows to remove) and data updates allowed
    cost_scale = 2.0 * p.I_max_a ** 2
    # the objective scaled to O(1): at its natural size (~I² N) the pinned end state's rows came
    # back "almost solved" with a defect of 6e-5 on the lab's 4600-17000-step moves
    obj_scale = 1.0 / (cost_scale * N)
    Xf, Uf = X0, U0
    relaid = False
    layout = True
    slow = False
    for it in range(MAX_ITER_SLOW):
        if it >= MAX_ITER and not slow:
            break
        if layout:
            steps = blocks(N, MAX_BLOCKS, Xf[:, :2])
            M = len(steps)
            edge = np.concatenate([[0], np.cumsum(steps)])
            st = _Structure(p, M, theta_e, omega_cap_e, alpha_cap_e, steps * float(Ts))
            X = Xf[edge].copy()
            # a block's input: the mean of the held inputs over it
            U = np.add.reduceat(Uf, edge[:-1], axis=0) / steps[:, None]
            X[0], X[-1] = x_first, x_last
            xs, us = st.xs, st.us
            nx, n = st.nx, st.n
            tight = np.zeros(len(st.h))         # how far each limit row is pulled in (_bulge)
            pin = sp.csc_matrix((np.ones(4), (np.arange(4), 4 * (M - 1) + np.arange(4))),
                                shape=(4, n))
            # the first QP settles against the start's own cost: a start the QP hardly moves
            # (the i_d = 0 move where field weakening lends little; a relaid candidate) passes
            # after one QP, not two
            prev_cost = _cost(X, steps)
            Fx = _shoot(X, U, steps, pv, float(Ts), SUBSTEPS)
            A, B = _jacobians(X, U, steps, pv, float(Ts))
            layout = False
            prox_w = prox_weights(st, X)
            slow = slow or prox_w[2] > 1.0
            # a slow move's defects judged at its own speed scale (the one its proximal weight
            # holds them at) once the caller refused its candidate: at base speed's, a polish
            # converged with speeds off by 1e-6 x base speed per step overshot its target on
            # re-simulation and crept back 3e-5 rad (judged so from the start, the slow moves
            # that passed took 40-50 ms more)
            ds, ds_move = xs, xs / np.sqrt(prox_w[:4])
            mu = 0.0                            # the merit's penalty (MERIT_MU x the largest dual)
            restoring = False
            solver = None
        # scaled: x = xs·x̃, u = us·ũ.  x̃_{k+1} - Ã_k x̃_k - B̃_k ũ_k = c̃_k
        At = A * (1.0 / xs)[None, :, None] * xs[None, None, :]
        Bt = B * (1.0 / xs)[None, :, None] * us[None, None, :]
        c = Fx - np.einsum("kij,kj->ki", A, X[:-1]) - np.einsum("kij,kj->ki", B, U)
        c[0] += A[0] @ X[0]                    # x_0 is fixed: its term moves to the right
        ct = c / xs
        vals = [np.ones(4 * M)]
        vals += [-At[1:, i, j] for i in range(4) for j in range(4)]
        vals += [-Bt[:, i, j] for i in range(4) for j in range(2)]
        Aeq = sp.csc_matrix((np.concatenate(vals), (st.eq_rows, st.eq_cols)), shape=(4 * M, n))
        beq = np.concatenate([ct.ravel(), x_last / xs])     # the end state pinned
        z_bar = np.concatenate([(X[1:] / xs).ravel(), (U / us).ravel()])
        prox = PROX_WEIGHT * cost_scale * prox_w * (RESTORE_GAIN if restoring else 1.0)
        pdiag = obj_scale * (st.cost_diag + 2.0 * prox)
        P = sp.diags(pdiag, format="csc")
        q = obj_scale * (st.q - 2.0 * prox * z_bar)
        Aall = sp.vstack([Aeq, pin, st.G]).tocsc()
        ball = np.concatenate([beq, st.h - tight])
        if (solver is not None and np.array_equal(P.data, kept[0])
                and np.array_equal(Aall.indptr, kept[1]) and np.array_equal(Aall.indices, kept[2])):
            # the same layout and P: new values in the same sparsity (Clarabel keeps its
            # symbolic factorisation and scaling: a fifth of a QP's cost). A new P (the slow
            # moves' proximal weights, prox_weights) gets a new solver: scaled for the old P,
            # Clarabel lost their QPs
            solver.update(q=q, A=Aall.data, b=ball)
        else:
            cones = [clarabel.ZeroConeT(4 * M + 4), clarabel.NonnegativeConeT(len(st.h))]
            solver = clarabel.DefaultSolver(P, q, Aall, ball, cones, settings)
            kept = (P.data.copy(), Aall.indptr.copy(), Aall.indices.copy())
        sol = solver.solve()
        if str(sol.status) not in ("Solved", "AlmostSolved"):
            return None
        last = (X, U, Fx, A, B, prev_cost)
        d_last = np.abs(Fx - X[1:]) / xs
        z = np.asarray(sol.x)
        trust = prox_w[2] > 1.0                 # a slow move's speed weight: a trust region
        if trust:
            mu = max(mu, MERIT_MU * float(np.max(np.abs(np.asarray(sol.z)[:4 * M]), initial=0.0)))
        X = np.vstack([x_first, z[:nx].reshape(M, 4) * xs])
        U = z[nx:].reshape(M, 2) * us
        cost = _cost(X, steps)
        # the defects first (no sensitivities): an iterate that is the answer needs no Jacobians
        Fx = _shoot(X, U, steps, pv, float(Ts), SUBSTEPS)
        d_new = np.abs(Fx - X[1:]) / xs
        defect = float(np.max(d_new / (ds / xs)))
        # the trust region's ratio test on the merit (the QP's objective without its proximal
        # term + mu Σ |defect|, scaled as the QP): the QP's linearised dynamics predict no defect
        relaxed = False
        if trust and not restoring:
            f_new = obj_scale * (0.5 * st.cost_diag @ z ** 2)
            f_last = obj_scale * (0.5 * st.cost_diag @ z_bar ** 2)
            pred = f_last + mu * d_last.sum() - f_new
            ared = pred - mu * d_new.sum()
            ratio = ared / pred if pred > 1e-12 * max(f_last, 1e-300) else 1.0
            if ratio < RATIO_POOR:
                raised = prox_weights(st, last[0], prox_w[2] * PROX_RELAX)
                if raised[2] > prox_w[2]:
                    if ratio < RATIO_REJECT:
                        # the linearisation did not hold over the step: back to the last
                        # iterate, its speeds held PROX_RELAX times more stiffly
                        X, U, Fx, A, B, prev_cost = last
                        prox_w = raised
                        continue
                    prox_w = raised
            elif ratio > RATIO_GOOD:
                # the linearisation held: the next step may be longer (and the cost's change is
                # the trust region's, not the optimum's: not settled)
                prox_w = prox_weights(st, X, prox_w[2] / PROX_RELAX)
                relaxed = True
        restoring = False
        settled = not relaxed and abs(cost - prev_cost) <= COST_TOL_REL * max(cost, 1e-12)
        prev_cost = cost
        if settled and defect > DEFECT_TOL_REL and prox_w[2] > 1.0:
            restoring = True
        if not (settled and defect <= DEFECT_TOL_REL):
            if M < N and defect <= EARLY_DEFECT_REL:
                # a nearly consistent iterate whose current already bulges out between block
                # ends, as its candidate would: lay the blocks out again (or pull their ends
                # in) now, not after the SCP has converged on them
                Uf = np.repeat(U, steps, axis=0)
                Xf = simulate_zoh(p, x_first, Uf[:, 0], Uf[:, 1], Ts, SUBSTEPS, direction)
                pull, worst = _bulge(st, Xf, edge)
                if worst > BULGE_TOL_REL:
                    if not relaid:
                        relaid = layout = True
                        continue
                    tight += pull
            A, B = _jacobians(X, U, steps, pv, float(Ts))
            continue
        Uf = np.repeat(U, steps, axis=0)
        Xf = simulate_zoh(p, x_first, Uf[:, 0], Uf[:, 1], Ts, SUBSTEPS, direction)
        pull, worst = _bulge(st, Xf, edge)
        if worst <= BULGE_TOL_REL:
            out = (Xf, Uf) if accept is None else accept(Xf, Uf)
            if out is not None:
                return out
            if prox_w[2] > 1.0:
                dip = _speed_dip(st, Xf, edge) if M < N else None
                if dip is not None:
                    # a slow move whose speed dips below zero between block ends (the caller
                    # refuses the motion's reversal): those ends' speeds held above the dip
                    tight += dip
                if dip is not None or ds is xs:
                    ds = ds_move
                    restoring = True    # (a step to the pulled rows: no ratio test)
                    A, B = _jacobians(X, U, steps, pv, float(Ts))
                    continue
            if worst <= BULGE_TOL_REL * 1e-3:
                return None             # the check fails for another reason: nothing to pull
        if not relaid and M < N:
            relaid = layout = True
        else:
            tight += pull
            A, B = _jacobians(X, U, steps, pv, float(Ts))
    return None


def prox_weights(st: _Structure, X: np.ndarray, gain: float = math.inf) -> np.ndarray:
    """The proximal term's weight per QP variable, relative to PROX_WEIGHT: 1, but on the speeds
    of a move whose peak speed is at most SLOW_PEAK_EPS x the Coulomb smoothing's ε, (the state
    scale's speed, st.xs: base speed, / that peak)², at most ``gain``. The term keeps each step
    where the linearisation holds, and on a slow move the speeds' nonlinearity lies at the move's
    own speeds: the Coulomb torque T_s ω/(ω + ε) of pmsm_model is concave, its tangent overstates
    it, and on 0.1-4 mm Z moves of the mill in 0.26-0.5 s (gravity pulling) the QPs bought
    braking friction that is not there, their defects cycling at 1e-4-6e-3 for MAX_ITER QPs."""
    w = np.ones(st.n)
    peak = max(float(X[:, 2].max()), COULOMB_EPS_E_RAD_S)
    if peak <= SLOW_PEAK_EPS * COULOMB_EPS_E_RAD_S:
        w[2:st.nx:4] = max(1.0, min((st.xs[2] / peak) ** 2, gain))
    return w


def _speed_dip(st: _Structure, Xf: np.ndarray, edge: np.ndarray) -> "np.ndarray | None":
    """Where the re-simulated speed (Xf, every step) falls below zero between two block ends:
    the pull on the ω >= 0 rows (after the polygon's) at the ends of those blocks, by the dip
    (rad/s); None where it does not."""
    dip = np.maximum(-np.minimum.reduceat(Xf[:-1, 2], edge[:-1]), 0.0)     # per block
    if not np.any(dip > 0.0):
        return None
    M = len(edge) - 1
    pull = np.zeros(len(st.h))
    r0 = len(st.bi) * (M - 1)                           # node k's row: r0 + k - 1
    pull[r0:r0 + M - 1] = np.maximum(dip[:-1], dip[1:])
    return pull


def _bulge(st: _Structure, Xf: np.ndarray, edge: np.ndarray) -> "tuple[np.ndarray, float]":
    """Where the re-simulated current (Xf, every step) leaves the shrunk polygon between two
    block ends: the pull on the limit rows (G's first rows, at the ends of those blocks) that
    makes up for it, and the largest excess (x I_max, rows normalised as
    planner.pmsm_model.current_violation); infinite where the current also leaves the circle by
    more than the caller's check allows (near the polygon's corners a bulge within BULGE_TOL_REL
    can: the candidate would fail there, the same pull mends it)."""
    M = len(edge) - 1
    g = Xf[:, :2] @ st.Ai.T - st.bi                     # (N+1, rows), <= 0 inside
    # a block's samples are edge[k] .. edge[k+1]; the largest excess over each block
    over = np.maximum(np.maximum.reduceat(g[:-1], edge[:-1], axis=0), g[edge[1:]])
    over = np.maximum(over, 0.0)
    norm = np.maximum(np.abs(st.Ai[:, 1]), 1.0)         # the β of the chord rows
    worst = float((over / norm).max(initial=0.0)) / st.xs[0]
    if worst > 0.0 and np.max(np.hypot(Xf[:, 0], Xf[:, 1])) > st.xs[0] * (1.0 + CHECK_CIRCLE_TOL_REL):
        worst = math.inf
    # node k (1..M-1) is the end of blocks k-1 and k
    node = np.maximum(over[:-1], over[1:])              # (M-1, rows)
    pull = np.zeros(len(st.h))
    pull[:node.size] = node.T.ravel()
    return pull, worst
