"""Compiled sampling of planned path pieces (numba, cached on disk where it can be: ``planner.compiled``).

:func:`sample_pieces` evaluates the trapezoidal speed profile of each planned line or blend arc of
:mod:`planner.controller` at the sample times, and the pose, velocity and acceleration there, with
the formulas of the profile written per sample (one pass, no temporary arrays per phase and kind).
Programmed arcs are left to their own geometry (``ArcGeometry.eval``): the kernel returns their
path length, speed and tangential acceleration.

:func:`build_segments` turns those samples into the per-axis references of every segment they
cover (still axes holding, the inverse dynamics of the moving ones), all segments in one pass.
"""

from __future__ import annotations

import math

import numpy as np
from planner.compiled import fma_intrinsic, njit_cached, sincos_intrinsic, unliteral_intrinsic
from planner.inverse_dynamics import torque_constant_n_m_a

sincos = sincos_intrinsic()
_unliteral = unliteral_intrinsic()

LINE, BLEND, ARC = 0, 1, 2


# The per-sample helpers take and return scalars only: numba counts references to every array
# handed to a function (inlined or not), per call, which cost the samplers half their time.

@njit_cached(inline="always")
def _profile_at(tau_raw, ta, tc, td, v0, a, vpk, length, v_end):  # pragma: no cover - compiled
    """(path mm, speed mm/s, tangential acceleration mm/s²) of a piece's trapezoid (its phase
    times s, start speed, acceleration, peak speed, length, end speed) ``tau_raw`` s after its
    start; past its end at rest on that end (speed ``v_end``, no acceleration)."""
    dur = ta + tc + td
    tau = min(max(tau_raw, 0.0), dur)
    s_a = v0 * ta + 0.5 * a * ta * ta
    x_dec = tau - ta - tc
    if tau < ta:
        s = v0 * tau + 0.5 * a * tau * tau
        v = v0 + a * tau
        at = a
    elif x_dec > 0.0:
        s = s_a + vpk * (tc + x_dec) - 0.5 * a * x_dec * x_dec
        v = vpk - a * x_dec
        at = -a
    else:
        s = s_a + vpk * (tau - ta)
        v = vpk
        at = 0.0
    s = min(max(s, 0.0), length)
    if tau_raw > dur:
        v = v_end
        at = 0.0
    return s, v, at


@njit_cached(inline="always")
def _line_row(p0, d1, s, v, at):  # pragma: no cover - compiled
    """(pos, vel, acc) of one pose row on a line (start ``p0``, direction ``d1``) at path ``s``,
    speed ``v``, tangential acceleration ``at``."""
    return p0 + d1 * s, d1 * v, d1 * at


@njit_cached(inline="always")
def _arc_row(p0, e1, e2, R, c, sn, v, at):  # pragma: no cover - compiled
    """(pos, vel, acc) of one pose row on a blend arc (centre ``p0``, radius ``R``, frame ``e1``,
    ``e2``) at the angle whose cos and sin are ``c``, ``sn``."""
    radial = e1 * c + e2 * sn
    d1 = -e1 * sn + e2 * c
    d2 = -radial / R
    return p0 + R * radial, d1 * v, d2 * (v * v) + d1 * at


@njit_cached()
def sample_pieces(t, k, t0, ta, tc, td, v0, a, vpk, length, v_end, kind, p0, u, e1, e2, radius,
                  pos, vel, acc, s_out, v_out, at_out):  # pragma: no cover - compiled
    """Fill ``pos``/``vel``/``acc`` (6 × n) at times ``t`` (s) on piece ``k[i]`` of each sample, and
    ``s_out``/``v_out``/``at_out`` (path mm, mm/s, mm/s²). A time past its piece's end is at rest
    on that end (speed ``v_end``, no acceleration)."""
    n = t.size
    for i in range(n):
        j = k[i]
        s, v, at = _profile_at(t[i] - t0[j], ta[j], tc[j], td[j], v0[j], a[j], vpk[j], length[j],
                               v_end[j])
        s_out[i] = s
        v_out[i] = v
        at_out[i] = at
        if kind[j] == LINE:
            for r in range(6):
                pos[r, i], vel[r, i], acc[r, i] = _line_row(p0[j, r], u[j, r], s, v, at)
        elif kind[j] == BLEND:
            R = radius[j]
            sn, c = sincos(s / R)
            for r in range(6):
                pos[r, i], vel[r, i], acc[r, i] = _arc_row(p0[j, r], e1[j, r], e2[j, r], R, c, sn,
                                                           v, at)


#: columns of the per-axis constants :func:`build_segments` reads (one row per machine axis)
(C_ROW, C_J, C_GRAVITY, C_B, C_STATIC, C_KT, C_R, C_L, C_EMF, C_MM_PER_RAD, C_RAD_PER_MM, C_PMSM,
 C_PL, C_HOLD_I, C_HOLD_V) = range(15)
N_COEF = 15


def axis_constants(rows) -> np.ndarray:
    """The constants :func:`build_segments` reads, one row per machine axis (``rows``: (axis, its
    row of the kernel's inputs)): the inverse dynamics of :mod:`planner.inverse_dynamics`."""
    coef = np.zeros((len(rows), N_COEF))
    for q, (axis, k) in enumerate(rows):
        m = axis.motor
        pmsm = m.kind == "pmsm"
        kt = torque_constant_n_m_a(axis)
        hold = axis.gravity_torque_n_m / kt
        c = coef[q]
        c[C_ROW] = k
        c[C_J], c[C_GRAVITY] = axis.J_total_kg_m2, axis.gravity_torque_n_m
        c[C_B], c[C_STATIC], c[C_KT] = m.B_n_m_s_rad, axis.static_torque_n_m, kt
        c[C_R], c[C_L] = m.R_ohm, m.L_h
        c[C_EMF] = m.pole_pairs * m.lambda_v_s_rad if pmsm else m.lambda_v_s_rad
        c[C_MM_PER_RAD], c[C_RAD_PER_MM] = axis.mm_per_rev / (2.0 * math.pi), axis.rad_per_mm
        c[C_PMSM], c[C_PL] = float(pmsm), m.pole_pairs * m.L_h if pmsm else 0.0
        c[C_HOLD_I], c[C_HOLD_V] = hold, m.R_ohm * hold
    return coef


@njit_cached(inline="always")
def _voltage(L, R, emf, pl, pmsm, di, i, w):  # pragma: no cover - compiled
    """(q-axis or armature voltage V, d-axis voltage V) of :mod:`planner.inverse_dynamics` at
    current ``i`` A, its rate ``di`` A/s, shaft speed ``w`` rad/s (``pl``: pole pairs × L of a
    PMSM; a DC motor, not ``pmsm``, has none)."""
    vv = L * di
    vv += R * i
    vv += emf * w
    return vv, -pl * w * i if pmsm else 0.0


@njit_cached()
def _still_axis(first, coef, q, out, c0, n):  # pragma: no cover - compiled
    """Columns ``c0 .. c0 + n − 1`` of ``out`` (:func:`build_segments`'s rows) for axis ``q``
    standing at ``first`` mm with its holding current."""
    th = first * coef[q, C_RAD_PER_MM]
    for c in range(c0, c0 + n):
        out[0, q, c] = th
        out[1, q, c] = 0.0
        out[2, q, c] = 0.0
        out[3, q, c] = coef[q, C_HOLD_I]
        out[4, q, c] = coef[q, C_HOLD_V]
        out[5, q, c] = first
        out[6, q, c] = 0.0
        out[7, q, c] = 0.0


@njit_cached()
def _moving_axis(pos, vel, acc, r, a, m, k_lo, k_hi, first, v_first, a_first, coef, q, Ts, out,
                 c0):  # pragma: no cover - compiled
    """Samples ``k_lo..k_hi`` of a segment of ``m`` samples for moving axis ``q`` (pose row
    ``r``) into columns ``c0 ..`` of ``out``: the inverse dynamics of
    :mod:`planner.inverse_dynamics`. The segment's sample ``k`` is column ``a + k`` of ``pos``,
    ``vel``, ``acc`` (its first sample ``first``, ``v_first``, ``a_first``), read one sample beyond
    the range each side where the segment has it: di/dt is a central difference (one-sided at the
    segment's ends), so a window's values are the whole segment's."""
    theta, omega, alpha, cur, volt = out[0], out[1], out[2], out[3], out[4]
    pos_mm, speed, volt_d = out[5], out[6], out[7]
    inv2 = 0.5 / Ts
    k_rad = coef[q, C_RAD_PER_MM]
    J, g, B, st, kt = coef[q, C_J], coef[q, C_GRAVITY], coef[q, C_B], coef[q, C_STATIC], \
        coef[q, C_KT]
    L, R, emf = coef[q, C_L], coef[q, C_R], coef[q, C_EMF]
    pl = coef[q, C_PL]
    pmsm = coef[q, C_PMSM] != 0.0
    mm_per_rad = coef[q, C_MM_PER_RAD]
    k_first = max(k_lo - 1, 0)
    # one pass: sample k's current, then sample k − 1's voltage (its di/dt needs k's); the two
    # currents and the speed before it carried in locals
    i_1 = i_2 = w_1 = 0.0
    for k in range(k_first, min(k_hi + 1, m - 1) + 1):
        if k == 0:
            p, v, ac = first, v_first, a_first
        else:
            p, v, ac = pos[r, a + k], vel[r, a + k], acc[r, a + k]
        w = v * k_rad
        al = ac * k_rad
        torque = J * al
        torque += g
        torque += B * w
        d = 1.0 if w > 0.0 else (-1.0 if w < 0.0 else 0.0)
        if d == 0.0:
            d = 1.0 if al > 0.0 else (-1.0 if al < 0.0 else 0.0)
        torque += st * d
        i = torque / kt
        if k <= k_hi and k >= k_lo:
            c = c0 + k - k_lo
            if k == m - 1:
                pm = p
            else:
                pm = first + (p - first)
            theta[q, c] = pm * k_rad
            omega[q, c] = w
            alpha[q, c] = al
            pos_mm[q, c] = pm
            cur[q, c] = i
            speed[q, c] = w * mm_per_rad
        if k > k_first and k - 1 >= k_lo:
            if k == 1:
                di = (i - i_1) / Ts
            else:
                di = (i - i_2) * inv2
            c = c0 + k - 1 - k_lo
            volt[q, c], volt_d[q, c] = _voltage(L, R, emf, pl, pmsm, di, i_1, w_1)
        i_2, i_1, w_1 = i_1, i, w
    if k_hi == m - 1:
        c = c0 + m - 1 - k_lo
        volt[q, c], volt_d[q, c] = _voltage(L, R, emf, pl, pmsm, (i_1 - i_2) / Ts, i_1, w_1)


@njit_cached()
def build_segments(pva, lo, hi, edge, patch_first, coef, Ts, eps, absent, out, moves_absent
                   ):  # pragma: no cover - compiled
    """The conventional reference of consecutive segments from one evaluated stretch of the path.

    ``pva`` (3 × 6 × N: pose mm, velocity mm/s, acceleration mm/s² of every pose row at the
    samples of the stretch); segment ``j`` runs on samples ``lo[j]..hi[j]`` of it and gets its own
    ``hi − lo + 1`` output samples at columns ``off_j = Σ_{i<j} (hi_i − lo_i + 1)`` of the outputs
    ``out`` (8 × axes × total: θ rad, ω rad/s, α rad/s², current A, voltage V, position mm, speed
    mm/s, d-axis voltage V), so every segment's arrays are one contiguous run. The first segment's
    first sample is ``edge`` (3 × 6: pos, vel, acc of the previous segment's last sample) when ``patch_first``.

    Per machine axis (``coef`` rows, :data:`N_COEF` columns): still (range of position and largest
    speed within ``eps``) it holds its first position with the holding current; moving, the
    inverse dynamics of :mod:`planner.inverse_dynamics` on the segment's own samples (di/dt
    one-sided at both ends of the segment), the position offset from the first sample and the
    last sample on the segment's own end (:func:`_moving_axis`). ``moves_absent[j]``: a pose row
    in ``absent`` (an axis the machine has not) moves in segment ``j``."""
    pos, vel, acc = pva[0], pva[1], pva[2]
    n_axes = coef.shape[0]
    off = _unliteral(0)         # (a literal 0 would compile the axis helpers once more for it)
    for j in range(lo.size):
        a, b = lo[j], hi[j]
        m = b - a + 1
        for r in absent:
            p_first = edge[0, r] if (j == 0 and patch_first) else pos[r, a]
            moves_absent[j] = moves_absent[j] or abs(pos[r, b] - p_first) > eps
        for q in range(n_axes):
            r = int(coef[q, C_ROW])
            first = edge[0, r] if (j == 0 and patch_first) else pos[r, a]
            v_first = edge[1, r] if (j == 0 and patch_first) else vel[r, a]
            pmin = first
            pmax = first
            vmax = abs(v_first)
            for k in range(a + 1, b + 1):
                p = pos[r, k]
                pmin = min(pmin, p)
                pmax = max(pmax, p)
                vmax = max(vmax, abs(vel[r, k]))
            if (pmax - pmin) <= eps and vmax <= eps:
                _still_axis(first, coef, q, out, off, m)
                continue
            a_first = edge[2, r] if (j == 0 and patch_first) else acc[r, a]
            _moving_axis(pos, vel, acc, r, a, m, _unliteral(0), m - 1, first, v_first, a_first,
                         coef, q, Ts, out, off)
        off += m


@njit_cached()
def build_window(pva, a, m, k_lo, k_hi, first, still, coef, Ts, out):  # pragma: no cover - compiled
    """Samples ``k_lo..k_hi`` of one segment of ``m`` samples, as :func:`build_segments` makes
    them, into ``out`` (8 × axes × (k_hi − k_lo + 1)): the segment's sample ``k`` is column
    ``a + k`` of ``pva`` (present from ``k_lo − 1`` to ``k_hi + 1`` where the segment has them),
    its first sample ``first`` (3 × 6), ``still[q]`` whether axis ``q`` stands over the whole
    segment (:func:`build_segments`'s test, made on all of its samples)."""
    pos, vel, acc = pva[0], pva[1], pva[2]
    for q in range(coef.shape[0]):
        r = int(coef[q, C_ROW])
        if still[q]:
            _still_axis(first[0, r], coef, q, out, _unliteral(0), k_hi - k_lo + 1)
        else:
            _moving_axis(pos, vel, acc, r, a, m, k_lo, k_hi, first[0, r], first[1, r],
                         first[2, r], coef, q, Ts, out, _unliteral(0))


# --- the lookahead planner over a run of straight moves ------------------------------------------
#
# :func:`plan_lines` is :class:`planner.controller._Lookahead` fed one G1 or one motionless block
# (a feed-rate word, a comment-like event) at a time, written out for the one case that dominates
# real programs: lines in G64 without Q. Each step is the Python method's arithmetic in its order
# (numpy's dot of short vectors as its in-order fused multiply-adds), so the plan is the same bit
# for bit; tests/test_controller_batch.py compares the two.

fma = fma_intrinsic()

#: float columns of a piece (``pf``); ``F_BV``, ``F_OVER``: a parabolic blend's blend speed and
#: (planned) overlap with the next piece
(F_LEN, F_VMAX, F_ACC, F_VEND, F_VSTART, F_JV, F_T0, F_TA, F_TC, F_TD, F_VPK, F_RAD, F_OWN_S,
 F_END, F_KINK, F_AMAX, F_LEAD, F_BV, F_OVER) = range(19)
N_PF = 19
#: integer columns of a piece (``pi``): kind, stop after, joined tangentially, halved, planned,
#: owner segment number (a line's; a blend's first), a blend's second owner, finalized, blends
#: parabolically into the next piece
I_KIND, I_STOP, I_TAN, I_HALF, I_PLANNED, I_SEG, I_SEG2, I_FIN, I_PARA = range(9)
N_PI = 9
#: vectors of a piece (``pv[j, V_*]``)
V_P0, V_U, V_E1, V_E2 = range(4)
#: integer columns of a queued segment (``qi``), its float (``qf``): s_end on its last piece
Q_MOVING, Q_CLOSED, Q_OWNER, Q_EMITTED, Q_K0, Q_K1, Q_REST0, Q_REST1 = range(8)
N_QI = 8
#: the batch's segment types (a rapid's kind is 1, as the move before a batch may be)
S_FEED, S_RAPID, S_STILL = 0, 1, 2
#: ``sf`` (float state): planned end time, speed there, sample time, G64 P of the batch, last
#: move's nominal length and its mode's P; ``si`` (int state): last emitted sample, lookahead
#: depth, the last move (0 none, 1 the window's tail, 2 elsewhere), its kind, its mode's G61,
#: queue entry of the segment owning the tail's end, the queue's head, prims, planned prims,
#: queued segments, the open segment's entry
SF_T, SF_V, SF_TS, SF_P, SF_LAST_NOMINAL, SF_LAST_P = range(6)
(SI_K, SI_DEPTH, SI_LAST, SI_LAST_KIND, SI_LAST_EXACT, SI_TAIL_OWNER, SI_HEAD, SI_NPRIMS,
 SI_NPLANNED, SI_NQ, SI_OPEN) = range(11)
#: ``lim``: axis speed (6), acceleration (6), present (6), path speed and acceleration caps,
#: cos of the sharp-corner angle
L_SPEED, L_ACCEL, L_HAS, L_CVMAX, L_CAMAX, L_SHARP_COS = 0, 6, 12, 18, 19, 20
N_LIM = 21

_EPS = 1e-9
_REST = 1e-4
_TANGENTIAL = 0.5
_MIN_ARC = 1e-3
_SERVO = 1e-3
_KINK_RATIO = 0.1
_MIN_SEGMENT_CYCLES = 1.02
_GAP_CYCLES = 4
_GREEDINESS = 0.5
_TOL_RATIO = 0.25


@njit_cached()
def _dot6(a, b):  # pragma: no cover - compiled
    s = 0.0
    for r in range(6):
        s = fma(a[r], b[r], s)
    return s


@njit_cached()
def _inscribed(u1, u2, lim, speed):  # pragma: no cover - compiled
    """``planner.controller._inscribed``."""
    x1, y1, z1 = u1[0], u1[1], u1[2]
    x2, y2, z2 = u2[0], u2[1], u2[2]
    b0 = y1 * z2 - z1 * y2
    b1 = z1 * x2 - x1 * z2
    b2 = x1 * y2 - y1 * x2
    nb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    off = L_SPEED if speed else L_ACCEL
    a = math.inf
    if nb <= 1e-12:
        a = lim[off]
        for k in range(1, 3):
            if lim[off + k] < a:
                a = lim[off + k]
    else:
        bb = (b0 / nb, b1 / nb, b2 / nb)
        for k in range(3):
            scale = math.sqrt(max(1.0 - bb[k] * bb[k], 0.0))
            if scale > 1e-12:
                a = min(a, lim[off + k] / scale)
    c = lim[L_CVMAX] if speed else lim[L_CAMAX]
    return min(a, c)


@njit_cached()
def _speed_of(pf, j, tau):  # pragma: no cover - compiled
    """``planner.controller._speed``."""
    if tau < pf[j, F_TA]:
        return pf[j, F_VSTART] + pf[j, F_ACC] * tau
    if tau < pf[j, F_TA] + pf[j, F_TC]:
        return pf[j, F_VPK]
    return max(pf[j, F_VPK] - pf[j, F_ACC] * (tau - pf[j, F_TA] - pf[j, F_TC]), pf[j, F_VEND])


@njit_cached()
def _time_at(pf, j, s):  # pragma: no cover - compiled
    """``planner.controller._time_at``."""
    a, v0, vpk = pf[j, F_ACC], pf[j, F_VSTART], pf[j, F_VPK]
    ta, tc = pf[j, F_TA], pf[j, F_TC]
    if s <= 0.0:
        return pf[j, F_T0]
    s_a = v0 * ta + 0.5 * a * ta * ta
    if s <= s_a:
        return pf[j, F_T0] + (math.sqrt(max(v0 * v0 + 2 * a * s, 0.0)) - v0) / a
    s_c = s_a + vpk * tc
    if s <= s_c:
        return pf[j, F_T0] + ta + (s - s_a) / vpk
    rest = s - s_c
    disc = max(vpk * vpk - 2 * a * rest, 0.0)
    return pf[j, F_T0] + ta + tc + min((vpk - math.sqrt(disc)) / a, pf[j, F_TD])


@njit_cached()
def _speed_at(pf, pi, n_planned, t):  # pragma: no cover - compiled
    """``_Lookahead._speed_at``: the first planned piece ending at or after ``t`` (and the next,
    in a parabolic blend's overlap)."""
    lo, hi = 0, n_planned
    x = t - 1e-12
    while lo < hi:
        mid = (lo + hi) // 2
        if pf[mid, F_END] < x:
            lo = mid + 1
        else:
            hi = mid
    v = 0.0
    if lo < n_planned and pf[lo, F_T0] <= t + 1e-12:
        v = _speed_of(pf, lo, t - pf[lo, F_T0])
        if pi[lo, I_PARA] != 0 and lo + 1 < n_planned and pf[lo + 1, F_T0] <= t:
            v += _speed_of(pf, lo + 1, t - pf[lo + 1, F_T0])
    return v


@njit_cached()
def _clamp_by_length(pf, j, cycles):  # pragma: no cover - compiled
    """``planner.controller._clamp_by_length`` of a line or blend arc."""
    cap = (pf[j, F_LEN] + pf[j, F_LEAD]) / (cycles * _SERVO)
    if cap >= pf[j, F_VMAX] or pf[j, F_LEN] <= _EPS:
        return
    pf[j, F_VMAX] = cap


@njit_cached()
def _kink(pf, j, reduce):  # pragma: no cover - compiled
    """``planner.controller._kink`` of piece ``j``."""
    if reduce > pf[j, F_KINK]:
        pf[j, F_ACC] *= (1.0 - reduce) / (1.0 - pf[j, F_KINK])
        pf[j, F_KINK] = reduce


@njit_cached()
def min_duration(length, a, v_max):  # pragma: no cover - compiled
    """The least time (s) a piece of ``length`` mm takes from rest at ``a`` mm/s² up to
    ``v_max`` mm/s (0 for one that cannot move)."""
    if length <= 0.0 or a <= 0.0 or v_max <= 0.0:
        return 0.0
    if length >= v_max * v_max / (2.0 * a):
        return length / v_max + v_max / (2.0 * a)
    return math.sqrt(2.0 * length / a)


@njit_cached()
def _plan(pf, pi, sf, si, limit):  # pragma: no cover - compiled
    """``_Lookahead._plan(final=False)`` on the window ``n_planned..n_prims``."""
    first, end = si[SI_NPLANNED], si[SI_NPRIMS]
    n = end - first
    depth = si[SI_DEPTH]
    if n == 0 or n < 2 * depth + 1:
        return
    keep = depth + 1
    for j in range(first, end - 1):
        if pi[j, I_FIN] == 0:
            pi[j, I_FIN] = 1
            _clamp_by_length(pf, j, _MIN_SEGMENT_CYCLES if pi[j, I_TAN] != 0 else 1.0)
    v_next = 0.0
    for k in range(n - 1, -1, -1):
        j = first + k
        if pi[j, I_STOP] != 0 or k == n - 1:
            cap = 0.0
        else:
            cap = min(pf[j, F_JV], pf[j, F_VMAX], pf[j + 1, F_VMAX])
        v_end = min(cap, v_next)
        limit[k] = v_end
        v_next = math.sqrt(v_end * v_end + 2.0 * pf[j, F_ACC] * pf[j, F_LEN])
    v = sf[SF_V]
    for k in range(n - keep):
        j = first + k
        pf[j, F_VSTART] = v
        v_end = min(limit[k], math.sqrt(v * v + 2.0 * pf[j, F_ACC] * pf[j, F_LEN]))
        pf[j, F_VEND] = v_end
        # _profile
        a, L, v0, v1 = pf[j, F_ACC], pf[j, F_LEN], v, v_end
        pf[j, F_T0] = sf[SF_T]
        if L <= 0.0:
            pf[j, F_TA] = pf[j, F_TC] = pf[j, F_TD] = 0.0
            pf[j, F_VPK] = v0
        else:
            vpk = min(max(pf[j, F_VMAX], v0, v1),
                      math.sqrt(max((2 * a * L + v0 * v0 + v1 * v1) / 2, 0.0)))
            vpk = max(vpk, v0, v1)
            ta = (vpk - v0) / a
            td = (vpk - v1) / a
            s_acc = (vpk * vpk - v0 * v0) / (2 * a)
            s_dec = (vpk * vpk - v1 * v1) / (2 * a)
            cruise = L - s_acc - s_dec
            tc = cruise / vpk if vpk > 0 and cruise > 0 else 0.0
            pf[j, F_TA], pf[j, F_TC], pf[j, F_TD], pf[j, F_VPK] = ta, tc, td, vpk
            sf[SF_T] += ta + tc + td
        pi[j, I_PLANNED] = 1
        pf[j, F_END] = pf[j, F_T0] + (pf[j, F_TA] + pf[j, F_TC] + pf[j, F_TD])
        if pi[j, I_PARA] != 0:                 # _Lookahead._plan: the overlap
            end = sf[SF_T]
            start = end - (min(pf[j, F_BV] / pf[j, F_ACC], pf[j, F_TD]) if pf[j, F_ACC] > 0.0
                           else 0.0)
            start = max(math.floor(start / _SERVO + 1e-9) * _SERVO, pf[j, F_T0])
            sf[SF_T] = max(start, end - min_duration(pf[j + 1, F_LEN], pf[j + 1, F_ACC],
                                                     pf[j + 1, F_VMAX]))
            pf[j, F_OVER] = end - sf[SF_T]
        if pi[j, I_STOP] != 0:
            sf[SF_T] = math.ceil(sf[SF_T] / _SERVO - 1e-9) * _SERVO
        v = v_end
    sf[SF_V] = v
    si[SI_NPLANNED] = first + n - keep


@njit_cached()
def _emit(pf, pi, qi, qf, sf, si):  # pragma: no cover - compiled
    """``_Lookahead._emit``'s decisions: which queued segments are final, their samples."""
    Ts = sf[SF_TS]
    while si[SI_HEAD] < si[SI_NQ]:
        e = si[SI_HEAD]
        k = si[SI_K]
        if qi[e, Q_MOVING] != 0:
            if qi[e, Q_CLOSED] == 0:
                return
            p = qi[e, Q_OWNER]
            if p < 0:
                t_end = k * Ts
            elif pi[p, I_PLANNED] == 0:
                return
            else:
                t_end = _time_at(pf, p, qf[e])
            n_planned = si[SI_NPLANNED]
            rest0 = _speed_at(pf, pi, n_planned, k * Ts) <= _REST
            rest1 = _speed_at(pf, pi, n_planned, t_end) <= _REST
            if rest1:
                k1 = int(math.ceil(t_end / Ts - 1e-9))
            else:
                k1 = int(np.rint(t_end / Ts))
            k1 = max(k1, k)
            if si[SI_NPRIMS] > n_planned and n_planned > 0:
                # _Lookahead._horizon
                if pi[n_planned - 1, I_PARA] != 0:
                    if k1 * Ts > sf[SF_T] - 1e-12:
                        return
                elif k1 * Ts > pf[n_planned - 1, F_END] + 1e-12:
                    return
            qi[e, Q_K0], qi[e, Q_K1] = k, k1
            qi[e, Q_REST0], qi[e, Q_REST1] = rest0, rest1
            si[SI_K] = k1
        else:
            sf[SF_T] = max(sf[SF_T], k * Ts)
            qi[e, Q_K0] = qi[e, Q_K1] = k
        qi[e, Q_EMITTED] = 1
        si[SI_HEAD] = e + 1


@njit_cached()
def plan_lines(pf, pi, pv, qi, qf, sf, si, lim, seg_type, seg_start, seg_end, seg_feed, seg_n
               ):  # pragma: no cover - compiled
    """Feed the batch (``seg_type``, ``seg_start``/``seg_end`` 6-vectors, ``seg_feed`` mm/s, their
    segment numbers ``seg_n``) to the planner whose state is ``pf``/``pi``/``pv`` (pieces: the
    planned ones still needed, then the window), ``qi``/``qf`` (queued segments, the batch's
    appended at ``si[SI_NQ]``), ``sf``/``si``. Returns how many segments of the batch it took: all,
    or up to one that moves an axis the machine has not (left to the Python path to report)."""
    N = seg_type.size
    limit = np.empty(pf.shape[0])
    scratch = np.empty((2, 6))
    p0 = np.empty(6)
    u = np.empty(6)
    p_mm = sf[SF_P]
    sharp = lim[L_SHARP_COS]
    for i in range(N):
        typ = seg_type[i]
        e = si[SI_NQ]
        if typ == S_STILL:
            qi[e, Q_MOVING] = 0
            qi[e, Q_EMITTED] = 0
            si[SI_NQ] = e + 1
            _emit(pf, pi, qi, qf, sf, si)
            continue
        # _line_prim's limits first: a move of a missing axis goes back to Python
        for r in range(6):
            p0[r] = seg_start[i, r]
            u[r] = seg_end[i, r] - p0[r]
        length = math.sqrt(_dot6(u, u))
        v_lim = 0.0
        a_lim = 0.0
        if length > _EPS:
            for r in range(6):
                u[r] = u[r] / length
            v_lim = min(seg_feed[i], lim[L_CVMAX])
            a_lim = lim[L_CAMAX]
            for r in range(6):
                ur = u[r]
                if abs(ur) <= 1e-12:
                    continue
                if lim[L_HAS + r] == 0.0:
                    return i
                v_lim = min(v_lim, lim[L_SPEED + r] / abs(ur))
                a_lim = min(a_lim, lim[L_ACCEL + r] / abs(ur))
            if not math.isfinite(a_lim):
                a_lim = 1e9
        # feed(): close the open segment, queue this one
        if si[SI_OPEN] >= 0:
            qi[si[SI_OPEN], Q_CLOSED] = 1
        qi[e, Q_MOVING] = 1
        qi[e, Q_CLOSED] = 0
        qi[e, Q_EMITTED] = 0
        qi[e, Q_OWNER] = -1
        si[SI_OPEN] = e
        si[SI_NQ] = e + 1
        if length <= _EPS:                 # nothing moves: owned by no piece
            _emit(pf, pi, qi, qf, sf, si)
            continue
        _join(pf, pi, pv, qi, qf, sf, si, lim, limit, p0, u, length, v_lim, a_lim, typ, p_mm,
              sharp, e, seg_n[i], scratch)
        _emit(pf, pi, qi, qf, sf, si)
    return N


@njit_cached()
def _new_piece(pf, pi, pv, si, kind):  # pragma: no cover - compiled
    j = si[SI_NPRIMS]
    si[SI_NPRIMS] = j + 1
    for c in range(N_PF):
        pf[j, c] = 0.0
    for c in range(N_PI):
        pi[j, c] = 0
    pv[j, :, :] = 0.0
    pi[j, I_KIND] = kind
    pi[j, I_SEG2] = -1
    return j


@njit_cached()
def _join(pf, pi, pv, qi, qf, sf, si, lim, limit, p0, u, length, v_lim, a_lim, kind, p_mm, sharp,
          e, n, scratch):  # pragma: no cover - compiled
    """``_Lookahead._join`` of the line ``p0 + s·u`` (queue entry ``e``, segment number ``n``) in
    G64, after a move not in G61."""
    # the new line is the next piece (its blend arc, if one wins, is put before it)
    j = _new_piece(pf, pi, pv, si, 0)
    pf[j, F_LEN] = length
    pf[j, F_VMAX] = v_lim
    pf[j, F_ACC] = a_lim
    pf[j, F_AMAX] = a_lim
    pf[j, F_OWN_S] = length
    pi[j, I_SEG] = n
    for r in range(6):
        pv[j, V_P0, r] = p0[r]
        pv[j, V_U, r] = u[r]
    qi[e, Q_OWNER] = j
    qf[e] = length
    _clamp_by_length(pf, j, 1.0)
    last = si[SI_LAST]
    prev_kind = si[SI_LAST_KIND]
    prev_p, prev_nominal = sf[SF_LAST_P], sf[SF_LAST_NOMINAL]
    window = j > si[SI_NPLANNED]
    prev = j - 1
    tail_owner = si[SI_TAIL_OWNER]
    si[SI_LAST], si[SI_LAST_KIND], si[SI_LAST_EXACT] = 1, kind, 0
    sf[SF_LAST_P], sf[SF_LAST_NOMINAL] = p_mm, length
    si[SI_TAIL_OWNER] = e
    if last == 0 or not window:
        _plan(pf, pi, sf, si, limit)
        return
    if last == 2:
        return
    u1 = pv[prev, V_U]
    dot = min(max(_dot6(u1, u), -1.0), 1.0)
    if prev_kind != kind or dot < -sharp:     # between a rapid and a feed, a reversal: a stop
        pi[prev, I_STOP] = 1
        _plan(pf, pi, sf, si, limit)
        return
    prev_vmax, cur_vmax = pf[prev, F_VMAX], pf[j, F_VMAX]
    rotary = abs(u1[3]) > 1e-12 or abs(u1[4]) > 1e-12 or abs(u1[5]) > 1e-12 or \
        abs(u[3]) > 1e-12 or abs(u[4]) > 1e-12 or abs(u[5]) > 1e-12
    if rotary:
        scale = math.inf
    else:                                  # _kink_scale
        a_inst = min(prev_vmax, cur_vmax) / _SERVO + pf[j, F_AMAX]
        scale = 0.0
        for k in range(3):
            d = u[k] - u1[k]
            acc_k = lim[L_ACCEL + k]
            if d != 0.0 and lim[L_HAS + k] != 0.0 and acc_k > 0:
                scale = max(scale, abs(a_inst * d) / acc_k)
    if scale < _KINK_RATIO:                # tangent enough: passed at speed
        _kink(pf, prev, scale)
        _kink(pf, j, scale)
        pf[prev, F_JV] = min(prev_vmax, cur_vmax)
        pi[j, I_TAN] = 1
        _plan(pf, pi, sf, si, limit)
        return
    # tpChooseBestBlend: parabolic (bounded by half the faster speed), a slow pass, a blend arc
    tol = min(prev_p, p_mm) if prev_p > 0 and p_mm > 0 else 0.0
    kink_vel = min(prev_vmax, cur_vmax) * _KINK_RATIO / scale
    par_bound = 0.5 * max(prev_vmax, cur_vmax)
    perf0, perf1, perf2 = par_bound, kink_vel, 0.0
    d_trim = -1.0
    b = j + 1                              # the candidate blend arc, in the next free row
    if not rotary:
        a_plane = _inscribed(u1, u, lim, False)
        v_goal_b = min(max(prev_vmax, cur_vmax), _inscribed(u1, u, lim, True))
        d_trim = _line_line_blend(pf, pi, pv, prev, j, b, p_mm, prev_p, prev_nominal, a_plane,
                                  v_goal_b, scratch)
    lead = 0.0
    if d_trim >= 0.0:
        if pi[prev, I_HALF] == 0 \
                and pf[prev, F_LEN] - d_trim < _GAP_CYCLES * _SERVO * pf[b, F_VMAX]:
            lead = max(pf[prev, F_LEN] - d_trim, 0.0)     # blendCheckConsume
        perf2 = min(pf[b, F_VMAX], (pf[b, F_LEN] + lead) / _SERVO)
    if max(perf1, perf2) <= par_bound:
        perf0 = _parabolic_estimate(pf, prev, j, u1, u, tol)
    else:
        perf0 = 0.0
    best = 0
    if perf1 > perf0:
        best = 1
    if perf2 > max(perf0, perf1):
        best = 2
    if d_trim >= 0.0 and best == 2:
        # the blend arc: trims prev's end and the new line's start, goes between them
        for c in range(N_PF):
            pf[j + 2, c] = pf[j, c]
        for c in range(N_PI):
            pi[j + 2, c] = pi[j, c]
        pv[j + 2, :, :] = pv[j, :, :]
        for c in range(N_PF):
            pf[j, c] = pf[b, c]
            pf[b, c] = pf[j + 2, c]
        for c in range(N_PI):
            pi[j, c] = pi[b, c]
            pi[b, c] = pi[j + 2, c]
        pv[j, :, :] = pv[b, :, :]
        pv[b, :, :] = pv[j + 2, :, :]
        blend, cur = j, b
        si[SI_NPRIMS] = cur + 1
        qi[e, Q_OWNER] = cur
        new_len = pf[prev, F_LEN] - d_trim
        pf[prev, F_LEN] = new_len
        pf[prev, F_OWN_S] = min(pf[prev, F_OWN_S], new_len)
        for q in range(si[SI_HEAD], si[SI_NQ]):
            if qi[q, Q_OWNER] == prev:
                qf[q] = min(qf[q], new_len)
        for r in range(6):
            pv[cur, V_P0, r] = scratch[0, r]
        pf[cur, F_LEN] -= d_trim
        pf[cur, F_OWN_S] = max(pf[cur, F_OWN_S] - d_trim, 0.0)
        qf[e] = pf[cur, F_OWN_S]
        pi[blend, I_SEG] = pi[prev, I_SEG]
        pi[blend, I_SEG2] = n
        if tail_owner >= 0:
            qi[tail_owner, Q_OWNER] = blend
            qf[tail_owner] = 0.5 * pf[blend, F_LEN]
        pf[prev, F_JV] = math.inf
        pf[blend, F_JV] = math.inf
        pf[blend, F_LEAD] = lead
        pi[blend, I_TAN] = 1
        pi[cur, I_TAN] = 1
        if lead > 0.0:
            pi[prev, I_FIN] = 1
        if pf[cur, F_LEN] <= _EPS:
            pf[cur, F_LEN] = 0.0
    elif best == 1:                        # a slow pass
        _kink(pf, prev, _KINK_RATIO)
        _kink(pf, j, _KINK_RATIO)
        pf[prev, F_JV] = kink_vel
        pi[j, I_TAN] = 1
    else:                                  # parabolic: both at half acceleration
        if pi[prev, I_HALF] == 0:
            pi[prev, I_HALF] = 1
            pf[prev, F_ACC] *= 0.5
        pi[j, I_HALF] = 1
        pf[j, F_ACC] *= 0.5
        a1, a2 = pf[prev, F_ACC], pf[j, F_ACC]
        vb1, vb2 = _parabolic_speeds(a1, a2, pf[prev, F_LEN], pf[j, F_LEN], prev_vmax, cur_vmax,
                                     dot, tol)
        pf[prev, F_JV] = 0.0
        if vb1 > 0.0 and vb2 > 0.0:
            pi[prev, I_PARA] = 1
            pf[prev, F_BV] = min(vb1, _overlap_speed_cap(lim, u1, u, a1, a2, pf[j, F_VMAX]))
    _plan(pf, pi, sf, si, limit)


@njit_cached()
def _parabolic_estimate(pf, prev, cur, u1, u2, tol):  # pragma: no cover - compiled
    """``planner.controller._parabolic_estimate`` of two lines (directions ``u1``, ``u2``)."""
    a1 = 0.45 * pf[prev, F_AMAX] * 1.0
    L1 = pf[prev, F_LEN]
    v1 = min(math.sqrt(a1 * max(L1, 0.0) / 2.0), pf[prev, F_VMAX])
    a2 = 0.45 * pf[cur, F_AMAX] * 1.0
    L2 = pf[cur, F_LEN]
    v2 = min(math.sqrt(a2 * max(L2, 0.0) / 2.0), pf[cur, F_VMAX])
    if min(a1, a2, v1, v2) <= 0.0:
        return 0.0
    t_blend = min(min(L1 / v1, L2 / v2), max(v1 / a1, v2 / a2))
    vb1, vb2 = min(v1, t_blend * a1), min(v2, t_blend * a2)
    dot = 0.0
    for r in range(3):
        dot = fma(u1[r], u2[r], dot)
    theta = math.acos(-min(max(dot, -1.0), 1.0)) / 2.0
    if tol > 0 and math.cos(theta) > math.cos(math.pi / 2.0 - _MIN_ARC):
        v_tol = 2.0 * math.sqrt(a1 * tol / math.cos(theta))
        vb1, vb2 = min(vb1, v_tol), min(vb2, v_tol)
    return 0.5 * math.sin(theta) * (vb1 + vb2) / 2.0


@njit_cached()
def _parabolic_speeds(a1, a2, L1, L2, vmax1, vmax2, dot, tol):  # pragma: no cover - compiled
    """``planner.controller._parabolic_speeds`` of two lines (``dot``: of their directions)."""
    v1 = min(math.sqrt(a1 * L1), vmax1)
    v2 = min(math.sqrt(a2 * L2), vmax2)
    t_reach = min(L1 / v1, L2 / v2)
    t_blend = min(t_reach, max(v1 / a1, v2 / a2))
    vb1, vb2 = min(v1, t_blend * a1), min(v2, t_blend * a2)
    if tol > 0:
        theta = math.acos(-dot) / 2.0
        if math.cos(theta) > math.cos(math.pi / 2.0 - _MIN_ARC):
            v_tol = 2.0 * math.sqrt(a1 * tol / math.cos(theta))
            vb1, vb2 = min(vb1, v_tol), min(vb2, v_tol)
    return vb1, vb2


@njit_cached()
def _overlap_speed_cap(lim, u1, u2, a1, a2, c):  # pragma: no cover - compiled
    """``planner.controller._overlap_speed_cap`` (the axes' speed limits in ``lim``)."""
    cap = math.inf
    if a2 <= 0.0:
        return cap
    for k in range(6):
        d1, d2 = u1[k], u2[k]
        if lim[L_HAS + k] != 0.0 and d1 * d2 > 0.0:
            rest = max((lim[L_SPEED + k] - c * abs(d2)) / abs(d1), 0.0)
            cap = min(cap, rest + a1 * c / a2)
    return cap


@njit_cached()
def _line_line_blend(pf, pi, pv, prev, cur, b, tol_cur, tol_prev, prev_nominal, a_plane, v_goal,
                     scratch):  # pragma: no cover - compiled
    """``planner.controller._line_line_blend`` without its trims: the blend arc between lines
    ``prev`` and ``cur`` written into row ``b`` (not yet a piece), the new start of ``cur`` into
    ``scratch[0]``; returns the trim of both (mm), or −1 if no arc fits."""
    u1 = pv[prev, V_U]
    u2 = pv[cur, V_U]
    dot = min(max(_dot6(u1, u2), -1.0), 1.0)
    theta = math.acos(-dot) / 2.0
    phi = math.pi - 2.0 * theta
    if theta < _MIN_ARC or phi < _MIN_ARC:
        return -1.0
    cur_len = pf[cur, F_LEN]
    cur_nominal = cur_len
    t1 = tol_prev if tol_prev > 0 else prev_nominal * _TOL_RATIO
    t2 = tol_cur if tol_cur > 0 else cur_nominal * _TOL_RATIO
    tolerance = min(t1, t2, prev_nominal * _TOL_RATIO, cur_nominal * _TOL_RATIO)
    a_n = math.sqrt(1.0 - _TANGENTIAL ** 2) * a_plane
    h_tol = tolerance / (1.0 - math.sin(theta))
    d_tol = math.cos(theta) * h_tol
    prev_len = pf[prev, F_LEN]
    L1 = min(prev_len, prev_nominal * _GREEDINESS)
    L2 = cur_len * _GREEDINESS
    d_geom = min(L1, L2, d_tol)
    R_geom = math.tan(theta) * d_geom
    v_plan = min(math.sqrt(a_n * R_geom), v_goal)
    a_par = 0.5 * a_plane
    v_tri = math.sqrt(2.0 * a_par * d_geom)
    t_blend = min(v_tri, v_plan) / a_par
    R_blend = min(t_blend * v_plan / phi, R_geom)
    R = max(v_plan * v_plan / a_n, R_blend)
    d = R / math.tan(theta)
    if R < 1e-9 or R * phi < 1e-6 or d > prev_len + 1e-12 or d > cur_len + 1e-12:
        return -1.0
    corner = scratch[1]
    normal = np.empty(6)
    for r in range(6):
        corner[r] = pv[prev, V_P0, r] + pv[prev, V_U, r] * prev_len
        normal[r] = u2[r] - u1[r]
    nn = math.sqrt(_dot6(normal, normal))
    for r in range(6):
        normal[r] /= nn
    sin_t = math.sin(theta)
    for c in range(N_PF):
        pf[b, c] = 0.0
    for c in range(N_PI):
        pi[b, c] = 0
    pi[b, I_KIND] = BLEND
    pi[b, I_SEG2] = -1
    pv[b, :, :] = 0.0
    e1 = pv[b, V_E1]
    for r in range(6):
        c = corner[r] + normal[r] * (R / sin_t)
        pv[b, V_P0, r] = c
        e1[r] = (corner[r] - u1[r] * d) - c
        pv[b, V_E2, r] = u1[r]
    ne = math.sqrt(_dot6(e1, e1))
    for r in range(6):
        e1[r] /= ne
        scratch[0, r] = corner[r] + u2[r] * d
    pf[b, F_LEN] = R * phi
    pf[b, F_VMAX] = v_plan if v_plan > 0 else 0.0
    pf[b, F_ACC] = _TANGENTIAL * a_plane
    pf[b, F_RAD] = R
    return d


@njit_cached()
def sample_grid(k_first, Ts, pf, pi, pv, rows, others, pva):  # pragma: no cover - compiled
    """:func:`sample_pieces` of lines and blend arcs (:func:`plan_lines`'s ``pf``/``pi``/``pv``
    rows of them) on the grid ``(k_first + i)·Ts`` (as ``numpy.arange(...) * Ts``; each sample on
    the last piece starting at or before it, found by one merge of the two increasing sequences)
    into ``pva`` (3 × 6 × n: pose, velocity, acceleration), the pose rows ``rows`` evaluated: the
    rows ``others`` hold their (constant) position at no speed (what the pieces give an axis none
    of them moves). A line that blends parabolically into the next piece (``F_OVER`` > 0) adds its
    own progress to that piece's samples until it ends (``planner.controller._evaluate``)."""
    pos, vel, acc = pva[0], pva[1], pva[2]
    n = pos.shape[1]
    P = pf.shape[0]
    n_rows, n_others = rows.size, others.size
    for k in range(n_others):
        vel[others[k], :] = 0.0
        acc[others[k], :] = 0.0
    # the piece's numbers in locals, read when the sample moves onto it (the stores into pva
    # would otherwise make the compiler read them again at every sample)
    p0, d1, d2, hold = np.empty(n_rows), np.empty(n_rows), np.empty(n_rows), np.empty(n_others)
    t0 = ta = tc = td = v0 = a = vpk = length = v_end = R = b_end = 0.0
    line = True
    blended = False
    b = q = -1
    j = 0
    for i in range(n):
        x = float(k_first + i) * Ts
        while j < P and pf[j, F_T0] <= x:
            j += 1
        qj = min(max(j - 1, 0), P - 1)
        if qj != q:
            q = qj
            t0, ta, tc, td = pf[q, F_T0], pf[q, F_TA], pf[q, F_TC], pf[q, F_TD]
            v0, a, vpk = pf[q, F_VSTART], pf[q, F_ACC], pf[q, F_VPK]
            length, v_end = pf[q, F_LEN], pf[q, F_VEND]
            line = pi[q, I_KIND] == LINE
            R = max(pf[q, F_RAD], 1e-300)
            for k in range(n_rows):
                r = rows[k]
                p0[k] = pv[q, V_P0, r]
                d1[k] = pv[q, V_U, r] if line else pv[q, V_E1, r]
                d2[k] = 0.0 if line else pv[q, V_E2, r]
            for k in range(n_others):
                hold[k] = pv[q, V_P0, others[k]]
            b = q - 1                 # the line blending parabolically into it, if any
            blended = b >= 0 and pf[b, F_OVER] > 0.0
            b_end = pf[b, F_T0] + (pf[b, F_TA] + pf[b, F_TC] + pf[b, F_TD]) if blended else 0.0
        s, v, at = _profile_at(x - t0, ta, tc, td, v0, a, vpk, length, v_end)
        for k in range(n_others):
            pos[others[k], i] = hold[k]
        if line:
            for k in range(n_rows):
                r = rows[k]
                pos[r, i], vel[r, i], acc[r, i] = _line_row(p0[k], d1[k], s, v, at)
        else:
            sn, c = sincos(s / R)
            for k in range(n_rows):
                r = rows[k]
                pos[r, i], vel[r, i], acc[r, i] = _arc_row(p0[k], d1[k], d2[k], R, c, sn, v, at)
        if blended and t0 <= x and x < b_end:
            # (only a line blends parabolically here: a blend arc is tangent to both sides)
            s, v, at = _profile_at(x - pf[b, F_T0], pf[b, F_TA], pf[b, F_TC], pf[b, F_TD],
                                   pf[b, F_VSTART], pf[b, F_ACC], pf[b, F_VPK], pf[b, F_LEN],
                                   pf[b, F_VEND])
            for r in rows:
                dp, dv, da = _line_row(pv[b, V_P0, r], pv[b, V_U, r], s, v, at)
                pos[r, i] += dp - (pv[b, V_P0, r] + pv[b, V_U, r] * pf[b, F_LEN])
                vel[r, i] += dv
                acc[r, i] += da
