"""Compiled sampling of planned path pieces (numba, cached on disk where it can be: ``planner.compiled``).

:func:`sample_pieces` evaluates the trapezoidal speed profile of each planned line or blend arc of
:mod:`planner.controller` at the sample times, and the pose, velocity and acceleration there, with
the formulas of the profile written per sample (one pass, no temporary arrays per phase and kind).
Programmed arcs are left to their own geometry (``ArcGeometry.eval``): the kernel returns their
path length, speed and tangential acceleration.
"""

from __future__ import annotations

import math

import numpy as np
from planner.compiled import njit_cached

LINE, BLEND, ARC = 0, 1, 2


@njit_cached()
def sample_pieces(t, k, t0, ta, tc, td, v0, a, vpk, length, v_end, kind, p0, u, e1, e2, radius,
                  pos, vel, acc, s_out, v_out, at_out):  # pragma: no cover - compiled
    """Fill ``pos``/``vel``/``acc`` (6 × n) at times ``t`` (s) on piece ``k[i]`` of each sample, and
    ``s_out``/``v_out``/``at_out`` (path mm, mm/s, mm/s²). A time past its piece's end is at rest
    on that end (speed ``v_end``, no acceleration)."""
    n = t.size
    for i in range(n):
        j = k[i]
        tak, tck, ak, v0k, vpkk = ta[j], tc[j], a[j], v0[j], vpk[j]
        tau_raw = t[i] - t0[j]
        dur = tak + tck + td[j]
        tau = min(max(tau_raw, 0.0), dur)
        s_a = v0k * tak + 0.5 * ak * tak * tak
        x_dec = tau - tak - tck
        if tau < tak:
            s = v0k * tau + 0.5 * ak * tau * tau
            v = v0k + ak * tau
            at = ak
        elif x_dec > 0.0:
            s = s_a + vpkk * (tck + x_dec) - 0.5 * ak * x_dec * x_dec
            v = vpkk - ak * x_dec
            at = -ak
        else:
            s = s_a + vpkk * (tau - tak)
            v = vpkk
            at = 0.0
        s = min(max(s, 0.0), length[j])
        if tau_raw > dur:
            v = v_end[j]
            at = 0.0
        s_out[i] = s
        v_out[i] = v
        at_out[i] = at
        if kind[j] == LINE:
            for r in range(6):
                d1 = u[j, r]
                pos[r, i] = p0[j, r] + d1 * s
                vel[r, i] = d1 * v
                acc[r, i] = d1 * at
        elif kind[j] == BLEND:
            R = radius[j]
            phi = s / R
            c = math.cos(phi)
            sn = math.sin(phi)
            for r in range(6):
                radial = e1[j, r] * c + e2[j, r] * sn
                pos[r, i] = p0[j, r] + R * radial
                d1 = -e1[j, r] * sn + e2[j, r] * c
                d2 = -radial / R
                vel[r, i] = d1 * v
                acc[r, i] = d2 * (v * v) + d1 * at
