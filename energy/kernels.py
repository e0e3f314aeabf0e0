"""The fast simulation kernels: the controller and plant of ``energy.reference_loop``, compiled.

Why a compiled per-sample kernel (numba ``njit``, cached on disk) rather than the alternatives:

* The loop is inherently sequential within an axis (each sample's controller output depends on the
  previous sample's state) and nonlinear (current limit, voltage saturation with anti-windup, static
  friction, the PMSM's ω·i products), so numpy cannot vectorise it along time. An LTI fast path
  (a closed-loop state-space filter, ``scipy.signal.lfilter``-style) would only hold while nothing
  saturates and there is no static torque — exactly not the G00 rapids that matter here (the G00
  trapezoid at V = V_max/λ runs into the voltage limit at the end of every acceleration) — and it
  would need a second, switching code path that must agree with the first.
* Vectorising across segments breaks the state carried from segment to segment.
* A compiled loop does every case with one piece of code, costs ~50 flops per DC sample (the
  energy integrals are constant quadratic forms, so only the sums of 10 monomials are kept per
  step) and runs at 10-25 million axis-samples per second on this machine
  (``bench/bench_simulate.py``); the compile (a few seconds) is cached on disk
  (``planner.compiled.njit_cached``: numba's ``cache=True`` where a folder is writable).
* Programs are mostly short segments (a few hundred samples), where Python's cost per call would
  dominate: the ``*_batch`` kernels run many consecutive segments of one axis in one call (the
  state carried through), with exactly the per-segment arithmetic (``energy.pipeline`` batches).

The kernels differ from the reference loop only in form (flattened quadratic forms, unrolled
matrix products), never in the arithmetic they mean; ``tests/test_simulate_kernel.py`` checks they
agree to 1e-9 relative. Array layouts are those of ``energy.reference_loop``.
"""

from __future__ import annotations

import math

import numpy as np
from planner.compiled import njit_cached


#: Relative margin beyond V_max before a control period counts as saturated (an OT reference that
#: rides the voltage limit exactly is not "saturated" because of rounding).
SAT_TOL = 1e-9

# The helpers are compiled functions of their own, not inlined by numba (``inline="always"``
# repeats their typing and lowering at every call site on a fresh install); LLVM inlines them all
# the same when it optimises the kernel, so the machine code runs as fast.


@njit_cached()
def _clip(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


@njit_cached()
def _load_torque(lam_i, w, B, J, T_static, T_gravity, dt):
    if T_static > 0.0:
        stop = lam_i - B * w - T_gravity + J * w / dt
        return T_gravity + _clip(stop, -T_static, T_static)
    return T_gravity


@njit_cached()
def dc_kernel_batch(ctrl, plant, Phi, Qflat, offsets, th_ref, w_ref, i_ref, v_ref, noise, state,
                    out_i, out_w, out_th, out_v, out_p, out_e, totals):
    """The DC drive over consecutive segments of one axis in one call (Python's cost per call is
    paid once per batch): segment ``j`` is samples ``offsets[j]:offsets[j+1]`` of the
    concatenated arrays (each segment its own n_j + 1 samples), its noise ``offsets[j]-j`` on,
    its totals row ``totals[j]``; the state runs on from segment to segment. One function, not a
    per-segment kernel and a loop calling it: numba compiles each function on a fresh install,
    and the call with its fourteen slices cost as much again as the kernel (0.7 s)."""
    Kpc, Kic, Kps, Kpp, Kdp = ctrl[0], ctrl[1], ctrl[2], ctrl[3], ctrl[4]
    I_max, V_max, dt, vff = ctrl[5], ctrl[6], ctrl[7], ctrl[8]
    lam, J, B, T_static, T_gravity, k_mm = (plant[0], plant[1], plant[2], plant[3], plant[4],
                                            plant[5])
    p00, p01, p02, p03, p04 = Phi[0, 0], Phi[0, 1], Phi[0, 2], Phi[0, 3], Phi[0, 4]
    p10, p11, p12, p13, p14 = Phi[1, 0], Phi[1, 1], Phi[1, 2], Phi[1, 3], Phi[1, 4]
    p20, p21, p22, p23, p24 = Phi[2, 0], Phi[2, 1], Phi[2, 2], Phi[2, 3], Phi[2, 4]
    has_noise = noise.shape[0] > 0
    q0, q1, q2, q3, q4 = Qflat[0, 0], Qflat[0, 1], Qflat[0, 2], Qflat[0, 3], Qflat[0, 4]
    q5, q6, q7, q8, q9 = Qflat[0, 5], Qflat[0, 6], Qflat[0, 7], Qflat[0, 8], Qflat[0, 9]
    i, w, th, integ = state[0], state[1], state[2], state[3]
    for j in range(offsets.shape[0] - 1):
        o = offsets[j]                  # the segment's first sample (its noise: o − j on)
        n = offsets[j + 1] - o - 1
        out_i[o] = i
        out_w[o] = w * k_mm
        out_th[o] = th * k_mm
        out_e[o] = 0.0
        e_cum = 0.0
        t_pos = t_sat = 0.0
        err_max = abs(th_ref[o] - th)
        i_peak = abs(i)
        # The forms are constant, so the totals need only the sums of the 10 monomials of w_k
        # (Σ_k w_kᵀQw_k = Q·Σ_k mono_k); only the input form is evaluated per step (for the
        # cumulative energy and the no-regeneration total).
        m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = m8 = m9 = 0.0
        v = 0.0
        v_peak = 0.0
        for k in range(o, o + n):
            i_meas = i + noise[k - j] if has_noise else i
            w_star = w_ref[k] + Kpp * (th_ref[k] - th) + Kdp * (w_ref[k] - w)
            i_star = _clip(i_ref[k] + Kps * (w_star - w), -I_max, I_max)
            e_i = i_star - i_meas
            v_u = vff * v_ref[k] + Kpc * e_i + integ
            v = _clip(v_u, -V_max, V_max)
            saturated = v != v_u
            if not saturated or e_i * v_u < 0.0:
                integ += Kic * dt * e_i
            T = _load_torque(lam * i, w, B, J, T_static, T_gravity, dt)
            a0 = i * i
            a1 = w * w
            a2 = v * v
            a3 = T * T
            a4 = i * w
            a5 = i * v
            a6 = i * T
            a7 = w * v
            a8 = w * T
            a9 = v * T
            s0 = (q0 * a0 + q1 * a1 + q2 * a2 + q3 * a3 + q4 * a4 + q5 * a5 + q6 * a6 + q7 * a7
                  + q8 * a8 + q9 * a9)
            m0 += a0
            m1 += a1
            m2 += a2
            m3 += a3
            m4 += a4
            m5 += a5
            m6 += a6
            m7 += a7
            m8 += a8
            m9 += a9
            i_new = p00 * i + p01 * w + p02 * th + p03 * v + p04 * T
            w_new = p10 * i + p11 * w + p12 * th + p13 * v + p14 * T
            th = p20 * i + p21 * w + p22 * th + p23 * v + p24 * T
            i = i_new
            w = w_new
            e_cum += s0
            if s0 > 0.0:
                t_pos += s0
            if abs(v_u - v) > SAT_TOL * V_max:
                t_sat += 1.0
            err = abs(th_ref[k + 1] - th)
            if err > err_max:
                err_max = err
            if abs(i) > i_peak:
                i_peak = abs(i)
            if abs(v) > v_peak:
                v_peak = abs(v)
            out_i[k + 1] = i
            out_w[k + 1] = w * k_mm
            out_th[k + 1] = th * k_mm
            out_v[k] = v
            out_p[k] = v * out_i[k]
            out_e[k + 1] = e_cum
        last = o + n
        out_v[last] = v
        out_p[last] = v * i
        sums = (m0, m1, m2, m3, m4, m5, m6, m7, m8, m9)
        totals[j, 0] += e_cum
        totals[j, 1] += t_pos
        for r in range(1, 5):
            acc = 0.0
            for c in range(10):
                acc += Qflat[r, c] * sums[c]
            totals[j, r + 1] += acc
        totals[j, 6] += t_sat
        totals[j, 7] = err_max * k_mm
        totals[j, 8] = (th_ref[last] - th) * k_mm
        totals[j, 9] = i_peak
        totals[j, 10] = v_peak
    state[0] = i
    state[1] = w
    state[2] = th
    state[3] = integ


@njit_cached()
def _pmsm_rhs(i_d, i_q, w, vd, vq, T, R, L, lam, pp, iL, iJ, B):
    """(6.14) in mechanical speed: d/dt of i_d, i_q, ω (θ̇ = ω is the caller's) and the powers
    (input, copper, viscous, static, shaft). ``iL``, ``iJ`` = 1/L, 1/J (no division per call)."""
    w_e = pp * w
    torque = 1.5 * pp * lam * i_q
    return ((-R * i_d + w_e * L * i_q + vd) * iL,
            (-R * i_q - w_e * L * i_d - w_e * lam + vq) * iL,
            (torque - B * w - T) * iJ,
            1.5 * (vd * i_d + vq * i_q), 1.5 * R * (i_d * i_d + i_q * i_q), B * w * w, T * w,
            torque * w)


@njit_cached()
def pmsm_kernel_batch(ctrl, plant, substeps, offsets, thr, wr, iqr, vqr, idr, vdr, noise_d,
                      noise_q, state, out_id, out_iq, out_w, out_th, out_vd, out_vq, out_p, out_e,
                      totals):
    """The PMSM drive over consecutive segments in one call (layout as ``dc_kernel_batch``, and
    one function for the same reason)."""
    Kpc, Kic, Kps, Kpp, Kdp = ctrl[0], ctrl[1], ctrl[2], ctrl[3], ctrl[4]
    I_max, V_max, dt, vff = ctrl[5], ctrl[6], ctrl[7], ctrl[8]
    R, L, lam, pp, J, B, T_static, T_gravity, k_mm = (plant[0], plant[1], plant[2], plant[3],
                                                      plant[4], plant[5], plant[6], plant[7],
                                                      plant[8])
    Kt = 1.5 * pp * lam
    iL = 1.0 / L
    iJ = 1.0 / J
    has_noise = noise_d.shape[0] > 0
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    i_d, i_q, w, th = state[0], state[1], state[2], state[3]
    integ_d, integ_q = state[4], state[5]
    for j in range(offsets.shape[0] - 1):
        o = offsets[j]                  # the segment's first sample (its noise: o − j on)
        n = offsets[j + 1] - o - 1
        out_id[o], out_iq[o], out_w[o], out_th[o], out_e[o] = i_d, i_q, w * k_mm, th * k_mm, 0.0
        err_max = abs(thr[o] - th)
        i_peak = math.sqrt(i_d * i_d + i_q * i_q)
        v_peak = 0.0
        e_cum = 0.0
        t_pos = t_cu = t_fr = t_st = t_sh = t_sat = 0.0
        vd = vq = 0.0
        for k in range(o, o + n):
            id_m = i_d + noise_d[k - j] if has_noise else i_d
            iq_m = i_q + noise_q[k - j] if has_noise else i_q
            w_star = wr[k] + Kpp * (thr[k] - th) + Kdp * (wr[k] - w)
            id_star = _clip(idr[k], -I_max, I_max)
            iq_lim = math.sqrt(max(I_max * I_max - id_star * id_star, 0.0))
            iq_star = _clip(iqr[k] + Kps * (w_star - w), -iq_lim, iq_lim)
            e_d = id_star - id_m
            e_q = iq_star - iq_m
            w_e = pp * w
            w_e_ref = pp * wr[k]
            ff_d = vff * (vdr[k] + w_e_ref * L * iqr[k]) - w_e * L * iq_m
            ff_q = vff * (vqr[k] - w_e_ref * (L * idr[k] + lam)) + w_e * (L * id_m + lam)
            vd_u = ff_d + Kpc * e_d + integ_d
            vq_u = ff_q + Kpc * e_q + integ_q
            mag = math.sqrt(vd_u * vd_u + vq_u * vq_u)
            saturated = mag > V_max
            if saturated:
                vd = vd_u * V_max / mag
                vq = vq_u * V_max / mag
            else:
                vd = vd_u
                vq = vq_u
                integ_d += Kic * dt * e_d
                integ_q += Kic * dt * e_q
            T = _load_torque(Kt * i_q, w, B, J, T_static, T_gravity, dt)
            s_in = s_cu = s_fr = s_st = s_sh = 0.0
            for _ in range(substeps):
                a0, a1, a2, a4, a5, a6, a7, a8 = _pmsm_rhs(i_d, i_q, w, vd, vq, T, R, L, lam, pp,
                                                           iL, iJ, B)
                a3 = w
                b0, b1, b2, b4, b5, b6, b7, b8 = _pmsm_rhs(i_d + h2 * a0, i_q + h2 * a1,
                                                           w + h2 * a2, vd, vq, T, R, L, lam, pp,
                                                           iL, iJ, B)
                b3 = w + h2 * a2
                c0, c1, c2, c4, c5, c6, c7, c8 = _pmsm_rhs(i_d + h2 * b0, i_q + h2 * b1,
                                                           w + h2 * b2, vd, vq, T, R, L, lam, pp,
                                                           iL, iJ, B)
                c3 = w + h2 * b2
                d0, d1, d2, d4, d5, d6, d7, d8 = _pmsm_rhs(i_d + h * c0, i_q + h * c1,
                                                           w + h * c2, vd, vq, T, R, L, lam, pp,
                                                           iL, iJ, B)
                d3 = w + h * c2
                i_d += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                i_q += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                w += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                th += h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                s_in += h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
                s_cu += h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
                s_fr += h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
                s_st += h6 * (a7 + 2.0 * b7 + 2.0 * c7 + d7)
                s_sh += h6 * (a8 + 2.0 * b8 + 2.0 * c8 + d8)
            e_cum += s_in
            if s_in > 0.0:
                t_pos += s_in
            t_cu += s_cu
            t_fr += s_fr
            t_st += s_st
            t_sh += s_sh
            if mag > V_max * (1.0 + SAT_TOL):
                t_sat += 1.0
            err = abs(thr[k + 1] - th)
            if err > err_max:
                err_max = err
            mag_i = math.sqrt(i_d * i_d + i_q * i_q)
            if mag_i > i_peak:
                i_peak = mag_i
            mag_v = math.sqrt(vd * vd + vq * vq)
            if mag_v > v_peak:
                v_peak = mag_v
            out_p[k] = 1.5 * (vd * out_id[k] + vq * out_iq[k])
            out_id[k + 1] = i_d
            out_iq[k + 1] = i_q
            out_w[k + 1] = w * k_mm
            out_th[k + 1] = th * k_mm
            out_vd[k] = vd
            out_vq[k] = vq
            out_e[k + 1] = e_cum
        last = o + n
        out_vd[last] = vd
        out_vq[last] = vq
        out_p[last] = 1.5 * (vd * i_d + vq * i_q)
        totals[j, 0] += e_cum
        totals[j, 1] += t_pos
        totals[j, 2] += t_cu
        totals[j, 3] += t_fr
        totals[j, 4] += t_st
        totals[j, 5] += t_sh
        totals[j, 6] += t_sat
        totals[j, 7] = err_max * k_mm
        totals[j, 8] = (thr[last] - th) * k_mm
        totals[j, 9] = i_peak
        totals[j, 10] = v_peak
    state[0], state[1], state[2], state[3] = i_d, i_q, w, th
    state[4] = integ_d
    state[5] = integ_q
