"""OE for a DC axis: the exact paths (the O(N) Riccati active set, the current-form dual, the sparse
active set) against Clarabel on the same QP (5.16), against each other, and against the
double-integrator closed form (thesis Table 3.7 / (3.28)-(3.30)).

(The literal OSQP formulation, ``dc_oe.OEQP``, is not tested against them: here OSQP 1.x stops at
its iteration limit on this QP even at N = 300, with any scaling tried, as the issue warned.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import dc_common, dc_model, dc_oe, dc_ot
from planner.machine import Axis, DCMotor

from dc_reference import clarabel_oe

Ts = 1e-4
M642TE = DCMotor(R_ohm=0.8, L_h=0.42e-3, lambda_v_s_rad=0.095, J_kg_m2=1.4e-4, B_n_m_s_rad=0.0,
                 I_max_a=8.0, V_max_v=24.0)
X_AXIS = Axis("x", M642TE, 5.0)
Z_AXIS = Axis("z", M642TE, 5.0, gravity_torque_n_m=0.15)


def _loss(S):
    return dc_common.copper_loss_j(0.8, S[:, 0], Ts)


@pytest.mark.parametrize("method", ["fast", "riccati"])
@pytest.mark.parametrize("axis, mm, N", [
    (X_AXIS, 45.0, 3467),     # thesis 5.4: y = 9 rotations OE in the time of x's 12 (no bound binds)
    (X_AXIS, 3.0, 696),       # short move: the voltage bounds bind at both ends (current slew)
    (Z_AXIS, 20.0, 1800),     # against gravity
    (Z_AXIS, -20.0, 1800),    # with gravity
    (X_AXIS, -7.0, 1000),
])
def test_fast_oe_matches_clarabel(axis, mm, N, method):
    X = mm * axis.rad_per_mm
    S, U, name = dc_oe.solve_oe_states(axis, X, N, Ts, method=method)
    assert name == f"oe-{method}"
    p, sgn = dc_common.oriented_plant(axis, X)
    status, Z, _ = clarabel_oe(p, Ts, N, abs(X))
    assert status == "Solved"
    ref = _loss(Z)
    assert _loss(S) == pytest.approx(ref, rel=1e-3)          # the brief's 0.1 %
    assert _loss(S) <= ref * (1 + 1e-6)                       # and never worse than the reference
    # a real trajectory of the ZOH model from rest to rest at the target, within limits
    sim = dc_model.simulate(dc_model.zoh(p, Ts), U * sgn, dc_model.rest_state(p))
    np.testing.assert_allclose(sim * sgn, S, atol=1e-7)
    assert S[-1, 2] == pytest.approx(X, abs=1e-9)
    assert abs(S[-1, 1]) < 1e-9
    assert np.abs(S[:, 0]).max() <= 8.0 + 1e-9
    assert np.abs(U).max() <= 24.0 + 1e-6
    assert (sgn * S[:, 1]).min() >= -1e-9


def test_oe_double_integrator_limit():
    """L -> 0, V never binding, B = 0: the axis is a double integrator with a = λ i / J, so
    ∫ i² dt -> (J/λ)² ∫ a² dt = (J/λ)² · 12 X² / T³ (min-energy rest-to-rest, thesis (3.28)-(3.30))."""
    # R large enough that the mechanical time constant J R / λ² (1 s) dwarfs Ts: the current is then
    # what the sampled cost sees between samples too
    motor = DCMotor(R_ohm=100.0, L_h=1e-6, lambda_v_s_rad=0.1, J_kg_m2=1e-4, B_n_m_s_rad=0.0,
                    I_max_a=1e3, V_max_v=1e4)
    axis = Axis("x", motor, 5.0)
    X = 10.0
    errs = []
    for N in (1000, 4000):
        T = N * Ts
        S, U, _ = dc_oe.solve_oe_states(axis, X, N, Ts)
        i2 = dc_common.copper_loss_j(1.0, S[:, 0], Ts)   # ∫ i² dt (R = 1 in the rule)
        closed = (motor.J_kg_m2 / motor.lambda_v_s_rad) ** 2 * 12 * X ** 2 / T ** 3
        errs.append(abs(i2 / closed - 1))
    # O(Ts/T): the sampled problem's end currents start at rest instead of jumping
    assert errs[1] < 2e-3 and errs[1] < errs[0] / 3
    # and the current is the closed form's straight line a(t) = 6X/T² (1 - 2t/T)
    t = np.arange(N + 1) * Ts
    a_closed = 6 * X / T ** 2 * (1 - 2 * t / T)
    i_closed = motor.J_kg_m2 / motor.lambda_v_s_rad * a_closed
    assert np.abs(S[5:-5, 0] - i_closed[5:-5]).max() < 0.01 * np.abs(i_closed).max()


def test_oe_at_its_own_ot_horizon_uses_the_ot_move():
    """Equal distances on equal axes (a 45° diagonal): the OE feasible set is a sliver around OT."""
    X = 60.0 * X_AXIS.rad_per_mm
    N = dc_ot.min_steps(X_AXIS, X, Ts)
    S, U, name = dc_oe.solve_oe_states(X_AXIS, X, N, Ts)
    assert name == "oe-at-ot-horizon"
    assert S[-1, 2] == pytest.approx(X, abs=1e-8)


def test_nearly_time_optimal_oe_falls_back_to_an_exact_solver():
    """59 of 60 mm: long stretches at the voltage limit, beyond the fast path's active-set budget."""
    pytest.importorskip("clarabel")
    N = dc_ot.min_steps(X_AXIS, 60.0 * X_AXIS.rad_per_mm, Ts)
    X = 59.0 * X_AXIS.rad_per_mm
    S, U, name = dc_oe.solve_oe_states(X_AXIS, X, N, Ts)
    assert name in ("oe-riccati", "oe-fast", "oe-clarabel")
    assert S[-1, 2] == pytest.approx(X, abs=1e-6)
    assert np.abs(U).max() <= 24.0 + 1e-6
    assert np.abs(S[:, 0]).max() <= 8.0 + 1e-6


def test_infeasible_horizon_raises():
    with pytest.raises(RuntimeError):
        dc_oe.solve_oe_states(X_AXIS, 0.5, 150, Ts)


def _against_clarabel(axis, X, N, Ts_m, S):
    """(oriented plant, sign, our copper loss, Clarabel's on the full horizon), asserting they
    agree to 1e-6 relative."""
    p, sgn = dc_common.oriented_plant(axis, X)
    status, Z, _ = clarabel_oe(p, Ts_m, N, abs(X))
    assert status == "Solved"
    R = axis.motor.R_ohm
    ours, ref = (dc_common.copper_loss_j(R, s[:, 0], Ts_m) for s in (S, Z))
    assert ours == pytest.approx(ref, rel=1e-6)
    return p, sgn, ours, ref


@pytest.mark.parametrize("method", ["active-set", "riccati"])
@pytest.mark.parametrize("axis_name, mm, N", [
    # hard cases from the bench's random rapids on thesis-dc (bench_plan_rapid.random_rapids,
    # seed 7): nearly time-optimal OE axes with 500-1800 steps at the voltage limit
    ("y", 26.560911963462452, 1877),
    ("y", 59.83825423930374, 3711),
    ("y", -98.19876699373725, 7278),
    # the OE axis of (0, 0) -> (200, 150) and (500, 400): 8000 and 20000 steps at the limit;
    # Clarabel on the full horizon takes 1-3 s here, the reason these two cases are in the suite
    ("y", 150.0, 10431),
    ("y", 400.0, 25353),
])
def test_exact_oe_matches_clarabel_on_long_saturated_stretches(axis_name, mm, N, method):
    import planner
    pytest.importorskip("clarabel")
    if method == "active-set" and N > 8000:
        pytest.skip("the sparse LU active set takes seconds at this horizon")
    machine = planner.load_machine("thesis-dc")
    axis, Ts_m = machine.axes[axis_name], machine.sample_time_s
    X = mm * axis.rad_per_mm
    S, U, name = dc_oe.solve_oe_states(axis, X, N, Ts_m, method=method)
    assert name == f"oe-{method}"
    p, sgn, ours, ref = _against_clarabel(axis, X, N, Ts_m, S)
    assert ours <= ref * (1 + 1e-8)              # an exact optimum: never above the interior point
    # a trajectory of the ZOH model from rest to rest at the target, within every limit
    sim = dc_model.simulate(dc_model.zoh(p, Ts_m), U * sgn, dc_model.rest_state(p))
    np.testing.assert_allclose(sim * sgn, S, atol=1e-7)
    assert S[-1, 2] == pytest.approx(X, abs=1e-8)
    assert abs(S[-1, 1]) < 1e-6
    assert np.abs(S[:, 0]).max() <= axis.motor.I_max_a * (1 + 1e-9)
    assert np.abs(U).max() <= axis.motor.V_max_v * (1 + 1e-12)
    assert (sgn * S[:, 1]).min() >= -1e-9
    assert np.abs(U).max() >= axis.motor.V_max_v * (1 - 1e-9)   # the voltage limit does bind


@pytest.fixture(scope="module")
def capped_machine():
    """thesis-dc with LinuxCNC-like axis limits (50 mm/s, and 500 mm/s² where given)."""
    import planner
    from dataclasses import replace
    m = planner.load_machine("thesis-dc")
    return lambda accel: replace(m, axes={n: replace(a, rapid_mm_min=3000.0, accel_mm_s2=accel)
                                          for n, a in m.axes.items()})


@pytest.mark.parametrize("accel, axis_name, ot_mm, mm", [
    # the OE axis of (0, 0) -> (60, 45) on a 50 mm/s machine: ~4000 steps at the speed cap
    (None, "y", 60.0, 45.0),
    (500.0, "y", 60.0, 45.0),
    # downwards with gravity, with both caps
    (500.0, "z", 30.0, -25.0),
])
def test_capped_oe_matches_clarabel_without_falling_back(capped_machine, accel, axis_name, ot_mm,
                                                         mm):
    """Long stretches at a configured speed cap: the Riccati solver ends in its interior point
    (the active set creeps there), never in a fallback, and matches Clarabel on the full horizon
    with the same caps."""
    pytest.importorskip("clarabel")
    from planner import dc_riccati
    machine = capped_machine(accel)
    Ts_m = machine.sample_time_s
    x, axis = machine.axes["x"], machine.axes[axis_name]
    N = dc_ot.min_steps(x, ot_mm * x.rad_per_mm, Ts_m)
    X = mm * axis.rad_per_mm
    dc_riccati.STATS.reset()
    S, U, name = dc_oe.solve_oe_states(axis, X, N, Ts_m, method="riccati")
    assert name == "oe-riccati"
    assert dc_riccati.STATS.interior == 1 and dc_riccati.STATS.failed == 0
    p, sgn, _, _ = _against_clarabel(axis, X, N, Ts_m, S)
    sim = dc_model.simulate(dc_model.zoh(p, Ts_m), U * sgn, dc_model.rest_state(p))
    np.testing.assert_allclose(sim * sgn, S, atol=1e-7)
    assert S[-1, 2] == pytest.approx(X, abs=1e-8) and abs(S[-1, 1]) < 1e-6
    w = sgn * S[:, 1]
    cap = axis.speed_cap_rad_s
    assert w.max() <= cap * (1 + 1e-9) and w.min() >= -1e-9
    assert (w >= cap * (1 - 1e-6)).sum() > 1000          # a long stretch at the speed cap
    if accel is not None:
        assert np.abs(np.diff(w)).max() <= axis.accel_cap_rad_s2 * Ts_m * (1 + 1e-9)
    assert np.abs(S[:, 0]).max() <= axis.motor.I_max_a * (1 + 1e-9)
    assert np.abs(U).max() <= axis.motor.V_max_v * (1 + 1e-12)


def test_capped_oe_active_set_alone_does_not_settle(capped_machine):
    """The reason for the interior point: on the same case the active set alone runs out of
    iterations (its entry into the speed-cap stretch moves a step per iteration)."""
    from planner import dc_riccati
    machine = capped_machine(None)
    Ts_m = machine.sample_time_s
    x, y = machine.axes["x"], machine.axes["y"]
    N = dc_ot.min_steps(x, 60.0 * x.rad_per_mm, Ts_m)
    p, _ = dc_common.oriented_plant(y, 45.0 * y.rad_per_mm)
    assert dc_riccati.solve(p, Ts_m, 45.0 * y.rad_per_mm, N, method="active-set") is None
    assert dc_riccati.solve(p, Ts_m, 45.0 * y.rad_per_mm, N, method="interior") is not None


@pytest.mark.parametrize("fill, N", [(0.75, 8000), (0.84, 9000)])
def test_capped_oe_on_a_window_matches_clarabel(capped_machine, fill, N):
    """A capped OE horizon whose speed cap binds in its middle only: the interior point solves
    its Newton steps on a window of the horizon (dc_riccati._Window: the free start and end in
    closed form), and the answer is Clarabel's optimum on the full horizon, within every limit."""
    pytest.importorskip("clarabel")
    from planner import dc_riccati
    machine = capped_machine(500.0)
    Ts_m = machine.sample_time_s
    y = machine.axes["y"]
    cap = y.speed_cap_rad_s
    X = fill * N * Ts_m * cap
    dc_riccati.STATS.reset()
    S, U, name = dc_oe.solve_oe_states(y, X, N, Ts_m, method="riccati")
    assert name == "oe-riccati"
    assert dc_riccati.STATS.windowed == 1 and dc_riccati.STATS.failed == 0
    p, sgn, _, _ = _against_clarabel(y, X, N, Ts_m, S)
    sim = dc_model.simulate(dc_model.zoh(p, Ts_m), U * sgn, dc_model.rest_state(p))
    np.testing.assert_allclose(sim * sgn, S, atol=1e-7)
    assert S[-1, 2] == pytest.approx(X, abs=1e-8) and abs(S[-1, 1]) < 1e-6
    w = sgn * S[:, 1]
    assert w.max() <= cap * (1 + 1e-9) and w.min() >= -1e-9
    assert (w >= cap * (1 - 1e-6)).sum() > 100                # the cap binds
    assert np.abs(np.diff(w)).max() <= y.accel_cap_rad_s2 * Ts_m * (1 + 1e-9)


@pytest.mark.parametrize("axis, fill, how", [(X_AXIS, 0.72, "windowed"), (Z_AXIS, 0.8, "windowed"),
                                             (X_AXIS, 0.93, "rescreened")])
def test_screened_interior_point_matches_the_one_with_every_row(axis, fill, how):
    """On a long capped horizon (60000 steps: Clarabel would take minutes) the interior point that
    carries only the rows near their bound (on a window of the horizon where they fit; again with
    more rows when its answer breaks one it left out) reaches the optimum of the one that carries
    every row over the whole horizon (today's path before the screening)."""
    import dataclasses
    from planner import dc_riccati
    p, _ = dc_common.oriented_plant(axis, 1.0)
    q = dataclasses.replace(p, omega_cap_rad_s=62.8, alpha_cap_rad_s2=628.0)
    N = 60000
    X = fill * N * Ts * 62.8
    rows = dc_riccati._Rows(q, Ts, N, q.omega_cap_rad_s, q.alpha_cap_rad_s2)
    dc_riccati.STATS.reset()
    U1 = dc_riccati._interior(q, X, rows)[0]
    assert getattr(dc_riccati.STATS, how) >= 1
    U0 = dc_riccati._interior(q, X, rows, screen=False)[0]
    (S1, _), (S0, _) = (dc_riccati._checked(q, Ts, X, u) for u in (U1, U0))
    assert np.sum(S1[:, 0] ** 2) == pytest.approx(np.sum(S0[:, 0] ** 2), rel=1e-7)
    assert S1[:, 1].max() <= 62.8 * (1 + 1e-9) and S1[:, 1].min() >= -1e-9


@pytest.mark.parametrize("axis, direction, fill", [(X_AXIS, 1.0, 0.9), (Z_AXIS, -1.0, 0.93),
                                                   (Z_AXIS, 1.0, 0.88)])
def test_long_capped_cruise_lifted_from_a_shorter_horizon(axis, direction, fill):
    """A long OE horizon under speed and acceleration caps whose move cruises at the speed cap is
    solved on a shorter horizon and its cruise put back (dc_riccati._lifted): the same optimum as
    the interior point over the whole horizon (today's path), within every limit, on target."""
    import dataclasses
    from planner import dc_riccati
    p, _ = dc_common.oriented_plant(axis, direction)
    q = dataclasses.replace(p, omega_cap_rad_s=62.8, alpha_cap_rad_s2=628.0)
    N = 60000
    X = fill * N * Ts * 62.8
    dc_riccati.STATS.reset()
    S, U = dc_riccati.solve(q, Ts, X, N)
    assert dc_riccati.STATS.lifted == 1
    S0, U0 = dc_riccati.solve(q, Ts, X, N, method="interior")
    assert np.sum(S[:, 0] ** 2) == pytest.approx(np.sum(S0[:, 0] ** 2), rel=1e-6)
    assert S[:, 1].max() <= 62.8 * (1 + 1e-9) and S[:, 1].min() >= -1e-9
    assert np.abs(np.diff(S[:, 1])).max() <= 628.0 * Ts * (1 + 1e-9)
    assert np.abs(S[:, 0]).max() <= q.I_max_a * (1 + 1e-9)
    assert S[-1, 2] == pytest.approx(X, abs=1e-8) and abs(S[-1, 1]) < 1e-6


@pytest.mark.parametrize("axis, N", [(X_AXIS, 3), (X_AXIS, 4000), (Z_AXIS, 60000)])
def test_riccati_sweep_end_state_is_the_forward_pass(axis, N):
    """The active set's backward sweep carries the closed loop's transition to the end, so it
    returns the end state (and its sensitivity to the end term ν) without a forward pass: the same
    as the forward pass of the feedback it wrote (``_affine_end``), with a scatter of
    active current, voltage and speed rows on either side; the per-step bounds it reads from
    ``_Rows``'s three rows are those of every step."""
    from planner import dc_riccati
    from planner.dc_model import rest_state
    p, _ = dc_common.oriented_plant(axis, 1.0)
    rows = dc_riccati._Rows(p, Ts, N, 62.8, 628.0)
    lo, hi = rows.bounds()
    assert lo.shape == hi.shape == (N, 5) and np.isinf(lo[-1]).all() and np.isinf(hi[-1]).all()
    assert hi[N - 2, 2] == pytest.approx(628.0 * Ts) and np.isinf(hi[: N - 2, 4]).all()
    assert (hi[: N - 2, 2] == 62.8).all() and hi[N - 2, 4] == p.V_max_v
    rng = np.random.default_rng(N)
    act_row = np.full(N, -1, dtype=np.int64)
    act_hi = np.zeros(N, dtype=np.bool_)
    k = rng.choice(N - 1, min(N - 1, 500), replace=False)
    act_row[k] = rng.integers(0, 3, len(k))
    act_hi[k] = rng.random(len(k)) < 0.5
    K, kG, bP, bpG = (np.zeros((N, 2)) for _ in range(4))
    k0, bp0 = np.zeros(N), np.zeros(N)
    x0 = rest_state(p)
    xN, S = np.empty(3), np.empty((3, 2))
    dc_riccati._sweeps(rows.A, rows.b, rows.e, x0, N, act_row, act_hi, rows.c, rows.d, rows.e0,
                       rows.lo3, rows.hi3, rows.i_rest, K, k0, kG, bP, bp0, bpG, xN, S)
    xf, Sf = dc_riccati._affine_end(rows.A, rows.b, rows.e, x0, np.zeros((3, 2)), N, K, k0, kG)
    np.testing.assert_allclose(xN, xf, rtol=1e-11, atol=1e-11 * np.abs(xf).max())
    np.testing.assert_allclose(S, Sf, rtol=1e-11, atol=1e-11 * np.abs(Sf).max())
    # the feedback of an active row holds it at the bound of its step and side
    for kk in k[:20]:
        t = act_row[kk]
        bound = (hi if act_hi[kk] else lo)[kk, t]
        assert k0[kk] == pytest.approx((bound - rows.e0[t]) / rows.d[t], rel=1e-12, abs=1e-12)
