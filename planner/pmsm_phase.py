"""Time-optimal PMSM moves by a phase-plane (switching-curve) construction, field weakening included.

A rest-to-rest OT move of one axis is an acceleration as hard as the limits allow, a switch, and a
braking as hard as they allow (thesis 4.1, 7.3). For the PMSM the largest acceleration depends on
the speed: below base speed full current with i_d = 0, above it the current moves along the
polygon (6.37) towards i_d,min while the voltage rides the hexagon (6.36) (field weakening, 6.2).

* **Quasi-steady boundary.** At each electrical speed ω the steady voltage is affine in the current,
  v = R i + ω L [[0, -1], [1, 0]] i + [0, ω λ], so the hardest accelerating (braking) current is a
  two-variable LP over the polygon and the hexagon's rows; it is tabulated once per axis.
* **Construction at Ts.** A per-step controller drives the real model (6.14): with ω frozen over
  the step the current obeys dz/dt = (-R/L - jω) z + (u - jωλ)/L (z = i_d + j i_q), whose exact
  zero-order-hold map is z⁺ = α + β u (ω taken at mid-step); the voltage u held over the step is the point of the hexagon,
  with z⁺ inside the polygon, whose z⁺ comes closest to the boundary current at the next speed
  (a projection onto a convex polygon of ten half-planes). The current therefore rises, reverses
  and falls as fast as the voltage allows and otherwise tracks the boundary. States are integrated
  by the same RK4 as :func:`planner.pmsm_model.simulate_zoh`.
* **Switch and landing.** The acceleration from rest is the same for every distance (cached per
  axis and direction). From its state at a switch instant s (fractional: the step's input blends
  the accelerating and braking voltages) the braking runs until a look-ahead says that ramping the
  current to the holding current now still leaves ω >= 0 at the end of the ramp and one step later
  would not; that ramp lands the axis at rest. The landing angle grows with s, so a bisection on s
  puts it on the target. A switch in the cruise (the profile's state repeats, only the angle
  grows) lands exactly as the cruise's own landings, tabulated once per axis and direction at a
  few fractions of a step, shifted by whole steps: they give the search its first guess.

The result is checked like the NLP's (``planner.pmsm_ocp``): re-simulated from rest, current inside
the circle at every sample, voltage inside the hexagon, ω >= 0, on target at rest. The NLP is the
oracle in tests and benchmarks (the OT times agree within ~0.2 %) and the fallback when the
construction fails (circle limits, no field weakening with i_d ≡ 0 are not built here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.compiled import njit_cached, unliteral_intrinsic
from planner.pmsm_model import (PMSMParams, current_polygon, holding_current_a, param_vector,
                                derivative, rk4_step, voltage_hexagon)

CURRENT_MARGIN_REL = 5e-4     # the controller keeps the predicted current this far inside the
                              # polygon (the frozen-ω prediction is off by ~1e-5 of I_max)
SUBSTEPS = 4                  # RK4 steps per Ts, as planner.pmsm_ocp.FINE_SUBSTEPS
N_SPEED = 4000                # boundary table points
MAX_PROFILE_S = 30.0          # the acceleration profile is extended up to this long
LAND_SPEED_FACTOR = 3.0       # look ahead for the landing below this x (a_brake · ramp time)
ROOT_ITER = 40
LAND_TOL_E_RAD = 1e-3         # the switch's search stops this close to the target (electrical rad:
                              # 0.4-0.5 µm on the presets, spread over the move by the caller's end
                              # correction); at 1e-9 x the distance the last two of six landings
                              # crept from 2e-3 to 0 rad through the landing's step-wise kinks ...
LAND_TOL_REL = 1e-4           # ... or this x the distance, up to LAND_TOL_MAX_E_RAD: the landing
LAND_TOL_MAX_E_RAD = 1e-2     # angle jumps by ~1e-4 x the distance between switches a hundredth of
                              # a step apart (the ramp starts at a whole step), so on the lab's
                              # 40-80 mm moves the search chased 1e-3 through 5-8 landings of noise
                              # (the check allows 2e-3 x the distance; 1e-2 rad is 5 µm on the lab)
LEAD_ACC_S = 5e-4             # the accelerating reference: the boundary this far ahead
CAP_MARGIN_REL = 1e-4         # the construction keeps the speed and acceleration limits this far
CAP_SETTLE_S = 1e-3           # the speed limit is approached with this time constant
CRUISE_REL = 1e-12            # profile steps whose state (but the angle) and input repeat this
                              # closely (relative to I, ω, V scales) are cruise
CRUISE_MIN_STEPS = 64         # ... when at least this many of them end the profile
CRUISE_FRACTIONS = tuple(np.arange(8) / 8)   # the cruise's landings, switched this far into a step


# ----------------------------------------------------------------------------------------------
# Small geometry in numba

_unliteral = unliteral_intrinsic()


@njit_cached()
def _feasible(G, g, u0, u1, tol):
    for r in range(G.shape[0]):
        if G[r, 0] * u0 + G[r, 1] * u1 > g[r] + tol:
            return False
    return True


@njit_cached()
def _max_abs(g):
    """max |g| of a 1-D array (0 when empty), by a loop: numpy's reduction compiles its own
    kernels (~1 s of a fresh install's first audit)."""
    top = 0.0
    for r in range(g.shape[0]):
        top = max(top, abs(g[r]))
    return top


@njit_cached()
def _tolerance(g):
    """1e-9 x (1 + max |g|): the rows' feasibility tolerance."""
    return 1e-9 * (1.0 + _max_abs(g))


@njit_cached()
def _vertex(G, g, r, s, tol):
    """Where rows r and s of G x <= g meet, and whether that point is feasible."""
    det = G[r, 0] * G[s, 1] - G[r, 1] * G[s, 0]
    if abs(det) < 1e-14:
        return 0.0, 0.0, False
    x0 = (g[r] * G[s, 1] - G[r, 1] * g[s]) / det
    x1 = (G[r, 0] * g[s] - g[r] * G[s, 0]) / det
    return x0, x1, _feasible(G, g, x0, x1, tol)


@njit_cached()
def _project(G, g, p0, p1):
    """Euclidean projection of (p0, p1) onto {u: G u <= g} (2-D, a few rows): (u0, u1, ok)."""
    tol = _tolerance(g)
    if _feasible(G, g, p0, p1, tol):
        return p0, p1, True
    best = np.inf
    b0, b1 = p0, p1
    m = G.shape[0]
    for r in range(m):
        n2 = G[r, 0] ** 2 + G[r, 1] ** 2
        t = (G[r, 0] * p0 + G[r, 1] * p1 - g[r]) / n2
        c0, c1 = p0 - t * G[r, 0], p1 - t * G[r, 1]
        if _feasible(G, g, c0, c1, tol):
            d = (c0 - p0) ** 2 + (c1 - p1) ** 2
            if d < best:
                best, b0, b1 = d, c0, c1
    for r in range(m):
        for s in range(r + 1, m):
            x0, x1, ok = _vertex(G, g, r, s, tol)
            if ok:
                d = (x0 - p0) ** 2 + (x1 - p1) ** 2
                if d < best:
                    best, b0, b1 = d, x0, x1
    return b0, b1, best < np.inf


@njit_cached()
def _lp_max(G, g, c0, c1):
    """max c·x over {G x <= g} (2-D, bounded) by its vertices: (x0, x1, ok)."""
    tol = _tolerance(g)
    best = -np.inf
    b0 = b1 = 0.0
    m = G.shape[0]
    for r in range(m):
        for s in range(r + 1, m):
            x0, x1, ok = _vertex(G, g, r, s, tol)
            if ok:
                v = c0 * x0 + c1 * x1
                if v > best:
                    best, b0, b1 = v, x0, x1
    return b0, b1, best > -np.inf


# ----------------------------------------------------------------------------------------------
# The boundary table


@njit_cached()
def _boundary(Ai, bi, Av, bv, pv, w_grid, braking, q_cap):
    """Per speed: the current (i_d, i_q) of the largest (braking: most negative) i_q within the
    polygon whose steady voltage lies in the hexagon; ties go to the i_d nearest 0. (Braking
    above ω_idmin the NLP goes beyond it, using the L di/dt of a growing current; capping there
    costs ~0.5 % of OT time on the notional machine's 100 rad, < 0.2 % on the lab and the mill.
    A cap at a lower speed's boundary let the rotation term drag i_d out of the polygon.)"""
    R, L, lam = pv[0], pv[1], pv[2]
    n = w_grid.shape[0]
    out = np.zeros((n, 2))
    G = np.zeros((Ai.shape[0] + Av.shape[0] + 1, 2))
    g = np.zeros(G.shape[0])
    sgn = -1.0 if braking else 1.0
    q_big = _max_abs(bi) * 4.0              # a bound the polygon makes redundant
    for k in range(n):
        w = w_grid[k]
        # the configured acceleration: sgn·i_q <= q_cap[k] (inf: no row)
        G[-1, 1], g[-1] = sgn, min(q_cap[k], 2.0 * q_big)
        for r in range(Ai.shape[0]):
            G[r, 0], G[r, 1], g[r] = Ai[r, 0], Ai[r, 1], bi[r]
        for r in range(Av.shape[0]):
            # v_d = R i_d - w L i_q, v_q = w L i_d + R i_q + w lam
            q = Ai.shape[0] + r
            G[q, 0] = Av[r, 0] * R + Av[r, 1] * w * L
            G[q, 1] = -Av[r, 0] * w * L + Av[r, 1] * R
            g[q] = bv[r] - Av[r, 1] * w * lam
        x0, x1, ok = _lp_max(G, g, 1e-6, sgn)
        if ok:
            out[k, 0], out[k, 1] = x0, x1
        elif k > 0:
            out[k, 0], out[k, 1] = out[k - 1, 0], out[k - 1, 1]
    return out


@dataclass(frozen=True)
class _Axis:
    """What the construction needs of one axis and direction."""
    pv: np.ndarray            # planner.pmsm_model.param_vector
    Ai: np.ndarray
    bi: np.ndarray            # polygon, shrunk by CURRENT_MARGIN_REL
    Av: np.ndarray
    bv: np.ndarray
    w_grid: np.ndarray        # electrical rad/s
    acc: np.ndarray           # (n, 2) boundary currents accelerating
    brk: np.ndarray           # (n, 2) braking
    i_hold: float
    a_brake: float            # electrical rad/s² of braking at full current, at rest
    ramp_s: float             # L·I/V: the current's reversal scale
    settle_a: float           # the landing ramp is done within this many A of the holding current
    w_cap: float              # the speed limit the construction keeps (electrical rad/s; inf: none)
    a_cap: float              # ... and the acceleration limit (electrical rad/s²)


@lru_cache(maxsize=32)
def axis_data(p: PMSMParams, direction: float) -> _Axis:
    Ai, bi = current_polygon(p)
    Av, bv = voltage_hexagon(p)
    bi = bi.copy()
    # shrink towards the origin (rows with a zero bound, i_d <= 0, stay)
    bi -= CURRENT_MARGIN_REL * p.I_max_a * np.hypot(Ai[:, 0], Ai[:, 1]) * (bi > 0)
    pv = param_vector(p, direction)
    # the top speed: where even the field-weakening boundary leaves no accelerating torque; at
    # most V/(λ - L|i_d,min|)-ish, bounded generously
    w_hi = 1.2 * p.V_max_v / max(p.lambda_v_s_rad + p.L_h * p.id_min_a, 0.05 * p.lambda_v_s_rad)
    w_cap = p.omega_cap_e * (1.0 - CAP_MARGIN_REL)
    w_grid = np.linspace(0.0, min(w_hi, 1.05 * w_cap), N_SPEED)
    # the configured acceleration as an i_q bound per speed: kq i_q - friction(ω) - load within
    # ±α_cap (the load at the grid speed; the Coulomb term fades in below ε)
    R, L, lam, kq, bj, pj, ts, tg, eps = pv
    a_cap = p.alpha_cap_e * (1.0 - CAP_MARGIN_REL)
    drag = bj * w_grid + pj * (ts * w_grid / (w_grid + eps) + tg)
    acc = _boundary(Ai, bi, Av, bv, pv, w_grid, False, (a_cap + drag) / kq)
    brk = _boundary(Ai, bi, Av, bv, pv, w_grid, True, (a_cap - drag) / kq)
    a_brake = min(p.accel_per_a_e * p.I_max_a, a_cap)
    return _Axis(pv, Ai, bi, Av, bv, w_grid, acc, brk, holding_current_a(p, direction), a_brake,
                 p.L_h * p.I_max_a / p.V_max_v, 1e-4 * p.I_max_a, w_cap, a_cap)


# ----------------------------------------------------------------------------------------------
# The per-step controller and integrator


@njit_cached()
def _rk4(x, vd, vq, pv, Ts, S):
    h = Ts / S
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    for _ in range(S):
        x0, x1, x2, x3 = rk4_step(x0, x1, x2, x3, vd, vq, vd, vq, vd, vq, h, pv,
                                  _unliteral(False))    # the simulator's compile of it
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = x0, x1, x2, x3
    return out


@njit_cached()
def _interp(w_grid, tab, w):
    dw = w_grid[1] - w_grid[0]
    f = max(w, 0.0) / dw
    k = int(f)
    if k >= w_grid.shape[0] - 1:
        return tab[-1, 0], tab[-1, 1]
    a = f - k
    return (tab[k, 0] + a * (tab[k + 1, 0] - tab[k, 0]),
            tab[k, 1] + a * (tab[k + 1, 1] - tab[k, 1]))


@njit_cached()
def _cdiv(ar, ai, br, bi):
    """(ar + j ai) / (br + j bi) as numba divides complex numbers (CPython's algorithm); NaN
    where numba would raise ZeroDivisionError."""
    abs_br, abs_bi = abs(br), abs(bi)
    if abs_br >= abs_bi:
        if abs_br == 0.0:
            return np.nan, np.nan
        ratio = bi / br
        denom = br + bi * ratio
        return (ar + ai * ratio) / denom, (ai - ar * ratio) / denom
    if abs_bi >= abs_br:
        ratio = br / bi
        denom = br * ratio + bi
        return (ar * ratio + ai) / denom, (ai * ratio - ar) / denom
    return np.nan, np.nan                   # a NaN in the divisor


@njit_cached()
def _rows(x, pv, Ai, bi, Av, bv, Ts):
    """The held voltages u allowed at state x as rows G u <= g (hexagon; next current, by the
    frozen-ω exact ZOH map z⁺ = α + β u, inside the polygon; two spare rows), and α, β (real and imaginary parts)."""
    R, L, lam = pv[0], pv[1], pv[2]
    # ω at mid-step: frozen at the start, the rotation term misplaced i_d by ~0.02 A when braking
    # hard at speed
    w = x[2] + 0.5 * Ts * derivative(x[0], x[1], x[2], 0.0, 0.0, pv, _unliteral(False))[2]
    # s = -R/L - jω, E = exp(s Ts), β = (E - 1)/(s L), α = E z - β jωλ: numba's complex
    # arithmetic written out in reals (a real operand taken as complex with a zero imaginary
    # part, CPython's product and quotient, cmath.exp's finite case), the same numbers bit for
    # bit; numba's complex code was ~1 s of a fresh install's compile
    sr, si = -R / L, -w
    tr, ti = sr * Ts - si * 0.0, sr * 0.0 + si * Ts
    m = math.exp(tr)
    Er, Ei = m * math.cos(ti), m * math.sin(ti)
    br, bim = _cdiv(Er - 1.0, Ei - 0.0, sr * L - si * 0.0, sr * 0.0 + si * L)
    wl = w * lam
    alpha_r = (Er * x[0] - Ei * x[1]) - (br * 0.0 - bim * wl)
    alpha_i = (Er * x[1] + Ei * x[0]) - (br * wl + bim * 0.0)
    m1, m2 = Av.shape[0], Ai.shape[0]
    G = np.zeros((m1 + m2 + 2, 2))
    g = np.zeros(m1 + m2 + 2)
    for r in range(m1):
        G[r, 0], G[r, 1], g[r] = Av[r, 0], Av[r, 1], bv[r]
    for r in range(m2):
        # Ai (alpha + B u) <= bi with B = [[br, -bim], [bim, br]]
        G[m1 + r, 0] = Ai[r, 0] * br + Ai[r, 1] * bim
        G[m1 + r, 1] = -Ai[r, 0] * bim + Ai[r, 1] * br
        g[m1 + r] = bi[r] - Ai[r, 0] * alpha_r - Ai[r, 1] * alpha_i
    return G, g, alpha_r, alpha_i, br, bim


@njit_cached()
def _control(x, zr0, zr1, pv, Ai, bi, Av, bv, Ts):
    """The held voltage (v_d, v_q) whose next current comes nearest (zr0, zr1); ok False when
    no input keeps the polygon."""
    G, g, alpha_r, alpha_i, br, bim = _rows(x, pv, Ai, bi, Av, bv, Ts)
    u0, u1 = _cdiv(zr0 - alpha_r, zr1 - alpha_i, br, bim)
    return _project(G[:-2], g[:-2], u0, u1)


@njit_cached()
def _control_hard(x, d_ref, q_ref, q_sign, pv, Ai, bi, Av, bv, Ts):
    """The held voltage that moves i_q hardest in the direction ``q_sign``, but not beyond the
    boundary current ``q_ref`` (beyond it the voltage cannot hold the current: at speed the
    rotation term drags i_d out of the polygon), with the next i_d at most ``d_ref`` (field
    weakening as the boundary asks). When no input does that, the one nearest the boundary."""
    G, g, alpha_r, alpha_i, br, bim = _rows(x, pv, Ai, bi, Av, bv, Ts)
    m = G.shape[0] - 2
    # i_d⁺ = α_r + br u_d - bim u_q <= d_ref;  q_sign·i_q⁺ <= q_sign·q_ref,
    # i_q⁺ = α_i + bim u_d + br u_q
    G[m, 0], G[m, 1], g[m] = br, -bim, d_ref - alpha_r
    G[m + 1, 0], G[m + 1, 1] = q_sign * bim, q_sign * br
    g[m + 1] = q_sign * (q_ref - alpha_i)
    eps = 1e-6                      # tie-break: the next i_d near d_ref
    u0, u1, ok = _lp_max(G, g, q_sign * bim + eps * br, q_sign * br - eps * bim)
    if ok:
        return u0, u1, True
    u0, u1 = _cdiv(d_ref - alpha_r, q_ref - alpha_i, br, bim)
    return _project(G[:-2], g[:-2], u0, u1)


@njit_cached()
def _accelerate(x0, n, pv, Ai, bi, Av, bv, w_grid, acc, Ts, S, lead_s, w_cap, tau_s, a_cap):
    """n steps of the hardest acceleration from x0: states (n+1, 4), inputs (n, 2), ok. The
    reference is the boundary at the speed ``lead_s`` seconds ahead (the current needs voltage to move
    along the boundary, which is spare only before the boundary is reached)."""
    X = np.empty((n + 1, 4))
    U = np.empty((n, 2))
    # element by element: a row assignment (X[k] = x) compiles numba's shape-mismatch
    # message, string formatting included (~4 s of a fresh install's first audit)
    for j in range(4):
        X[0, j] = x0[j]
    x = x0.copy()
    R, L, lam, kq, bj, pj, ts, tg, eps = pv
    for k in range(n):
        r0, r1 = _interp(w_grid, acc, x[2] + lead_s * max(pv[3] * x[1] - pv[4] * x[2], 0.0))
        if w_cap < np.inf:
            # at the speed limit: the current that holds the speed, plus a first-order approach
            # (time constant tau_s) from the speed the current will have brought in lead_s
            i_ss = (bj * w_cap + pj * (ts * w_cap / (w_cap + eps) + tg)) / kq
            w_ahead = x[2] + lead_s * (kq * x[1] - bj * x[2] - pj * (ts * x[2] / (x[2] + eps) + tg))
            q_cap = i_ss + (w_cap - w_ahead) / (kq * tau_s)
            r1 = min(r1, q_cap)
        if a_cap < np.inf:
            # the acceleration limit at the present speed (the table's is at the speed ahead,
            # where the Coulomb drag has grown: near rest that let 0.7 % more through)
            r1 = min(r1, (a_cap + bj * x[2] + pj * (ts * x[2] / (x[2] + eps) + tg)) / kq)
        u0, u1, ok = _control_hard(x, r0, r1, 1.0, pv, Ai, bi, Av, bv, Ts)
        if not ok:
            return X[:k + 1], U[:k], False
        U[k, 0], U[k, 1] = u0, u1
        x = _rk4(x, u0, u1, pv, Ts, S)
        for j in range(4):
            X[k + 1, j] = x[j]
    return X, U, True


@njit_cached()
def _ramp_end_speed(x, i_hold, pv, Ai, bi, Av, bv, Ts, S, max_steps, tol):
    """ω when the current, driven to (0, i_hold) as fast as the voltage allows from x, gets
    there (within ``tol`` A); and the steps it took. -inf if ω went negative first."""
    for k in range(max_steps):
        if abs(x[1] - i_hold) <= tol and abs(x[0]) <= tol:
            return x[2], k
        u0, u1, ok = _control(x, 0.0, i_hold, pv, Ai, bi, Av, bv, Ts)
        x = _rk4(x, u0, u1, pv, Ts, S)
        if x[2] < 0.0:
            return -np.inf, k + 1
    return x[2], max_steps


@njit_cached()
def _brake_and_land(x0, pv, Ai, bi, Av, bv, w_grid, brk, i_hold, w_land, Ts, S, max_steps, tol):
    """Brake from x0 as hard as the limits allow, then land at rest: states (m+1, 4), inputs
    (m, 2), ok. The landing ramp starts at the last step from which it still ends with ω >= 0.
    (One exit: each return of array views is code of its own for numba and LLVM.)"""
    X = np.empty((max_steps + 1, 4))
    U = np.empty((max_steps, 2))
    for j in range(4):
        X[0, j] = x0[j]
    x = x0.copy()
    k = 0
    ramp = False
    landed = False
    ramp_len = 400
    while k < max_steps:
        if not ramp and x[2] <= w_land:
            # would ramping one braking step later still land with ω >= 0?
            r0, r1 = _interp(w_grid, brk, x[2])
            b0, b1, okb = _control_hard(x, r0, r1, -1.0, pv, Ai, bi, Av, bv, Ts)
            if not okb:
                break
            xn = _rk4(x, b0, b1, pv, Ts, S)
            wl, _ = _ramp_end_speed(xn, i_hold, pv, Ai, bi, Av, bv, Ts, S, ramp_len, tol)
            if wl < 0.0 or xn[2] < 0.0:
                ramp = True
        if ramp:
            if abs(x[1] - i_hold) <= tol and abs(x[0]) <= tol:
                landed = True
                break
            u0, u1, ok = _control(x, 0.0, i_hold, pv, Ai, bi, Av, bv, Ts)
        else:
            r0, r1 = _interp(w_grid, brk, x[2])
            u0, u1, ok = _control_hard(x, r0, r1, -1.0, pv, Ai, bi, Av, bv, Ts)
        if not ok:
            break
        U[k, 0], U[k, 1] = u0, u1
        x = _rk4(x, u0, u1, pv, Ts, S)
        for j in range(4):
            X[k + 1, j] = x[j]
        k += 1
        if x[2] < 0.0:
            break
    return X[:k + 1], U[:k], landed


# ----------------------------------------------------------------------------------------------
# Driver


class _Profile:
    """The hardest acceleration from rest of one axis and direction, extended on demand."""

    def __init__(self, ax: _Axis, Ts: float):
        self.ax, self.Ts = ax, Ts
        self.X = np.array([[0.0, ax.i_hold, 0.0, 0.0]])
        self.U = np.zeros((0, 2))
        self.cruise: "tuple[int, float, np.ndarray] | None" = None   # see cruise_landing

    def cruise_landing(self, max_steps: int) -> "tuple[int, float, np.ndarray] | None":
        """(k, dθ, θ_land): the first step k from which the profile cruises (state and input
        repeat, only the angle grows, by dθ electrical rad per step) and the end angles of the
        landings switched at k + CRUISE_FRACTIONS (NaN: not landed yet, see cruise_end), or None
        (no cruise within the profile built so far). A switch at a + f for any a >= k lands
        exactly (a - k)·dθ further than one at k + f: the braking starts from the same state."""
        if self.cruise is not None:
            return self.cruise
        X, U = self.X, self.U
        scale = np.array([1.0, 1.0, max(abs(X[-1, 2]), 1.0)])
        same = np.all(np.abs(X[1:len(U) + 1, :3] - X[:len(U), :3]) <= CRUISE_REL * scale, axis=1)
        same &= np.all(np.abs(np.diff(U, axis=0, prepend=U[:1])) <= CRUISE_REL * self.ax.bv.max(), axis=1)
        # the first step of the final run of repeating steps (more than CRUISE_MIN_STEPS of them)
        if len(same) < CRUISE_MIN_STEPS or not same[-CRUISE_MIN_STEPS:].all():
            return None
        k = len(same) - int(np.argmin(same[::-1])) if not same.all() else 0
        if k + CRUISE_MIN_STEPS >= len(same):
            return None
        ends = np.full(len(CRUISE_FRACTIONS), np.nan)
        self.cruise = (k, float(X[k + 1, 3] - X[k, 3]), ends)
        if self.cruise_end(0, max_steps) is None:
            self.cruise = None
        return self.cruise

    def cruise_end(self, i: int, max_steps: int) -> "float | None":
        """The end angle of the cruise's landing at fraction i (i = len: the next step's 0),
        landed when first asked (each move asks for at most two: no move pays for the table)."""
        k, dth, ends = self.cruise
        if i == len(ends):
            e0 = self.cruise_end(0, max_steps)
            return None if e0 is None else e0 + dth
        if np.isnan(ends[i]):
            out = _landing(self, k + CRUISE_FRACTIONS[i], max_steps)
            if out is None:
                return None
            ends[i] = out[0][-1, 3]
        return float(ends[i])

    def upto(self, n: int) -> bool:
        if len(self.U) >= n:
            return True
        if n * self.Ts > MAX_PROFILE_S:
            return False
        ax = self.ax
        more = max(n - len(self.U), len(self.U), 256)
        X, U, ok = _accelerate(self.X[-1].copy(), more, ax.pv, ax.Ai, ax.bi, ax.Av, ax.bv,
                               ax.w_grid, ax.acc, self.Ts, SUBSTEPS, LEAD_ACC_S, ax.w_cap,
                               CAP_SETTLE_S, ax.a_cap)
        self.X = np.vstack([self.X, X[1:]])
        self.U = np.vstack([self.U, U])
        return ok and len(self.U) >= n


_PROFILES: "dict[tuple, _Profile]" = {}


def _profile(p: PMSMParams, direction: float, Ts: float) -> _Profile:
    key = (p, direction, float(Ts))
    if key not in _PROFILES:
        _PROFILES[key] = _Profile(axis_data(p, direction), float(Ts))
    return _PROFILES[key]


@dataclass
class PhaseMove:
    n_steps: int
    X: np.ndarray             # (N+1, 4) states at k·Ts, solver frame
    U: np.ndarray             # (N, 2) held voltages (v_d, v_q)


def _landing(prof: _Profile, s: float, max_steps: int):
    """Switch at the (fractional) step s: (states, inputs, ok) of the whole move."""
    ax, Ts = prof.ax, prof.Ts
    a = int(math.floor(s))
    f = s - a
    if not prof.upto(a + 1):
        return None
    x = prof.X[a].copy()
    r0, r1 = _interp(ax.w_grid, ax.brk, x[2])
    b0, b1, ok = _control_hard(x, r0, r1, -1.0, ax.pv, ax.Ai, ax.bi, ax.Av, ax.bv, Ts)
    if not ok:
        return None
    u = f * prof.U[a] + (1.0 - f) * np.array([b0, b1])     # s = a: brake from step a on
    x1 = _rk4(x, u[0], u[1], ax.pv, Ts, SUBSTEPS)
    w_land = LAND_SPEED_FACTOR * ax.a_brake * max(ax.ramp_s, Ts) + 2.0 * ax.a_brake * Ts
    Xb, Ub, ok = _brake_and_land(x1, ax.pv, ax.Ai, ax.bi, ax.Av, ax.bv, ax.w_grid, ax.brk,
                                 ax.i_hold, w_land, Ts, SUBSTEPS, max_steps, ax.settle_a)
    if not ok:
        return None
    X = np.vstack([prof.X[:a + 1], Xb])
    U = np.vstack([prof.U[:a], u[None, :], Ub])
    return X, U


def _braking_distance(ax: _Axis) -> np.ndarray:
    """Quasi-steady angle (electrical rad) to brake from each table speed to rest along the
    braking boundary: the switch's first guess."""
    R, L, lam, kq, bj, pj, ts, tg, eps = ax.pv
    w = ax.w_grid
    a_dn = kq * np.maximum(-ax.brk[:, 1], 0.0) + bj * w + pj * (ts * w / (w + eps) + tg)
    f = w / np.maximum(a_dn, 1e-9)
    return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(w))])


def _first_guess(prof: _Profile, theta_e: float) -> "tuple[int, float] | None":
    """The profile step from which braking along the boundary ends nearest ``theta_e``, and how
    fast that quasi-steady landing angle grows with the switch step there (electrical rad/step)."""
    ax = prof.ax
    D = _braking_distance(ax)
    n = max(len(prof.U), 256)
    while True:
        ok = prof.upto(n)
        reach = prof.X[:, 3] + np.interp(prof.X[:, 2], ax.w_grid, D)
        k = int(np.searchsorted(reach, theta_e))
        if k < len(reach):
            lo, hi = max(k - 1, 0), min(k + 1, len(reach) - 1)
            return k, float((reach[hi] - reach[lo]) / max(hi - lo, 1))
        if not ok:
            return None
        n *= 2


def land_tolerance_e_rad(theta_e: float) -> float:
    """How close to ``theta_e`` (electrical rad) the switch's search lands a move."""
    return min(max(LAND_TOL_REL * theta_e, LAND_TOL_E_RAD), LAND_TOL_MAX_E_RAD)


def phase_ot(p: PMSMParams, theta_e: float, direction: float, Ts: float) -> "PhaseMove | None":
    """The constructed OT move over ``theta_e`` (electrical rad) or None."""
    if not p.field_weakening or p.constraints != "polygon":
        return None
    prof = _profile(p, direction, Ts)
    guess = _first_guess(prof, theta_e)
    if guess is None:
        return None
    a0, slope = guess
    max_steps = 4 * a0 + 2000
    first = float(a0)
    cruise = prof.cruise_landing(max_steps) if a0 > 0 else None
    if cruise is not None and a0 > cruise[0] + 1:
        # a switch in the cruise: the cruise's own landings, shifted, are the first guess (the
        # quasi-steady braking distance missed by ~6 steps on the lab: 5-9 landings a move);
        # interpolated between fractions, as the switch step's blended input is not linear
        k, dth, ends = cruise
        a = math.floor((theta_e - ends[0]) / dth)
        rest = theta_e - a * dth
        f = [*CRUISE_FRACTIONS, 1.0]
        i = min(max(int((rest - ends[0]) / dth * len(ends)), 0), len(ends) - 1)
        for _ in range(len(ends)):        # the fractions' interval that holds the target
            lo_e, hi_e = prof.cruise_end(i, max_steps), prof.cruise_end(i + 1, max_steps)
            if lo_e is None or hi_e is None or not lo_e < hi_e:
                break
            if rest < lo_e and i > 0:
                i -= 1
            elif rest > hi_e and i < len(ends) - 1:
                i += 1
            else:
                first = max(k + a + float(np.interp(rest, [lo_e, hi_e], [f[i], f[i + 1]])),
                            k + 1.0)
                break
    memo: dict = {}

    def g(s):
        if s not in memo:
            out = _landing(prof, s, max_steps)
            memo[s] = (None, None) if out is None else (out[0][-1, 3] - theta_e, out)
        return memo[s]

    # bracket the switch around the first guess, then regula falsi (Illinois). The first probe:
    # the quasi-steady slope's secant step, 20 % long so it lands across the root (a step of
    # 1 % of a0 missed by 5x the first guess's error, 20x more than this one)
    step = max(4.0, 0.01 * a0)
    lo = hi = first
    g_lo, _ = g(lo)
    if g_lo is None:
        return None
    tol = land_tolerance_e_rad(theta_e)
    if slope > 0.0:
        step = min(step, max(1.2 * abs(g_lo) / slope, 1e-3))
    if abs(g_lo) <= tol:
        g_hi = g_lo                     # on target at the first guess: no bracket, no search
    elif g_lo < 0:
        g_hi = g_lo
        while g_hi < 0:
            lo, g_lo = hi, g_hi
            hi += step
            step *= 2
            g_hi, _ = g(hi)
            if g_hi is None:
                return None
    else:
        g_hi = g_lo
        while g_lo >= 0:
            if lo == 0.0:
                return None             # shorter than the shortest landing: the NLP
            hi, g_hi = lo, g_lo
            lo = max(0.0, lo - step)
            step *= 2
            g_lo, _ = g(lo)
            if g_lo is None:
                return None
    side = 0
    for _ in range(ROOT_ITER):
        if hi - lo < 1e-6 or min(-g_lo, g_hi) <= tol:
            break
        mid = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        g_mid, _ = g(mid)
        if g_mid is None:
            return None
        if g_mid >= 0:
            hi, g_hi = mid, g_mid
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = mid, g_mid
            if side == -1:
                g_hi *= 0.5
            side = -1
    X, U = min((v[1] for v in memo.values() if v[1] is not None),
               key=lambda o: abs(o[0][-1, 3] - theta_e))
    return PhaseMove(len(U), X, U)
