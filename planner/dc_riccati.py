"""The DC OE QP (5.16) in O(N): a Riccati recursion over the steps, the active set by a
primal-dual iteration.

The input is eliminated as in ``planner.dc_oe``'s current form: the decision at step ``k`` is the
next current ``v_k = i_{k+1}``, and the state ``x_k = [i_k, ω_k, θ_k]`` moves by
``x_{k+1} = A x_k + b v_k + e``; the cost is ``Σ v_k²`` (the end currents are fixed, so this is
the QP's ``Σ i_k²`` up to a constant). Every limit of the QP is one row at one step, affine in
``(x_k, v_k)`` with a non-zero coefficient on ``v_k``:

* current ``i_{k+1} ∈ [−I_max, I_max]``, voltage ``u_k ∈ [−V_max, V_max]``,
* speed ``ω_{k+1} ∈ [0, ω_cap]`` (``ω ≥ 0``: monotone motion; ``ω_cap`` a configured axis speed),
* acceleration ``ω_{k+1} − ω_k ∈ [−α_cap Ts, α_cap Ts]`` (a configured axis acceleration),

(the last step's input is the fixed end current; its voltage and acceleration rows are moved to
the step before, through the dynamics). A step can therefore hold at most one active row, and an
active row fixes its input as an affine function of the state, ``v_k = K_k x_k + κ_k``: for a
given active set, the equality-constrained QP is a linear-quadratic problem whose value function
``x^T P_k x + 2 p_k^T x`` follows backwards in ``O(N)`` (3x3 matrices), with the end conditions
``ω_N = 0, θ_N = X`` as a terminal linear term ``ν`` (two numbers, found by one 2x2 solve since
the end state is affine in ``ν``). The multiplier of an active row is read from the gradient of
the cost-to-go with respect to its input. The primal-dual active set (add the violated rows, drop
those whose multiplier has the wrong sign) stops when nothing changes: then the KKT conditions of
the convex QP hold, i.e. it is the optimum (tests compare it with Clarabel on the full horizon).
"""

from __future__ import annotations

import threading

import numpy as np

from planner.dc_common import current_form
from planner.dc_model import DCPlant, rest_state, simulate, zoh

MAX_ITER = 60
VIOL_RTOL = 1e-10          # a row counts as violated beyond this fraction of its scale
MULT_RTOL = 1e-10          # an active row is dropped when its multiplier is this far on the wrong side


def _sweeps_py(A, b, e, x0, N, act_row, act_hi, c, d, e0, lo, hi, i_end, K, k0, kG, bP, bp0,
               bpG, x, S):
    """Backward Riccati pass (fills the feedback ``v_k = K_k x_k + k0_k + kG_k ν`` and the
    cost-to-go gradients bP, bp0, bpG) and, in the same pass, the end state: writes x_N at ν = 0
    into ``x`` (3,) and ∂x_N/∂ν into ``S`` (3x2) (the caller's arrays: an ``np.empty`` here is
    one more function for numba to compile on a fresh install).

    The cost-to-go does not depend on θ (nothing is charged for it and it feeds back into nothing),
    so P is 2x2 on (i, ω), and the θ components of p are (0, ν_θ) at every step. The end state is
    ``x_N = Φ_0 x0 + Σ_k Φ_{k+1} (b κ_k + e)`` with ``Φ_k = Acl_{N−1} ⋯ Acl_k`` the closed loop's
    transition to the end: Φ is carried backwards with the feedback (its θ column stays e3, as
    Acl's does), which spares :func:`_affine_end_py`'s forward pass over the steps (a fifth of an
    active-set iteration)."""
    P00 = P01 = P11 = 0.0
    q0 = q1 = 0.0                     # p0 (ν = 0), i and ω components
    G00 = G01 = G10 = G11 = 0.0       # ∂p/∂ν, i and ω rows; the θ row is (0, 1)
    G10 = 1.0
    b0, b1, b2 = b[0], b[1], b[2]
    a10, a11, a20, a21 = A[1, 0], A[1, 1], A[2, 0], A[2, 1]
    e1, e2 = e[1], e[2]
    # Φ_{k+1}'s (i, ω) columns (its θ column is e3), Σ Φ (b κ0 + e) and Σ Φ b κG
    M00, M01, M10, M11, M20, M21 = 1.0, 0.0, 0.0, 1.0, 0.0, 0.0
    o0 = o1 = o2 = 0.0
    S00 = S01 = S10 = S11 = S20 = S21 = 0.0
    for k in range(N - 1, -1, -1):
        Pb0 = P00 * b0 + P01 * b1
        Pb1 = P01 * b0 + P11 * b1
        bp = b0 * q0 + b1 * q1
        bg0 = b0 * G00 + b1 * G10
        bg1 = b0 * G01 + b1 * G11 + b2
        bP[k, 0], bP[k, 1] = Pb0, Pb1
        bp0[k] = bp
        bpG[k, 0], bpG[k, 1] = bg0, bg1
        r = act_row[k]
        if k == N - 1:                                  # the end current
            K0 = K1 = 0.0
            kap0, kap1, kap2 = i_end, 0.0, 0.0
        elif r >= 0:
            j = k - (N - 3) if k > N - 3 else 0         # the row of _Rows.lo3 of step k
            bound = hi[j, r] if act_hi[k] else lo[j, r]
            K0, K1 = -c[r, 0] / d[r], -c[r, 1] / d[r]
            kap0, kap1, kap2 = (bound - e0[r]) / d[r], 0.0, 0.0
        else:
            rr = 1.0 + b0 * Pb0 + b1 * Pb1
            K0, K1 = -Pb1 * a10 / rr, -Pb1 * a11 / rr
            kap0 = -(Pb1 * e1 + bp) / rr
            kap1, kap2 = -bg0 / rr, -bg1 / rr
        K[k, 0], K[k, 1] = K0, K1
        k0[k] = kap0
        kG[k, 0], kG[k, 1] = kap1, kap2
        # closed loop Acl = A + b K (columns i, ω; the θ column stays e3)
        c00, c01 = b0 * K0, b0 * K1
        c10, c11 = a10 + b1 * K0, a11 + b1 * K1
        c20, c21 = a20 + b2 * K0, a21 + b2 * K1
        # w = P (e + b κ0) + p0;  wG = P b κG + G  (θ components: 0 and (0, 1))
        ec0, ec1 = b0 * kap0, e1 + b1 * kap0
        w0 = P00 * ec0 + P01 * ec1 + q0
        w1 = P01 * ec0 + P11 * ec1 + q1
        wg00, wg01 = Pb0 * kap1 + G00, Pb0 * kap2 + G01
        wg10, wg11 = Pb1 * kap1 + G10, Pb1 * kap2 + G11
        # P <- K Kᵀ + Aclᵀ P Acl (2x2)
        t00 = P00 * c00 + P01 * c10
        t01 = P00 * c01 + P01 * c11
        t10 = P01 * c00 + P11 * c10
        t11 = P01 * c01 + P11 * c11
        n00 = K0 * K0 + c00 * t00 + c10 * t10
        n01 = K0 * K1 + c00 * t01 + c10 * t11
        n11 = K1 * K1 + c01 * t01 + c11 * t11
        P00, P01, P11 = n00, n01, n11
        q0, q1 = K0 * kap0 + c00 * w0 + c10 * w1, K1 * kap0 + c01 * w0 + c11 * w1
        G00, G01, G10, G11 = (K0 * kap1 + c00 * wg00 + c10 * wg10 + c20 * 0.0,
                              K0 * kap2 + c00 * wg01 + c10 * wg11 + c20 * 1.0,
                              K1 * kap1 + c01 * wg00 + c11 * wg10 + c21 * 0.0,
                              K1 * kap2 + c01 * wg01 + c11 * wg11 + c21 * 1.0)
        # the end state's terms of this step, then Φ_k = Φ_{k+1} Acl_k
        y0, y1, y2 = b0 * kap0 + e[0], ec1, b2 * kap0 + e2
        o0 += M00 * y0 + M01 * y1
        o1 += M10 * y0 + M11 * y1
        o2 += M20 * y0 + M21 * y1 + y2
        S00 += (M00 * b0 + M01 * b1) * kap1
        S01 += (M00 * b0 + M01 * b1) * kap2
        S10 += (M10 * b0 + M11 * b1) * kap1
        S11 += (M10 * b0 + M11 * b1) * kap2
        S20 += (M20 * b0 + M21 * b1 + b2) * kap1
        S21 += (M20 * b0 + M21 * b1 + b2) * kap2
        M00, M01 = M00 * c00 + M01 * c10, M00 * c01 + M01 * c11
        M10, M11 = M10 * c00 + M11 * c10, M10 * c01 + M11 * c11
        M20, M21 = M20 * c00 + M21 * c10 + c20, M20 * c01 + M21 * c11 + c21
    x[0] = M00 * x0[0] + M01 * x0[1] + o0
    x[1] = M10 * x0[0] + M11 * x0[1] + o1
    x[2] = M20 * x0[0] + M21 * x0[1] + x0[2] + o2
    S[0, 0], S[0, 1], S[1, 0], S[1, 1], S[2, 0], S[2, 1] = S00, S01, S10, S11, S20, S21


def _rollout_py(A, b, e, x0, N, K, k0, kG, nu0, nu1, bP, bp0, bpG, X, V, H):
    """States X (N+1,3), inputs V (N,) for the terminal term ν, and H[k] = ∂(cost-to-go)/∂v_k."""
    a00, a01, a02, a10, a11, a12 = A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2]
    a20, a21, a22 = A[2, 0], A[2, 1], A[2, 2]                # (scalars: see _affine_end_py)
    b0, b1, b2, e0, e1, e2 = b[0], b[1], b[2], e[0], e[1], e[2]
    y0, y1, y2 = x0[0], x0[1], x0[2]
    X[0, 0], X[0, 1], X[0, 2] = y0, y1, y2
    for k in range(N):
        v = (K[k, 0] * y0 + K[k, 1] * y1 + k0[k]
             + kG[k, 0] * nu0 + kG[k, 1] * nu1)
        V[k] = v
        y0, y1, y2 = (a00 * y0 + a01 * y1 + a02 * y2 + b0 * v + e0,
                      a10 * y0 + a11 * y1 + a12 * y2 + b1 * v + e1,
                      a20 * y0 + a21 * y1 + a22 * y2 + b2 * v + e2)
        X[k + 1, 0], X[k + 1, 1], X[k + 1, 2] = y0, y1, y2
        H[k] = 2.0 * v + 2.0 * (bP[k, 0] * y0 + bP[k, 1] * y1
                                + bp0[k] + bpG[k, 0] * nu0
                                + bpG[k, 1] * nu1)


def _update_py(X, V, H, c, d, e0, lo, hi, scale, act_row, act_hi, N, viol_rtol, mult_rtol,
               mult_scale, U):
    """One primal-dual active-set update in place: an active row whose multiplier has the wrong
    sign leaves, the most violated row of a step enters. Also writes the voltages U. Returns
    (rows changed, rows violated)."""
    changed = 0
    violated = 0
    for k in range(N - 1):
        worst = -1
        worst_over = 0.0
        worst_hi = False
        j = k - (N - 3) if k > N - 3 else 0             # the row of _Rows.lo3 of step k
        for t in range(5):
            g = c[t, 0] * X[k, 0] + c[t, 1] * X[k, 1] + c[t, 2] * X[k, 2] + d[t] * V[k] + e0[t]
            if t == 1:
                U[k] = g
            elif t == 4 and k == N - 2:
                U[N - 1] = g
            tol = viol_rtol * scale[t]
            if g > hi[j, t] + tol:
                over = (g - hi[j, t]) / scale[t]
                if over > worst_over:
                    worst, worst_over, worst_hi = t, over, True
            elif g < lo[j, t] - tol:
                over = (lo[j, t] - g) / scale[t]
                if over > worst_over:
                    worst, worst_over, worst_hi = t, over, False
        r = act_row[k]
        if worst >= 0:
            violated += 1
            if r != worst or act_hi[k] != worst_hi:
                act_row[k] = worst
                act_hi[k] = worst_hi
                changed += 1
        elif r >= 0:
            slope = H[k] / d[r]                  # ∂cost/∂g along the active row
            m = mult_rtol * mult_scale / abs(d[r])
            if (act_hi[k] and slope > m) or ((not act_hi[k]) and slope < -m):
                act_row[k] = -1
                changed += 1
    return changed, violated


# ---------------------------------------------------------------------------------------------
# The interior point: the rows near their bound, the same Riccati recursion per Newton step
# ---------------------------------------------------------------------------------------------

def _lq_back_py(A, b, e, k_hi, k_lo, last, off, Qm, Sm, Rm, qm, rm, i_end, st, K, k0, kG):
    """The backward Riccati pass of ``_lq_py`` over the steps k_hi−1 down to k_lo (the per-step
    arrays indexed by k − off; step ``last`` is the fixed end current), from and into the value
    function ``st`` = (P00, P01, P11, q0, q1, G00, G01, G10, G11): cost-to-go
    ``½ yᵀ P y + (q + G ν)ᵀ y + ν_θ θ`` of y = (i, ω) for the end term ν."""
    a00, a01, a10, a11 = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    a20, a21 = A[2, 0], A[2, 1]
    b0, b1, b2 = b[0], b[1], b[2]
    e0, e1 = e[0], e[1]
    P00, P01, P11, q0, q1 = st[0], st[1], st[2], st[3], st[4]
    G00, G01, G10, G11 = st[5], st[6], st[7], st[8]
    for k in range(k_hi - 1, k_lo - 1, -1):
        j = k - off
        w0 = P00 * e0 + P01 * e1 + q0
        w1 = P01 * e0 + P11 * e1 + q1
        Pb0 = P00 * b0 + P01 * b1
        Pb1 = P01 * b0 + P11 * b1
        Hvv = Rm[j] + b0 * Pb0 + b1 * Pb1
        Hv0 = Sm[j, 0] + Pb0 * a00 + Pb1 * a10
        Hv1 = Sm[j, 1] + Pb0 * a01 + Pb1 * a11
        hv = rm[j] + b0 * w0 + b1 * w1
        hg0 = b0 * G00 + b1 * G10
        hg1 = b0 * G01 + b1 * G11 + b2
        if k == last:
            K0 = K1 = 0.0
            c0, cg0, cg1 = i_end, 0.0, 0.0
        else:
            K0, K1 = -Hv0 / Hvv, -Hv1 / Hvv
            c0, cg0, cg1 = -hv / Hvv, -hg0 / Hvv, -hg1 / Hvv
        K[j, 0], K[j, 1] = K0, K1
        k0[j] = c0
        kG[j, 0], kG[j, 1] = cg0, cg1
        # Hxx = Q + A2ᵀ P A2, hx = q + A2ᵀ w (+ the θ row's ν_θ), on (i, ω)
        M00 = P00 * a00 + P01 * a10
        M01 = P00 * a01 + P01 * a11
        M10 = P01 * a00 + P11 * a10
        M11 = P01 * a01 + P11 * a11
        X00 = Qm[j, 0] + a00 * M00 + a10 * M10
        X01 = Qm[j, 1] + a00 * M01 + a10 * M11
        X11 = Qm[j, 2] + a01 * M01 + a11 * M11
        hx0 = qm[j, 0] + a00 * w0 + a10 * w1
        hx1 = qm[j, 1] + a01 * w0 + a11 * w1
        hG00 = a00 * G00 + a10 * G10
        hG01 = a00 * G01 + a10 * G11 + a20
        hG10 = a01 * G00 + a11 * G10
        hG11 = a01 * G01 + a11 * G11 + a21
        # value of v = K x + κ:  P = Hxx + Kᵀ Hvv K + Hvxᵀ K + Kᵀ Hvx, p = hx + (Kᵀ Hvv + Hvxᵀ) κ + Kᵀ hv
        P00 = X00 + K0 * Hvv * K0 + 2.0 * Hv0 * K0
        P01 = X01 + K0 * Hvv * K1 + Hv0 * K1 + K0 * Hv1
        P11 = X11 + K1 * Hvv * K1 + 2.0 * Hv1 * K1
        f0 = K0 * Hvv + Hv0
        f1 = K1 * Hvv + Hv1
        q0 = hx0 + f0 * c0 + K0 * hv
        q1 = hx1 + f1 * c0 + K1 * hv
        G00 = hG00 + f0 * cg0 + K0 * hg0
        G01 = hG01 + f0 * cg1 + K0 * hg1
        G10 = hG10 + f1 * cg0 + K1 * hg0
        G11 = hG11 + f1 * cg1 + K1 * hg1
    st[0], st[1], st[2], st[3], st[4] = P00, P01, P11, q0, q1
    st[5], st[6], st[7], st[8] = G00, G01, G10, G11


def _lq_py(A, b, e, x0, N, Qm, Sm, Rm, qm, rm, i_end, target, K, k0, kG, X, V):
    """The LQ problem ``min Σ ½[x;v]ᵀ[[Q, Sᵀ], [S, R]][x;v] + qᵀx + r v`` (x = (i, ω) of step k,
    v its input) under the dynamics, from x0, with v_{N-1} = i_end and (ω_N, θ_N) = target: the
    backward Riccati pass with the end conditions as a linear term ν (the end state is affine in
    ν: one 2x2 solve, refined twice), then the states X and inputs V. False when the 2x2 system
    is singular (the end conditions cannot be met)."""
    st = np.zeros(9)
    st[7] = 1.0                        # p_ω = ν_ω at the end; p_θ = ν_θ throughout
    _lq_back(A, b, e, N, 0, N - 1, 0, Qm, Sm, Rm, qm, rm, i_end, st, K, k0, kG)
    # the end state is affine in ν: x_N = x_N(0) + S ν
    x, S = _affine_end(A, b, e, x0, np.zeros((3, 2)), N, K, k0, kG)
    det = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    if det == 0.0 or not np.isfinite(det):
        return False
    n0 = n1 = 0.0
    xe1, xe2 = x[1], x[2]
    a00, a01, a02, a10, a11, a12 = A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2]
    a20, a21, a22 = A[2, 0], A[2, 1], A[2, 2]
    b0, b1, b2, e0, e1, e2 = b[0], b[1], b[2], e[0], e[1], e[2]
    for _ in range(3):
        r0, r1 = target[0] - xe1, target[1] - xe2
        if _ > 0 and abs(r0) <= 1e-12 * (abs(target[0]) + 1.0) and \
                abs(r1) <= 1e-13 * (abs(target[1]) + 1.0):
            break                      # the end state is affine in ν: one solve is exact
        n0 += (S[2, 1] * r0 - S[1, 1] * r1) / det
        n1 += (-S[2, 0] * r0 + S[1, 0] * r1) / det
        X[0, 0], X[0, 1], X[0, 2] = x0[0], x0[1], x0[2]    # see _affine_states_py
        y0, y1, y2 = x0[0], x0[1], x0[2]                   # (scalars: see _affine_end_py)
        for k in range(N):
            v = K[k, 0] * y0 + K[k, 1] * y1 + k0[k] + kG[k, 0] * n0 + kG[k, 1] * n1
            V[k] = v
            y0, y1, y2 = (a00 * y0 + a01 * y1 + a02 * y2 + b0 * v + e0,
                          a10 * y0 + a11 * y1 + a12 * y2 + b1 * v + e1,
                          a20 * y0 + a21 * y1 + a22 * y2 + b2 * v + e2)
            X[k + 1, 0], X[k + 1, 1], X[k + 1, 2] = y0, y1, y2
        xe1, xe2 = X[N, 1], X[N, 2]
    return np.isfinite(xe1) and np.isfinite(xe2)


def _affine_states_py(A, b, e, x0, S0, n, K, k0, kG, X, V, n0, n1):
    """The feedback ``v = K x + k0 + kG ν`` over n steps from ``x0 + S0 ν``: the states X
    (n+1, 3) and inputs V (n,) for ν = (n0, n1), written into them."""
    a00, a01, a02, a10, a11, a12 = A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2]
    a20, a21, a22 = A[2, 0], A[2, 1], A[2, 2]                # (scalars: see _affine_end_py)
    b0, b1, b2, e0, e1, e2 = b[0], b[1], b[2], e[0], e[1], e[2]
    y0 = x0[0] + S0[0, 0] * n0 + S0[0, 1] * n1
    y1 = x0[1] + S0[1, 0] * n0 + S0[1, 1] * n1
    y2 = x0[2] + S0[2, 0] * n0 + S0[2, 1] * n1
    X[0, 0], X[0, 1], X[0, 2] = y0, y1, y2
    for k in range(n):
        vv = (K[k, 0] * y0 + K[k, 1] * y1 + k0[k] + kG[k, 0] * n0
              + kG[k, 1] * n1)
        V[k] = vv
        y0, y1, y2 = (a00 * y0 + a01 * y1 + a02 * y2 + b0 * vv + e0,
                      a10 * y0 + a11 * y1 + a12 * y2 + b1 * vv + e1,
                      a20 * y0 + a21 * y1 + a22 * y2 + b2 * vv + e2)
        X[k + 1, 0], X[k + 1, 1], X[k + 1, 2] = y0, y1, y2


def _affine_end_py(A, b, e, x0, S0, n, K, k0, kG):
    """The same feedback's end state at ν = 0 and its sensitivity ∂x_n/∂ν (3x2). (Functions of
    their own, this one and :func:`_affine_transition_py`, not one with flags: the interior
    point's ``_lq`` needs only this one, and a flag passed as a constant from compiled code
    compiles a copy of its own. The matrices in scalars: indexed inside the loop, they made
    numba's and LLVM's work on it twice as long.)"""
    a00, a01, a02, a10, a11, a12 = A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2]
    a20, a21, a22 = A[2, 0], A[2, 1], A[2, 2]
    b0, b1, b2, e0, e1, e2 = b[0], b[1], b[2], e[0], e[1], e[2]
    x0_, x1_, x2_ = x0[0], x0[1], x0[2]
    s00, s01, s10, s11, s20, s21 = S0[0, 0], S0[0, 1], S0[1, 0], S0[1, 1], S0[2, 0], S0[2, 1]
    for k in range(n):
        K0, K1 = K[k, 0], K[k, 1]
        v = K0 * x0_ + K1 * x1_ + k0[k]
        g0 = K0 * s00 + K1 * s10 + kG[k, 0]
        g1 = K0 * s01 + K1 * s11 + kG[k, 1]
        x0_, x1_, x2_ = (a00 * x0_ + a01 * x1_ + a02 * x2_ + b0 * v + e0,
                         a10 * x0_ + a11 * x1_ + a12 * x2_ + b1 * v + e1,
                         a20 * x0_ + a21 * x1_ + a22 * x2_ + b2 * v + e2)
        s00, s10, s20 = (a00 * s00 + a01 * s10 + a02 * s20 + b0 * g0,
                         a10 * s00 + a11 * s10 + a12 * s20 + b1 * g0,
                         a20 * s00 + a21 * s10 + a22 * s20 + b2 * g0)
        s01, s11, s21 = (a00 * s01 + a01 * s11 + a02 * s21 + b0 * g1,
                         a10 * s01 + a11 * s11 + a12 * s21 + b1 * g1,
                         a20 * s01 + a21 * s11 + a22 * s21 + b2 * g1)
    x = np.empty(3)
    S = np.empty((3, 2))
    x[0], x[1], x[2] = x0_, x1_, x2_
    S[0, 0], S[0, 1], S[1, 0], S[1, 1], S[2, 0], S[2, 1] = s00, s01, s10, s11, s20, s21
    return x, S


def _affine_transition_py(A, b, n, K, F):
    """The same feedback's closed-loop transition over n steps, ∂x_n/∂x0 (3x3), into F."""
    for r in range(3):
        for col in range(3):
            F[r, col] = 1.0 if col == r else 0.0
    for k in range(n):
        K0, K1 = K[k, 0], K[k, 1]
        for col in range(3):
            f0, f1, f2 = F[0, col], F[1, col], F[2, col]
            fv = K0 * f0 + K1 * f1
            F[0, col] = A[0, 0] * f0 + A[0, 1] * f1 + A[0, 2] * f2 + b[0] * fv
            F[1, col] = A[1, 0] * f0 + A[1, 1] * f1 + A[1, 2] * f2 + b[1] * fv
            F[2, col] = A[2, 0] * f0 + A[2, 1] * f1 + A[2, 2] * f2 + b[2] * fv


def _front_py(A, b, e, x0, n):
    """Where n free steps from x0 can go and what it costs: the free response m (3,) and the
    reachability Gramian W = Σ A^j b bᵀ A^jᵀ (3x3); the least Σ v² that reaches ξ is
    (ξ − m)ᵀ W⁻¹ (ξ − m)."""
    m = np.empty(3)
    for r in range(3):
        m[r] = x0[r]
    W = np.zeros((3, 3))
    mn = np.zeros(3)
    T = np.zeros((3, 3))
    for _ in range(n):
        for r in range(3):
            mn[r] = A[r, 0] * m[0] + A[r, 1] * m[1] + A[r, 2] * m[2] + e[r]
            for col in range(3):
                T[r, col] = A[r, 0] * W[0, col] + A[r, 1] * W[1, col] + A[r, 2] * W[2, col]
        for r in range(3):
            m[r] = mn[r]
            for col in range(3):
                W[r, col] = (T[r, 0] * A[col, 0] + T[r, 1] * A[col, 1] + T[r, 2] * A[col, 2]
                             + b[r] * b[col])
    return m, W


def _front_inputs_py(A, b, e, x0, lam, n, X, V):
    """The least-Σv² inputs of n steps from x0 to the state whose W⁻¹(ξ − m) is ``lam``:
    v_j = bᵀ (Aᵀ)^{n−1−j} lam; and the states they give."""
    l = np.empty(3)
    ln = np.empty(3)
    for r in range(3):
        l[r] = lam[r]
    for j in range(n - 1, -1, -1):
        V[j] = b[0] * l[0] + b[1] * l[1] + b[2] * l[2]
        for r in range(3):
            ln[r] = A[0, r] * l[0] + A[1, r] * l[1] + A[2, r] * l[2]
        for r in range(3):
            l[r] = ln[r]
    X[0, 0], X[0, 1], X[0, 2] = x0[0], x0[1], x0[2]
    for k in range(n):
        for r in range(3):
            X[k + 1, r] = (A[r, 0] * X[k, 0] + A[r, 1] * X[k, 1] + A[r, 2] * X[k, 2]
                           + b[r] * V[k] + e[r])


def _stage_weights_py(c, d, e0, ks, ts, sg, bnd, s, z, ds, dz, sigma_mu, corrector, cost_w, N,
                      Qm, Sm, Rm, qm, rm):
    """The Newton step's quadratic and linear stage terms: for every side ``j`` of a row (step
    ``ks[j]``, kind ``ts[j]``, slack ``s = sg·(g − bnd)`` ≥ 0: ``sg`` = +1 a lower bound, −1 an
    upper one), the barrier's ½(z/s)(g − target)² and the centring term, in (x, v) (rows
    normalised). The complementarity aimed at is 0 (the predictor) or, with ``corrector``, σμ
    less the predictor's second-order term Δs·Δz (Mehrotra)."""
    for k in range(N):
        Qm[k, 0] = Qm[k, 1] = Qm[k, 2] = 0.0
        Sm[k, 0] = Sm[k, 1] = 0.0
        Rm[k] = 2.0 * cost_w
        qm[k, 0] = qm[k, 1] = 0.0
        rm[k] = 0.0
    for j in range(len(ks)):
        k, t = ks[j], ts[j]
        W = z[j] / s[j]
        gam = sigma_mu - ds[j] * dz[j] if corrector else 0.0
        lin = W * (e0[t] - bnd[j] - sg[j] * s[j]) - sg[j] * gam / s[j]
        c0, c1, dt = c[t, 0], c[t, 1], d[t]
        Qm[k, 0] += W * c0 * c0
        Qm[k, 1] += W * c0 * c1
        Qm[k, 2] += W * c1 * c1
        Sm[k, 0] += W * dt * c0
        Sm[k, 1] += W * dt * c1
        Rm[k] += W * dt * dt
        qm[k, 0] += lin * c0
        qm[k, 1] += lin * c1
        rm[k] += lin * dt


def _deltas_py(X, V, Xn, Vn, c, d, e0, ks, ts, sg, bnd, s, z, sigma_mu, corrector, alpha, ds, dz,
               frac):
    """The slack and multiplier steps towards the Newton point (Xn, Vn) of every side (as in
    ``_stage_weights_py``), and the longest step (≤ 1, times ``frac``) that keeps them positive;
    with ``alpha`` ≥ 0 the step is taken: X, V, s and z move by that fraction. Returns (step, μ
    after it, largest primal residual after it). The predictor's steps (in ds, dz) enter the
    corrector's aim, so each is read before it is overwritten."""
    m = len(ks)
    amax = 1.0
    for j in range(m):
        k, t = ks[j], ts[j]
        g = c[t, 0] * Xn[k, 0] + c[t, 1] * Xn[k, 1] + d[t] * Vn[k] + e0[t]
        dsj = sg[j] * (g - bnd[j]) - s[j]
        gam = sigma_mu - ds[j] * dz[j] if corrector else 0.0
        dzj = gam / s[j] - (z[j] / s[j]) * dsj - z[j]
        ds[j], dz[j] = dsj, dzj
        if dsj < 0.0:
            amax = min(amax, -s[j] / dsj)
        if dzj < 0.0:
            amax = min(amax, -z[j] / dzj)
    if alpha < 0.0:                    # only measure: μ at the step's end
        tot = 0.0
        for j in range(m):
            tot += (s[j] + amax * ds[j]) * (z[j] + amax * dz[j])
        return min(amax, 1.0), tot / max(m, 1), 0.0
    a = min(1.0, frac * amax)
    for k in range(X.shape[0]):
        for r in range(3):
            X[k, r] += a * (Xn[k, r] - X[k, r])
    for k in range(V.shape[0]):
        V[k] += a * (Vn[k] - V[k])
    tot = 0.0
    resid = 0.0
    for j in range(m):
        k, t = ks[j], ts[j]
        g = c[t, 0] * X[k, 0] + c[t, 1] * X[k, 1] + d[t] * V[k] + e0[t]
        s[j] += a * ds[j]
        z[j] += a * dz[j]
        tot += s[j] * z[j]
        resid = max(resid, abs(sg[j] * (g - bnd[j]) - s[j]))
    return a, tot / max(m, 1), resid


try:                                     # the passes are the whole cost: compile them
    from planner.compiled import njit_cached
    _sweeps = njit_cached()(_sweeps_py)
    _rollout = njit_cached()(_rollout_py)
    _update = njit_cached()(_update_py)
    _lq_back = njit_cached()(_lq_back_py)
    _lq = njit_cached()(_lq_py)
    _affine_states = njit_cached()(_affine_states_py)
    _affine_end = njit_cached()(_affine_end_py)
    _affine_transition = njit_cached()(_affine_transition_py)
    _front = njit_cached()(_front_py)
    _front_inputs = njit_cached()(_front_inputs_py)
    _stage_weights = njit_cached()(_stage_weights_py)
    _deltas = njit_cached()(_deltas_py)
except ImportError:                      # pragma: no cover - numba is a runtime dependency
    _sweeps, _rollout, _update = _sweeps_py, _rollout_py, _update_py
    _lq, _stage_weights, _deltas = _lq_py, _stage_weights_py, _deltas_py
    _lq_back, _front, _front_inputs = _lq_back_py, _front_py, _front_inputs_py
    _affine_states, _affine_end = _affine_states_py, _affine_end_py
    _affine_transition = _affine_transition_py


class _Rows:
    """The limit rows of every step: ``g = c·x_k + d v_k + e0 ∈ [lo_k, hi_k]``, five kinds
    (current, voltage, speed, acceleration, and the last step's voltage moved to step N−2)."""

    CURRENT, VOLTAGE, SPEED, ACCEL, LAST_VOLTAGE = range(5)

    def __init__(self, p: DCPlant, Ts: float, N: int, omega_cap: float, alpha_cap: float):
        cf = current_form(zoh(p, Ts))
        self.A = np.array([[0.0, 0.0, 0.0], [cf.g0w, cf.f, 0.0], [cf.g0t, cf.m, 1.0]])
        self.b = np.array([1.0, cf.g1w, cf.g1t])
        self.e = np.array([0.0, cf.hw, cf.ht])
        ir = p.i_rest_a
        wrow = np.array([cf.g0w, cf.f, 0.0])            # ω_{k+1} = wrow·x + g1w v + hw
        c = np.zeros((5, 3))
        d = np.zeros(5)
        e0 = np.zeros(5)
        d[0] = 1.0
        c[1], d[1], e0[1] = np.array([-cf.a11, -cf.a12, 0.0]) / cf.b1, 1.0 / cf.b1, -cf.e1 / cf.b1
        c[2], d[2], e0[2] = wrow, cf.g1w, cf.hw
        c[3], d[3], e0[3] = wrow - np.array([0.0, 1.0, 0.0]), cf.g1w, cf.hw
        # u_{N-1} = (i_rest − a11 i_{N-1} − a12 ω_{N-1} − e1)/b1 with i_{N-1} = v, ω_{N-1} = wrow·x + …
        c[4] = -cf.a12 * wrow / cf.b1
        d[4] = (-cf.a11 - cf.a12 * cf.g1w) / cf.b1
        e0[4] = (ir - cf.e1 - cf.a12 * cf.hw) / cf.b1
        self.c, self.d, self.e0 = c, d, e0
        V, I = p.V_max_v, p.I_max_a
        aT = alpha_cap * Ts
        # the bounds of steps 0..N−3 (all alike), N−2 and N−1: (N, 5) arrays of them were 12 MB
        # at 150k steps, and writing fresh memory cost as much as a sweep
        lo = np.array([[-I, -V, 0.0, -aT, -np.inf]] * 3)
        hi = np.array([[I, V, omega_cap, aT, np.inf]] * 3)
        hi[1, 2] = min(omega_cap, aT)                   # the last step brakes from ω_{N-1} to 0
        lo[1, 4], hi[1, 4] = -V, V
        lo[2], hi[2] = -np.inf, np.inf                  # the last step: its input is fixed
        self.lo3, self.hi3 = lo, hi
        w_scale = omega_cap if np.isfinite(omega_cap) else max(p.omega_top_rad_s, 1e-9)
        self.scale = np.array([I, V, w_scale, aT if np.isfinite(aT) else w_scale, V])
        self.N, self.i_rest = N, ir

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (N, 5) of every row at every step (the interior point's vectorised form)."""
        n = self.N - 2
        return tuple(np.concatenate([np.broadcast_to(b[0], (n, 5)), b[1:]])
                     for b in (self.lo3, self.hi3))

    def values(self, X: np.ndarray, v: np.ndarray) -> np.ndarray:
        """g (N, 5) of every row at every step."""
        return X[:-1] @ self.c.T + v[:, None] * self.d[None, :] + self.e0[None, :]


IPM_MAX_ITER = 80
IPM_MU_TOL = 1e-12          # mean complementarity (rows and cost normalised) at which it stops
IPM_POLISH_ITER = 3         # active-set iterations from the interior point's active rows
IPM_S0 = 0.1                # the start's least slack (rows normalised)
IPM_Z0 = 0.01               # the start's multipliers
SCREEN_SLACK = 0.5          # rows carried: nearer their bound than this (normalised) at the start
SCREEN_TOL = 1e-10          # a row left out may pass its bound by this (normalised) and no more
SCREEN_ROUNDS = 3           # interior points at most: screened, widened, every row
WINDOW_SLACK = 0.03         # the windowed attempt: the rows this near their bound at the start,
WINDOW_PAD_STEPS = 100      # ... and this many steps (or 1 % of the horizon) either side,
WINDOW_MAX_SHARE = 0.6      # ... when that is at most this share of the horizon
WINDOW_ATTEMPTS = 3         # windows tried, each reaching over the rows the last one broke
LIFT_MIN_STEPS = 6000       # horizons from which a long cruise is solved on a shorter one (_lifted)
LIFT_DEFICIT_FACTOR = 3.0   # the shorter horizon: this x the cruise's deficit in steps, the ramps
LIFT_MARGIN_STEPS = 400     # ... and this many steps more; the cruise stretch kept at least this
LIFT_END_RTOL = 2e-11      # the lengthened move ends this close to its target (else once more)
LIFT_CAP_RTOL = 1e-7       # the cruise stretch: speeds this close to the cap
LIFT_POLISH_ITER = 2        # active-set iterations on the full horizon (1 when the start is right)


class Stats:
    """How the OE solves of this process ended (the tests and benchmarks read it):
    ``active_set`` — the primal-dual active set settled; ``interior`` — the interior point
    converged (``polished``: and the active set from its active rows then settled, exact);
    ``failed`` — neither (the caller's fallbacks decide); ``lifted`` — a long cruise taken back
    into the optimum of a shorter horizon (that solve counts as well); ``rescreened`` — an
    interior point ran again because its answer broke a row it had left out; ``windowed`` — one
    converged with its Newton steps solved on a window of the horizon (``_Window``)."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.active_set = self.interior = self.polished = self.failed = self.lifted = 0
        self.interior_iterations = self.rescreened = self.windowed = 0


STATS = Stats()


class _Buffers(threading.local):
    """The active set's work arrays (16 numbers a step), kept for the next active set of the same
    ``solve``: at 150k steps they are 20 MB, and the page faults of fresh memory cost about as
    much as the passes that fill them (glibc gives large blocks back to the system when freed)."""

    def __init__(self):
        self.depth = 0
        self.arrays: dict = {}

    def get(self, name: str, shape: tuple) -> np.ndarray:
        """An uninitialised array of ``shape``: a view of the kept one when it is long enough."""
        if self.depth == 0:
            return np.empty(shape)
        a = self.arrays.get(name)
        if a is None or a.shape[0] < shape[0]:
            a = self.arrays[name] = np.empty(shape)
        return a[:shape[0]]

    def __enter__(self):
        self.depth += 1

    def __exit__(self, *exc):
        self.depth -= 1
        if self.depth == 0:
            self.arrays = {}          # nothing held between solves


_BUFFERS = _Buffers()


def _active_set(p: DCPlant, Ts: float, X_rad: float, rows: "_Rows", act_row: np.ndarray,
                act_hi: np.ndarray, max_iter: int, *, give_up_on_caps: bool = False):
    """The primal-dual active set from ``act_row``/``act_hi`` (changed in place): the voltages
    (N,) at its optimum, "caps" when ``give_up_on_caps`` and a configured speed or acceleration
    row becomes active (those stretches make it creep a step per iteration: the interior point
    is the method for them), or None when it does not settle."""
    N = rows.N
    A, b, e = rows.A, rows.b, rows.e
    x0 = rest_state(p)
    target = np.array([0.0, X_rad])
    # (every pass writes all of them before it reads them: no zeros needed)
    K, kG, bP, bpG = (_BUFFERS.get(name, (N, 2)) for name in ("K", "kG", "bP", "bpG"))
    k0, bp0, vs, H = (_BUFFERS.get(name, (N,)) for name in ("k0", "bp0", "v", "H"))
    Xs, U = _BUFFERS.get("X", (N + 1, 3)), np.empty(N)
    xN, S = np.empty(3), np.empty((3, 2))
    for _ in range(max_iter):
        _sweeps(A, b, e, x0, N, act_row, act_hi, rows.c, rows.d, rows.e0, rows.lo3, rows.hi3,
                rows.i_rest, K, k0, kG, bP, bp0, bpG, xN, S)
        try:
            nu = np.linalg.solve(S[1:], target - xN[1:])
        except np.linalg.LinAlgError:
            return None
        for _refine in range(3):
            _rollout(A, b, e, x0, N, K, k0, kG, nu[0], nu[1], bP, bp0, bpG, Xs, vs, H)
            res = target - Xs[-1, 1:]
            if abs(res[0]) <= 1e-9 * max(p.omega_top_rad_s, 1.0) and \
                    abs(res[1]) <= 1e-10 * max(X_rad, 1.0):
                break
            try:
                nu = nu + np.linalg.solve(S[1:], res)
            except np.linalg.LinAlgError:
                return None
        if not np.all(np.isfinite(Xs[-1])):
            return None
        changed, violated = _update(Xs, vs, H, rows.c, rows.d, rows.e0, rows.lo3, rows.hi3,
                                    rows.scale, act_row, act_hi, N, VIOL_RTOL, MULT_RTOL,
                                    2.0 * p.I_max_a, U)
        if not changed and not violated:
            return U
        if give_up_on_caps and (np.any((act_row == _Rows.SPEED) & act_hi)
                                or np.any(act_row == _Rows.ACCEL)):
            return "caps"
    return None


def _sides(on_lo: np.ndarray, on_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """The sides of the rows marked in ``on_lo``/``on_hi`` (N−1, 5) as the kernels take them,
    ordered by step: (steps, kinds, signs: +1 a lower bound, −1 an upper one; bounds)."""
    k_lo, t_lo = np.nonzero(on_lo)
    k_hi, t_hi = np.nonzero(on_hi)
    ks = np.concatenate([k_lo, k_hi])
    ts = np.concatenate([t_lo, t_hi])
    sg = np.concatenate([np.ones(len(k_lo)), -np.ones(len(k_hi))])
    bnd = np.concatenate([lo[k_lo, t_lo], hi[k_hi, t_hi]])
    order = np.argsort(ks * 10 + ts * 2 + (sg < 0), kind="stable")
    return ks[order], ts[order], sg[order], bnd[order]


def _mehrotra(lq, n, c, d, e0, ks, ts, sg, bnd, s, cost_w, max_iter, X, V, Xn, Vn, Qm, Sm, Rm,
              qm, rm, stepped=None):
    """Mehrotra's predictor-corrector on the sides (ks, ts, sg, bnd) over n steps, from X, V
    (changed in place) and slacks s: ``lq(Xn, Vn)`` solves the Newton step's LQ problem of the
    stage terms in Qm..rm into (Xn, Vn) (False: it cannot); ``stepped(α)`` hears of each step
    taken. Returns (iterations, multipliers z) or None when it does not converge."""
    m = len(ks)
    z = np.full(m, IPM_Z0)
    ds, dz = np.zeros(m), np.zeros(m)
    mu, resid = (float(np.mean(s * z)) if m else 0.0), np.inf
    for it in range(max_iter):
        if (mu <= IPM_MU_TOL and resid <= 1e-10) or m == 0:
            return it, z        # (no row carried: the unconstrained optimum is the answer)
        # predictor: the affine step (no centring)
        _stage_weights(c, d, e0, ks, ts, sg, bnd, s, z, ds, dz, 0.0, False, cost_w, n,
                       Qm, Sm, Rm, qm, rm)
        if not lq(Xn, Vn):
            return None
        _, mu_aff, _ = _deltas(X, V, Xn, Vn, c, d, e0, ks, ts, sg, bnd, s, z, 0.0, False,
                               -1.0, ds, dz, 1.0)
        sigma_mu = min(1.0, (mu_aff / mu) ** 3) * mu
        # corrector: centring and the second-order term of the complementarity
        _stage_weights(c, d, e0, ks, ts, sg, bnd, s, z, ds, dz, sigma_mu, True, cost_w, n,
                       Qm, Sm, Rm, qm, rm)
        if not lq(Xn, Vn):
            return None
        alpha, mu, resid = _deltas(X, V, Xn, Vn, c, d, e0, ks, ts, sg, bnd, s, z, sigma_mu,
                                   True, 1.0, ds, dz, 0.995)
        if not np.isfinite(mu):
            return None
        if stepped is not None:
            stepped(alpha)
    return None


class _Window:
    """The Newton steps' LQ problem when every carried row lies in the steps [a, w) (the rest
    carry none, so their part of it is the same at every step of the interior point and is
    solved once): from rest to step a the least-cost reach of each state (a quadratic, from the
    reachability Gramian), from w to the end the cost-to-go of the unconstrained feedback and
    the end state as an affine function of (x_w, ν). Each solve then costs O(w − a), not O(N)."""

    def __init__(self, A, b, e, x0, N, a, w, cost_w, i_end, target):
        self.A, self.b, self.e, self.x0, self.N, self.a, self.w = A, b, e, x0, N, a, w
        self.cost_w, self.target = cost_w, target
        n_back = N - w
        self.Kb, self.kGb, self.k0b = np.zeros((n_back, 2)), np.zeros((n_back, 2)), np.zeros(n_back)
        self.st_w = np.zeros(9)
        self.st_w[7] = 1.0                           # p_ω = ν_ω at the end
        zero3, zero2 = np.zeros((n_back, 3)), np.zeros((n_back, 2))
        _lq_back(A, b, e, N, w, N - 1, w, zero3, zero2, np.full(n_back, 2.0 * cost_w), zero2,
                 np.zeros(n_back), i_end, self.st_w, self.Kb, self.k0b, self.kGb)
        self.phi, self.Psi = _affine_end(A, b, e, np.zeros(3), np.zeros((3, 2)), n_back, self.Kb,
                                         self.k0b, self.kGb)
        self.Phi = np.empty((3, 3))
        _affine_transition(A, b, n_back, self.Kb, self.Phi)
        if a > 0:
            self.m, W = _front(A, b, e, x0, a)
            self.D = np.sqrt(np.diag(W))             # scaled: θ's entry grows as a³
            self.Wi_s = np.linalg.inv(W / np.outer(self.D, self.D))
        n = w - a
        self.K, self.kG, self.k0 = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n)
        self.nu = np.zeros(2)                        # of the last solve
        self.nu_it = np.zeros(2)                     # of the interior point's iterate

    def _start(self, st):
        """x_a = ξ0 + Ξ ν, the best reach of step a for the window's cost-to-go ``st``."""
        if self.a == 0:
            return self.x0.copy(), np.zeros((3, 2))
        D, Wi_s = self.D, self.Wi_s
        P = np.array([[st[0], st[1], 0.0], [st[1], st[2], 0.0], [0.0, 0.0, 0.0]])
        q = np.array([st[3], st[4], 0.0])
        G = np.array([[st[5], st[6]], [st[7], st[8]], [0.0, 1.0]])
        # min ½ ξᵀ(2c W⁻¹ + P)ξ − ξᵀ(2c W⁻¹ m − q − G ν), in η = ξ / D
        H = 2.0 * self.cost_w * Wi_s + D[:, None] * P * D[None, :]
        rhs0 = 2.0 * self.cost_w * Wi_s @ (self.m / D) - D * q
        sol = np.linalg.solve(H, np.column_stack([rhs0, -D[:, None] * G]))
        return D * sol[:, 0], D[:, None] * sol[:, 1:]

    def solve(self, Qm, Sm, Rm, qm, rm, i_end, Xw, Vw) -> bool:
        A, b, e, n = self.A, self.b, self.e, self.w - self.a
        st = self.st_w.copy()
        _lq_back(A, b, e, self.w, self.a, self.N - 1, self.a, Qm, Sm, Rm, qm, rm, i_end, st,
                 self.K, self.k0, self.kG)
        try:
            xi0, Xi = self._start(st)
        except np.linalg.LinAlgError:
            return False
        xw, Sw = _affine_end(A, b, e, xi0, Xi, n, self.K, self.k0, self.kG)
        xN0 = self.phi + self.Phi @ xw
        SN = self.Phi @ Sw + self.Psi
        try:
            nu = np.linalg.solve(SN[1:], self.target - xN0[1:])
        except np.linalg.LinAlgError:
            return False
        _affine_states(A, b, e, xi0, Xi, n, self.K, self.k0, self.kG, Xw, Vw, nu[0], nu[1])
        self.nu = nu
        return bool(np.all(np.isfinite(Xw[-1])))

    def stepped(self, alpha: float) -> None:
        self.nu_it += alpha * (self.nu - self.nu_it)

    def whole(self, Xw, Vw):
        """The full horizon's states (N+1, 3) and inputs (N,) around the window's (Xw, Vw), with
        the interior point's end term."""
        N, a, w = self.N, self.a, self.w
        X, V = np.empty((N + 1, 3)), np.empty(N)
        if a > 0:
            D = self.D
            lam = (self.Wi_s @ ((Xw[0] - self.m) / D)) / D
            _front_inputs(self.A, self.b, self.e, self.x0, lam, a, X[:a + 1], V[:a])
        X[a:w + 1], V[a:w] = Xw, Vw
        _affine_states(self.A, self.b, self.e, Xw[-1].copy(), np.zeros((3, 2)), N - w, self.Kb,
                       self.k0b, self.kGb, X[w:], V[w:], self.nu_it[0], self.nu_it[1])
        return X, V


def _interior(p: DCPlant, X_rad: float, rows: "_Rows", max_iter: int = IPM_MAX_ITER, *,
              screen: bool = True):
    """A primal-dual interior point (Mehrotra's predictor-corrector) on the limit rows.

    Each Newton step of the barrier problem is itself a linear-quadratic problem over the steps
    (the barrier adds ``z/s`` times each row's square to the stage cost), solved by the same
    Riccati recursion in O(N); its iterates satisfy the dynamics and the end conditions exactly,
    only the slacks and multipliers move. Rows are normalised by their scale and the cost by
    I_max², so one tolerance means the same for every axis.

    With ``screen`` it carries only the row sides that the unconstrained optimum comes near
    (every step of a kind it breaks somewhere, the steps of the others within SCREEN_SLACK of
    their bound): a long move's current and voltage rows, and often most of its speed rows, are
    far from theirs, cost most of an iteration and shape nothing. Its answer optimises that
    relaxation, so when it keeps every other row as well it is the QP's optimum; when it does
    not, every step of the kinds it breaks joins and it runs again (``SCREEN_ROUNDS`` times, the
    last with every row). First, when the steps the start breaks or nearly breaks (within
    WINDOW_SLACK) fit in a window of at most WINDOW_MAX_SHARE of the horizon, it tries those
    alone with the Newton steps solved on the window (``_Window``), under the same check.
    Returns (voltages (N,), the rows' activity for the active-set polish: per step the row with
    the largest z/s and its side) or None when it does not converge."""
    N = rows.N
    sc = rows.scale
    c, d, e0 = rows.c[:, :2] / sc[:, None], rows.d / sc, rows.e0 / sc
    c = np.ascontiguousarray(c)
    lo, hi = (bnd[:N - 1] / sc[None, :] for bnd in rows.bounds())
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    cost_w = 1.0 / p.I_max_a ** 2
    A, b, e = rows.A, rows.b, rows.e
    x0 = rest_state(p)
    target = np.array([0.0, X_rad])
    i_end = rows.i_rest
    Qm, Sm, qm = np.zeros((N, 3)), np.zeros((N, 2)), np.zeros((N, 2))
    Rm, rm = np.full(N, 2.0 * cost_w), np.zeros(N)
    K, kG, k0 = np.zeros((N, 2)), np.zeros((N, 2)), np.zeros(N)
    X0, V0 = np.zeros((N + 1, 3)), np.zeros(N)
    # start: the unconstrained optimum, slacks at least IPM_S0 (rows normalised)
    if not _lq(A, b, e, x0, N, Qm, Sm, Rm, qm, rm, i_end, target, K, k0, kG, X0, V0):
        return None

    def values(X, V):
        """g (N−1, 5) of every row at every step but the last (c on (i, ω) only), a kind at a
        time: as fast as a compiled loop, and nothing to compile."""
        G = np.empty((N - 1, 5))
        for t in range(5):
            G[:, t] = c[t, 0] * X[:N - 1, 0] + c[t, 1] * X[:N - 1, 1] + d[t] * V[:N - 1] + e0[t]
        return G

    def broken(X, V, on_lo, on_hi):
        G = values(X, V)
        return ~on_lo & (G < lo - SCREEN_TOL), ~on_hi & (G > hi + SCREEN_TOL)

    G0 = values(X0, V0)
    got = None
    if screen:
        got = _interior_window(G0, lo, hi, fin_lo, fin_hi, A, b, e, x0, N, c, d, e0, cost_w,
                               i_end, target, max_iter, X0, V0, broken)
    if got is not None:
        pass
    elif screen:
        # a side near its bound, and every step of a kind that the start breaks anywhere (a
        # speed cap the unconstrained optimum passes binds over a stretch wider than that)
        on_lo = fin_lo & ((G0 - lo < SCREEN_SLACK) | (G0 < lo).any(axis=0)[None, :])
        on_hi = fin_hi & ((hi - G0 < SCREEN_SLACK) | (G0 > hi).any(axis=0)[None, :])
    else:
        on_lo, on_hi = fin_lo, fin_hi

    def lq(Xn, Vn):
        return _lq(A, b, e, x0, N, Qm, Sm, Rm, qm, rm, i_end, target, K, k0, kG, Xn, Vn)

    Xn, Vn = np.zeros((N + 1, 3)), np.zeros(N)
    for rnd in range(SCREEN_ROUNDS if got is None else 0):
        ks, ts, sg, bnd = _sides(on_lo, on_hi, lo, hi)
        X, V = X0.copy(), V0.copy()
        s = np.maximum(sg * (G0[ks, ts] - bnd), IPM_S0)
        out = _mehrotra(lq, N, c, d, e0, ks, ts, sg, bnd, s, cost_w, max_iter, X, V, Xn, Vn, Qm,
                        Sm, Rm, qm, rm)
        if out is None:
            return None
        STATS.interior_iterations += out[0]
        got = X, V, ks, ts, sg, s, out[1]
        out_lo, out_hi = broken(X, V, on_lo, on_hi)
        if not (out_lo.any() or out_hi.any()):
            break
        got = None
        STATS.rescreened += 1
        if rnd == SCREEN_ROUNDS - 2:                 # the last round: every row
            on_lo, on_hi = fin_lo, fin_hi
        else:                                        # a kind broken anywhere: all its steps
            on_lo = on_lo | (out_lo.any(axis=0)[None, :] & fin_lo)
            on_hi = on_hi | (out_hi.any(axis=0)[None, :] & fin_hi)
    if got is None:
        return None
    X, V, ks, ts, sg, s, z = got
    U = np.empty(N)
    cv, dv, ev = rows.c[_Rows.VOLTAGE], rows.d[_Rows.VOLTAGE], rows.e0[_Rows.VOLTAGE]
    U[:N - 1] = X[:N - 1] @ cv + dv * V[:N - 1] + ev
    cl, dl, el = rows.c[_Rows.LAST_VOLTAGE], rows.d[_Rows.LAST_VOLTAGE], rows.e0[_Rows.LAST_VOLTAGE]
    U[N - 1] = X[N - 2] @ cl + dl * V[N - 2] + el
    # per step the carried side with the largest z/s, when that is above 1 (s ≪ z: active)
    ratio = z / s
    order = np.lexsort((ratio, ks))                 # by step, then by ratio: a step's last wins
    last = order[np.append(ks[order][1:] != ks[order][:-1], True)] if len(ks) else order
    last = last[ratio[last] > 1.0]
    act_row = np.full(N, -1, dtype=np.int64)
    act_hi = np.zeros(N, dtype=np.bool_)
    act_row[ks[last]] = ts[last]
    act_hi[ks[last]] = sg[last] < 0
    return U, act_row, act_hi


def _interior_window(G0, lo, hi, fin_lo, fin_hi, A, b, e, x0, N, c, d, e0, cost_w, i_end,
                     target, max_iter, X0, V0, broken):
    """``_interior``'s windowed attempt: (X, V, steps, kinds, signs, slacks, multipliers) of the
    sides carried, or None when they do not fit a window or the answer breaks another row."""
    # (relative to the bound: the last step's speed bound is its braking, α_cap·Ts, far below
    # the speed scale, and a long move's last speed is a fraction of it)
    with np.errstate(invalid="ignore"):
        near_lo = fin_lo & (G0 - lo < WINDOW_SLACK * np.abs(lo))
        near_hi = fin_hi & (hi - G0 < WINDOW_SLACK * np.abs(hi))
    # ω ≥ 0 only where the start breaks it: a move starts and ends near it without binding it
    near_lo[:, _Rows.SPEED] = G0[:, _Rows.SPEED] < lo[:, _Rows.SPEED]
    steps = np.flatnonzero(near_lo.any(axis=1) | near_hi.any(axis=1))
    if len(steps) == 0:
        return None
    pad = max(WINDOW_PAD_STEPS, N // 100)
    k_lo, k_hi = int(steps[0]), int(steps[-1])
    was_lo, was_hi = np.zeros_like(near_lo), np.zeros_like(near_hi)   # broken by an attempt
    for _attempt in range(WINDOW_ATTEMPTS):
        a, w = max(k_lo - pad, 0), min(k_hi + 1 + pad, N - 1)
        if a < WINDOW_PAD_STEPS:
            a = 0
        if w - a > WINDOW_MAX_SHARE * N:
            return None
        on_lo, on_hi = np.zeros_like(near_lo), np.zeros_like(near_hi)
        on_lo[a:w] = fin_lo[a:w] & (G0[a:w] - lo[a:w] < SCREEN_SLACK)
        on_hi[a:w] = fin_hi[a:w] & (hi[a:w] - G0[a:w] < SCREEN_SLACK)
        on_lo[:, _Rows.SPEED] = near_lo[:, _Rows.SPEED]
        on_lo |= was_lo
        on_hi |= was_hi
        on_lo[:a] = on_lo[w:] = on_hi[:a] = on_hi[w:] = False
        ks, ts, sg, bnd = _sides(on_lo, on_hi, lo, hi)
        win = _Window(A, b, e, x0, N, a, w, cost_w, i_end, target)
        n = w - a
        Qm, Sm, qm = np.zeros((n, 3)), np.zeros((n, 2)), np.zeros((n, 2))
        Rm, rm = np.full(n, 2.0 * cost_w), np.zeros(n)
        Xw, Vw = X0[a:w + 1].copy(), V0[a:w].copy()
        Xn, Vn = np.zeros((n + 1, 3)), np.zeros(n)
        s = np.maximum(sg * (G0[ks, ts] - bnd), IPM_S0)
        # the start's end term: the unconstrained optimum is the window's LQ without barriers
        if not win.solve(Qm, Sm, Rm, qm, rm, i_end, Xn, Vn):
            return None
        win.nu_it[:] = win.nu
        out = _mehrotra(lambda Xn, Vn: win.solve(Qm, Sm, Rm, qm, rm, i_end, Xn, Vn), n, c, d,
                        e0, ks - a, ts, sg, bnd, s, cost_w, max_iter, Xw, Vw, Xn, Vn, Qm, Sm, Rm,
                        qm, rm, win.stepped)
        if out is None:
            return None
        STATS.interior_iterations += out[0]
        X, V = win.whole(Xw, Vw)
        out_lo, out_hi = broken(X, V, on_lo, on_hi)
        bad = np.flatnonzero(out_lo.any(axis=1) | out_hi.any(axis=1))
        if len(bad) == 0 and np.all(np.isfinite(X[-1])):
            break
        STATS.rescreened += 1
        if len(bad) == 0:
            return None
        # the window again, reaching over the rows it broke (a speed cap binds wider than the
        # start passes it when the move nearly cruises throughout)
        k_lo, k_hi = min(k_lo, int(bad[0])), max(k_hi, int(bad[-1]))
        was_lo |= out_lo
        was_hi |= out_hi
    else:
        return None
    STATS.windowed += 1
    return X, V, ks, ts, sg, s, out[1]


def _checked(p: DCPlant, Ts: float, X_rad: float, U: np.ndarray):
    """(states, voltages) of the voltages through the exact ZOH model when that trajectory keeps
    every limit and ends at rest on target; else None."""
    omega_cap, alpha_cap = p.omega_cap_rad_s, p.alpha_cap_rad_s2
    V = p.V_max_v
    U = np.clip(U, -V, V)
    S = simulate(zoh(p, Ts), U, rest_state(p))   # one consistent trajectory of the exact model
    w_top = max(p.omega_top_rad_s, 1e-9)
    ok = (np.abs(S[:, 0]).max() <= p.I_max_a * (1 + 1e-9)
          and S[:, 1].min() >= -1e-9 * w_top
          and S[:, 1].max() <= omega_cap * (1 + 1e-9)
          and np.abs(np.diff(S[:, 1])).max() <= alpha_cap * Ts * (1 + 1e-9)
          and abs(S[-1, 1]) <= 1e-6 and abs(S[-1, 2] - X_rad) <= 1e-8 * max(X_rad, 1.0)
          and abs(S[-1, 0] - p.i_rest_a) <= 1e-6 * p.I_max_a)
    return (S, U) if ok else None


def _lifted(p: DCPlant, Ts: float, X_rad: float, rows: "_Rows"):
    """The OE optimum of a long horizon with a stretch at the speed cap, from a shorter one: the
    same move with ``c`` cruise steps fewer (and ``c·ω_cap·Ts`` less distance) has the same
    acceleration and braking (they depend on the cruise's deficit, ``N·ω_cap·Ts − X``, only), and
    its cruise at the fixed point (i, ω_cap) takes the ``c`` steps back in (inputs and active rows
    repeated at its steadiest step). The full horizon's active set from that start settles at once
    when the shorter solve's was exact (the KKT conditions, O(N)); else the lengthened answer is
    optimal to the shorter interior point's tolerance, as the unlifted path's would be. Checked
    through the exact ZOH model either way; None when there is no such stretch (the caller solves
    the horizon whole)."""
    N, w = rows.N, p.omega_cap_rad_s
    deficit = N - X_rad / (w * Ts)                   # steps "lost" against a cruise throughout
    ramp = w / (p.alpha_cap_rad_s2 * Ts) if np.isfinite(p.alpha_cap_rad_s2) else 0.0
    Nr = int(np.ceil(LIFT_DEFICIT_FACTOR * deficit + 2.0 * ramp)) + LIFT_MARGIN_STEPS
    if deficit <= 0.0 or 2 * Nr > N:
        return None
    c = N - Nr
    Xr = X_rad - c * w * Ts
    for _ in range(2):
        out = _lift_once(p, Ts, X_rad, Xr, rows, Nr, c)
        if out is None:
            return None
        err = X_rad - out[0][-1, 2]
        if abs(err) <= LIFT_END_RTOL * max(X_rad, 1.0):
            return out
        # the shorter solve's cruise sat below the cap by its tolerance: the lengthened cruise
        # fell short by as much; the end moves one for one with the shorter horizon's target
        Xr += err
    return None


def _lift_once(p: DCPlant, Ts: float, X_rad: float, Xr: float, rows: "_Rows", Nr: int, c: int):
    w = p.omega_cap_rad_s
    got = _solve_rows(p, Ts, Xr, _Rows(p, float(Ts), Nr, w, p.alpha_cap_rad_s2), MAX_ITER)
    if got is None:
        STATS.failed -= 1                            # not this solve's failure: it goes on whole
        return None
    (S, Ur), act_row, act_hi = got
    # the longest stretch at the cap (to the interior point's tolerance when it was not polished)
    on = np.concatenate([[0], (S[1:-1, 1] >= w * (1.0 - LIFT_CAP_RTOL)).astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(on))
    if len(edges) < 2:
        return None
    runs = edges[1::2] - edges[::2]
    j = int(runs.argmax())
    if runs[j] < LIFT_MARGIN_STEPS:
        return None
    k0 = int(edges[2 * j]) + 1 + runs[j] // 4            # states k0..k1 in the middle half
    k1 = k0 + runs[j] // 2
    step = np.abs(np.diff(S[k0:k1 + 1, :2], axis=0)) / np.array([p.I_max_a, w])
    m = k0 + int(step.max(axis=1).argmin())            # the steadiest step: the fixed point
    if step.max(axis=1).min() > 1e-8:
        return None
    act_full = np.concatenate([act_row[:m], np.full(c, act_row[m]), act_row[m:]])
    hi_full = np.concatenate([act_hi[:m], np.full(c, act_hi[m]), act_hi[m:]])
    U = _active_set(p, Ts, X_rad, rows, act_full, hi_full, LIFT_POLISH_ITER)
    out = _checked(p, Ts, X_rad, U) if isinstance(U, np.ndarray) else None
    if out is not None:
        return out
    # the shorter solve's answer with its cruise lengthened (optimal to its tolerance)
    return _checked(p, Ts, X_rad, np.concatenate([Ur[:m], np.full(c, Ur[m]), Ur[m:]]))


def _solve_rows(p: DCPlant, Ts: float, X_rad: float, rows: "_Rows", max_iter: int,
                method: str = "auto"):
    """``solve`` on given rows: ((states, inputs), active rows, their sides) or None."""
    N = rows.N
    if method in ("auto", "active-set"):
        act_row = np.full(N, -1, dtype=np.int64)
        act_hi = np.zeros(N, dtype=np.bool_)
        U = _active_set(p, Ts, X_rad, rows, act_row, act_hi, max_iter,
                        give_up_on_caps=method == "auto")
        if isinstance(U, np.ndarray):
            out = _checked(p, Ts, X_rad, U)
            if out is not None:
                STATS.active_set += 1
                return out, act_row, act_hi
    if method in ("auto", "interior"):
        got = _interior(p, X_rad, rows)
        if got is not None:
            U_ipm, act_row, act_hi = got
            U = _active_set(p, Ts, X_rad, rows, act_row, act_hi, IPM_POLISH_ITER)
            out = _checked(p, Ts, X_rad, U) if isinstance(U, np.ndarray) else None
            if out is not None:
                STATS.interior += 1
                STATS.polished += 1
                return out, act_row, act_hi
            out = _checked(p, Ts, X_rad, U_ipm)
            if out is not None:
                STATS.interior += 1
                return out, act_row, act_hi
    STATS.failed += 1
    return None


def solve(p: DCPlant, Ts: float, X_rad: float, n_steps: int, *, max_iter: int = MAX_ITER,
          method: str = "auto"):
    """OE optimum (states (N+1,3), inputs (N,)) of a forward move over ``X_rad`` in ``n_steps``
    under the motor's limits and the plant's configured speed/acceleration caps, or None when
    neither method converges or the end conditions cannot be met (an infeasible N).

    ``method``: "auto" — the active set; when a configured speed or acceleration row becomes
    active, the interior point, then the active set from its active rows (exact when it
    settles; else the interior point's answer, optimal to its tolerance), a long horizon under a
    speed cap first from a shorter one (``_lifted``: the cruise put back, certified by the active
    set on the full horizon); "active-set" or "interior" force one of them (the tests)."""
    N = int(n_steps)
    if N < 3:
        return None
    rows = _Rows(p, float(Ts), N, p.omega_cap_rad_s, p.alpha_cap_rad_s2)
    with _BUFFERS:
        if method == "auto" and N >= LIFT_MIN_STEPS and np.isfinite(p.omega_cap_rad_s):
            out = _lifted(p, Ts, X_rad, rows)
            if out is not None:
                STATS.lifted += 1
                return out
        got = _solve_rows(p, Ts, X_rad, rows, max_iter, method)
    return None if got is None else got[0]
