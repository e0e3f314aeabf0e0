"""The executable G00 of a DC axis as a move of the drive's zero-order-hold model.

A profile the drive could follow in continuous time (the current-slew-limited S-curve of
:mod:`planner.conventional`) is not one a sampled drive can follow: its voltage varies within a
control period, and the drive holds it (the ZOH model the OT/OE solvers and the simulator use). On
a short or current-limited move the difference is a step: the OT horizon, the fewest ZOH steps
that reach the target within the limits, came out one step longer than the S-curve.

The DC axis's ZOH model ``x[k+1] = Ad x[k] + Bd u[k] + ed`` (:mod:`planner.dc_model`) is flat:
with ``D(z) = det(zI − Ad)`` and ``N(z) = D(z)·(zI − Ad)⁻¹·Bd`` (a vector of polynomials of degree
<= 2, Cayley-Hamilton), every sequence ``y`` gives the motion ``x − x_rest = N(q) y`` with input
``u − u_rest = D(q) y`` (``q``: one step ahead), which satisfies the model exactly:
``(qI − Ad) N(q) = D(q) Bd``. With ``y`` the S-curve's shaft angle (scaled so that a constant
``y`` is the angle at rest), padded in front by two samples at rest, the G00 is a rest-to-rest move
of the S-curve's steps + 2 every sample of which is a state of the model. A drive follows it
exactly, and the OT horizon is never longer (OT searches the same model and limits).

A PMSM axis driven with ``i_d = 0`` (the conventional drive's decoupling feed-forward
``v_d = −ω_e L i_q``) is the same linear model on its q axis, in the scaled current and voltage of
:func:`planner.pmsm_linear.dc_equivalent`; its G00 is that DC axis's ZOH move, ``v_d`` the
feed-forward at the samples.

The taps smooth ``y`` over three samples (for a pure triple integrator they are the cubic B-spline's
1/6, 4/6, 1/6), so the samples' current and voltage stay close to the continuous profile's;
:func:`excess` measures what is left over the limits, and the caller lowers the acceleration when
there is any.
"""

from __future__ import annotations

import functools

import numpy as np

from planner.machine import Axis


@functools.lru_cache(maxsize=256)
def flat_taps(axis: Axis, forward: bool, Ts: float):
    """``(plant, taps, scale)`` of ``axis`` for a move forward (``True``) or backward, in the
    oriented coordinates of :func:`planner.dc_common.oriented_plant` (the move is forward, ``y``
    grows). ``taps`` (4 × 4): row ``r`` < 3 maps ``y[k..k+3]`` to state ``r`` (i, ω, θ) less its rest
    value, row 3 to the input less the rest voltage; ``y`` in shaft radians. ``scale``: the plant's
    current and voltage per ampere and volt of the motor (a PMSM's q axis: √(3/2); DC: 1)."""
    from planner.dc_common import oriented_plant
    from planner.dc_model import zoh
    direction = 1.0 if forward else -1.0
    if axis.motor.kind == "pmsm":
        from planner.pmsm_linear import C_SCALE, dc_equivalent
        from planner.pmsm_model import params_of
        dc = dc_equivalent(axis, params_of(axis), direction, axis.motor.V_max_v)
        p, scale = oriented_plant(dc, 1.0)[0], C_SCALE
    else:
        p, scale = oriented_plant(axis, direction)[0], 1.0
    d = zoh(p, Ts)
    Ad, Bd = d.Ad, d.Bd
    c = np.poly(Ad).real                 # det(zI − Ad) = z³ + c1 z² + c2 z + c3
    h1, h2 = Bd, Ad @ Bd
    h3 = Ad @ h2
    taps = np.zeros((4, 4))
    taps[:3, 2] = h1                                     # N(z) = n2 z² + n1 z + n0
    taps[:3, 1] = h2 + c[1] * h1
    taps[:3, 0] = h3 + c[1] * h2 + c[2] * h1
    taps[3] = c[::-1]                                    # D(z), lowest power first
    taps /= taps[2].sum()                                # a constant y is θ at rest
    # i and ω rest at every constant y, the input at its rest value: their taps sum to zero
    # (exactly, not to round-off)
    taps[:2, 1] -= taps[:2].sum(axis=1)
    taps[3, 1] -= taps[3].sum()
    # y growing by r per step is a cruise at ω = r/Ts: the ω row's first moment is 1/Ts exactly
    # (the taps come out of sums that cancel to ~1e-9; a cruise at a configured speed limit must
    # not exceed it by that)
    taps[1] /= float(taps[1] @ np.arange(4.0)) * Ts
    taps.setflags(write=False)
    return p, taps, scale


def zoh_move(axis: Axis, y_rad: np.ndarray, Ts: float) -> "tuple[np.ndarray, np.ndarray]":
    """States ``(3, n + 3)`` (rows i A — a PMSM's i_q —, ω rad/s, θ rad from the start) and inputs
    ``(n + 2,)`` (V; a PMSM's v_q) of the ZOH move that follows ``y_rad`` (``n + 1`` samples of a
    monotone rest-to-rest profile from 0 to its end, either sign), with the two samples at rest in
    front: ``n + 2`` steps, from rest at 0 to rest at ``y_rad[-1]``."""
    X = float(y_rad[-1])
    forward = X >= 0.0
    sgn = 1.0 if forward else -1.0
    p, taps, scale = flat_taps(axis, forward, float(Ts))
    n = len(y_rad) - 1
    m = n + 3                                            # states 0..n+2
    # each row as y[k]·(its tap sum) + Σ_l dy[k+l]·(its taps after l): the taps are ~1/Ts³ and y
    # up to 1e4 rad, the increments are small, so no large sums cancel; dy[k] = y[k+1] − y[k] of
    # y padded with two zeros in front and its end behind
    dy = np.zeros(m + 2)
    np.subtract(y_rad[1:], y_rad[:-1], out=dy[2:n + 2])
    if not forward:
        dy *= -1.0
    tail = _tails(taps)
    states = np.empty((3, m))
    for r, gain in ((0, sgn / scale), (1, sgn), (2, sgn)):
        row = states[r]
        np.multiply(dy[:m], tail[r, 1] * gain, out=row)
        row += (tail[r, 2] * gain) * dy[1:m + 1]
    states[2, 2:] += y_rad                               # y[k] itself, signed
    states[0] += sgn / scale * p.i_rest_a
    inputs = (tail[3, 1] * sgn / scale) * dy[:m - 1]
    inputs += (tail[3, 2] * sgn / scale) * dy[1:m]
    inputs += (tail[3, 3] * sgn / scale) * dy[2:m + 1]
    inputs += sgn / scale * p.R_ohm * p.i_rest_a
    states[:, -1] = (sgn / scale * p.i_rest_a, 0.0, X)   # the end exactly at rest on target
    return states, inputs


def _tails(taps: np.ndarray) -> np.ndarray:
    """``tail[r, j] = Σ_{j' >= j} taps[r, j']``."""
    return taps[:, ::-1].cumsum(axis=1)[:, ::-1]


def d_voltage(axis: Axis, i_q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The PMSM's decoupling feed-forward ``v_d = −ω_e L i_q`` at the samples of a ZOH move."""
    m = axis.motor
    return -(m.pole_pairs * m.L_h) * omega * i_q


def excess(axis: Axis, states: np.ndarray, inputs: np.ndarray, Ts: float) -> float:
    """Largest ratio of a ZOH move's samples to the limits the OT/OE solvers hold, 0 for a move at
    rest: |i| <= I_max, the voltage (DC |u| <= V_max; PMSM: the held v_q with the v_d of both ends of
    its step inside the voltage set of the axis's constraints), the configured speed and per-step
    acceleration."""
    m = axis.motor
    i, w = states[0], states[1]
    worst = max(float(i.max()), -float(i.min())) / m.I_max_a
    if len(inputs):
        if m.kind == "pmsm":
            vd = np.abs(d_voltage(axis, i, w))
            room = _q_room(axis, vd)
            room = np.minimum(room[:-1], room[1:])
            worst = max(worst, float((np.abs(inputs) / np.maximum(room, 1e-300)).max()))
        else:
            worst = max(worst, max(float(inputs.max()), -float(inputs.min())) / m.V_max_v)
    if axis.rapid_mm_min is not None:
        worst = max(worst, max(float(w.max()), -float(w.min())) / axis.speed_cap_rad_s)
    if axis.accel_mm_s2 is not None and len(w) > 1:
        worst = max(worst, float(np.abs(np.diff(w)).max()) / (axis.accel_cap_rad_s2 * Ts))
    return worst


def _q_room(axis: Axis, vd_abs: np.ndarray) -> np.ndarray:
    """The largest |v_q| the axis's voltage set leaves at each |v_d| (<= 0 where none)."""
    V, c1, vd_cap = _voltage_set(axis)
    if c1 is None:
        return np.sqrt(np.maximum(V * V - vd_abs * vd_abs, 0.0))
    return np.where(vd_abs <= vd_cap, V - c1 * vd_abs, 0.0)


@functools.lru_cache(maxsize=256)
def _voltage_set(axis: Axis) -> "tuple[float, float | None, float]":
    """(V_max, c1, |v_d| cap) of a PMSM axis's hexagon (thesis 6.36); c1 None for the circle."""
    from planner.pmsm_model import params_of, voltage_hexagon
    p = params_of(axis)
    if p.constraints == "circle":
        return p.V_max_v, None, p.V_max_v
    A, b = voltage_hexagon(p)
    return p.V_max_v, float(-A[2, 0]), float(b[0])


def _scurve_positions_py(n: int, Ts: float, distance: float, accel: float, t1: float, T0: float,
                         ramp: float, out: np.ndarray) -> None:
    """``out[k]`` = the trapezoid (``distance``, ``accel``, its acceleration ending at ``t1`` and
    the move at ``T0``: :func:`planner.trapezoid.trapezoid_phases`) averaged over the window
    ``[k·Ts − ramp, k·Ts]``, k = 0..n (see :func:`planner.conventional.scurve_positions`): a window
    inside one phase (a quadratic) is its middle's value plus ``s''·ramp²/24``; one across a
    phase's edge the difference of the position's integrals (which elsewhere would leave
    round-off ~1e-9 of a step's travel, more than a cruise at a configured limit may add). Then
    monotone and within [0, distance] to round-off."""
    t2 = T0 - t1
    vpk = accel * t1
    P1 = accel * t1 ** 3 / 6.0
    P2 = P1 + 0.5 * accel * t1 * t1 * (t2 - t1) + 0.5 * vpk * (t2 - t1) ** 2
    PT = P2 + distance * t1 - accel * t1 ** 3 / 6.0
    last = 0.0
    for k in range(n + 1):
        t = k * Ts
        a = t - ramp
        if a >= T0:
            p = distance
        elif a >= 0.0 and not (a < t1 < t) and not (a < t2 < t) and not (a < T0 < t):
            m = t - 0.5 * ramp
            if m < t1:
                p = 0.5 * accel * m * m + accel * ramp * ramp / 24.0
            elif m < t2:
                p = 0.5 * accel * t1 * t1 + vpk * (m - t1)
            else:
                d = T0 - m
                p = distance - 0.5 * accel * d * d - accel * ramp * ramp / 24.0
        else:
            p = (_trapezoid_integral(t, t1, t2, T0, accel, vpk, distance, P1, P2, PT)
                 - _trapezoid_integral(a, t1, t2, T0, accel, vpk, distance, P1, P2, PT)) / ramp
        p = min(max(p, last), distance)
        out[k] = p
        last = p


def _scurve_positions_numpy(n: int, Ts: float, distance: float, accel: float, t1: float,
                            T0: float, ramp: float, out: np.ndarray) -> None:
    """:func:`_scurve_positions_py` in numpy, each expression as the compiled loop evaluates it
    (``x ** 3`` is numba's ``x·(x·x)``, ``x ** 2`` its ``x·x``), so the values are the same to
    the bit: the windows' cases as masks, and the running clamp ``min(max(p, last), D)`` as
    ``min(max(0, p_0..p_k), D)``, a running maximum."""
    t2 = T0 - t1
    vpk = accel * t1
    t1_3 = t1 * (t1 * t1)
    P1 = accel * t1_3 / 6.0
    P2 = P1 + 0.5 * accel * t1 * t1 * (t2 - t1) + 0.5 * vpk * ((t2 - t1) * (t2 - t1))
    PT = P2 + distance * t1 - accel * t1_3 / 6.0
    t = np.arange(n + 1) * Ts
    a = t - ramp
    done = a >= T0
    inside = ~done & (a >= 0.0) & ~((a < t1) & (t1 < t)) & ~((a < t2) & (t2 < t)) \
        & ~((a < T0) & (T0 < t))
    edge = ~done & ~inside
    p = np.full(n + 1, distance)
    m = t[inside] - 0.5 * ramp
    up = m < t1
    cruise = ~up & (m < t2)
    down = ~up & ~cruise
    pin = np.empty(len(m))
    pin[up] = 0.5 * accel * m[up] * m[up] + accel * ramp * ramp / 24.0
    pin[cruise] = 0.5 * accel * t1 * t1 + vpk * (m[cruise] - t1)
    d = T0 - m[down]
    pin[down] = distance - 0.5 * accel * d * d - accel * ramp * ramp / 24.0
    p[inside] = pin
    args = (t1, t2, T0, accel, vpk, distance, P1, P2, PT)
    p[edge] = (_trapezoid_integral_numpy(t[edge], *args)
               - _trapezoid_integral_numpy(a[edge], *args)) / ramp
    np.minimum(np.maximum.accumulate(np.maximum(p, 0.0)), distance, out=out[:n + 1])


def _trapezoid_integral_numpy(t: np.ndarray, t1: float, t2: float, T0: float, accel: float,
                              vpk: float, distance: float, P1: float, P2: float, PT: float
                              ) -> np.ndarray:
    """:func:`_trapezoid_integral_py` at every element of ``t`` (its tests in its order)."""
    out = np.empty(len(t))
    left = t > 0.0
    out[~left] = 0.0
    up = left & (t <= t1)
    left &= ~up
    cruise = left & (t <= t2)
    left &= ~cruise
    down = left & (t <= T0)
    after = left & ~down
    tu = t[up]
    out[up] = accel * tu * tu * tu / 6.0
    dm = t[cruise] - t1
    out[cruise] = P1 + 0.5 * accel * t1 * t1 * dm + 0.5 * vpk * dm * dm
    td = t[down]
    rest = T0 - td
    out[down] = P2 + distance * (td - t2) + accel / 6.0 * (rest * rest * rest - t1 * (t1 * t1))
    out[after] = PT + distance * (t[after] - T0)
    return out


def _trapezoid_integral_py(t: float, t1: float, t2: float, T0: float, accel: float, vpk: float,
                           distance: float, P1: float, P2: float, PT: float) -> float:
    """∫_0^t of the trapezoid's position (0 for t <= 0, growing by ``distance`` per second after
    its end ``T0``)."""
    if t <= 0.0:
        return 0.0
    if t <= t1:
        return accel * t * t * t / 6.0
    if t <= t2:
        dm = t - t1
        return P1 + 0.5 * accel * t1 * t1 * dm + 0.5 * vpk * dm * dm
    if t <= T0:
        rest = T0 - t
        return P2 + distance * (t - t2) + accel / 6.0 * (rest * rest * rest - t1 ** 3)
    return PT + distance * (t - T0)


def _trapezoid_fill_py(t: np.ndarray, distance: float, t1: float, T: float, accel: float,
                       vpk: float, s: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
    """Fill ``s``, ``v``, ``a`` with the trapezoid of :func:`planner.conventional.trapezoid_samples`
    (``t1`` the ramp time, ``T`` the end, ``vpk`` the peak speed) at the increasing times ``t``:
    one pass instead of some thirty numpy calls on every move's few hundred samples. Each
    expression is numpy's, in its order, so the values are the same to the bit."""
    c = 0.5 * accel
    cruise_s = 0.5 * accel * t1 * t1
    t2 = T - t1
    for k in range(len(t)):
        tk = t[k]
        if tk < t1:
            s[k] = c * tk * tk
            v[k] = accel * tk
            a[k] = accel
        elif tk < t2:
            s[k] = cruise_s + vpk * (tk - t1)
            v[k] = vpk
            a[k] = 0.0
        elif tk < T:
            td = T - tk
            s[k] = distance - c * td * td
            v[k] = accel * td
            a[k] = -accel
        else:
            s[k] = distance
            v[k] = 0.0
            a[k] = 0.0


def _trapezoid_fill_numpy(t: np.ndarray, distance: float, t1: float, T: float, accel: float,
                          vpk: float, s: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
    """:func:`_trapezoid_fill_py` in numpy: the phases as index ranges of the increasing ``t``."""
    c = 0.5 * accel
    k1, k2, k3 = np.searchsorted(t, (t1, T - t1, T), side="left")
    k2 = max(k2, k1)
    tu = t[:k1]
    s[:k1] = c * tu * tu
    v[:k1] = accel * tu
    a[:k1] = accel
    s[k1:k2] = 0.5 * accel * t1 * t1 + vpk * (t[k1:k2] - t1)
    v[k1:k2] = vpk
    a[k1:k2] = 0.0
    td = T - t[k2:k3]
    s[k2:k3] = distance - c * td * td
    v[k2:k3] = accel * td
    a[k2:k3] = -accel
    s[k3:] = distance
    v[k3:] = 0.0
    a[k3:] = 0.0


#: moves filled with numpy before the trapezoid loop is compiled (~0.25 s to compile)
TRAPEZOID_COMPILED_AFTER = 5000
#: S-curve moves sampled with numpy before their loop is compiled (~0.5 s to compile)
SCURVE_COMPILED_AFTER = 2000

try:                                   # one loop per rapid axis: compile it (the fill once it pays)
    from planner.compiled import Tiered, njit_cached
    _trapezoid_integral = njit_cached()(_trapezoid_integral_py)
    scurve_kernel = Tiered(_scurve_positions_numpy, njit_cached()(_scurve_positions_py),
                           SCURVE_COMPILED_AFTER)
    trapezoid_fill = Tiered(_trapezoid_fill_numpy, njit_cached()(_trapezoid_fill_py),
                            TRAPEZOID_COMPILED_AFTER)
except ImportError:                    # pragma: no cover - numba is a runtime dependency
    _trapezoid_integral = _trapezoid_integral_py
    scurve_kernel = _scurve_positions_numpy
    trapezoid_fill = _trapezoid_fill_numpy
