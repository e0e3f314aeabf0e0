"""The PMSM fast paths (planner.pmsm_fast: phase-plane OT, i_d = 0 QP OE; the field-weakening
OE in tests/test_pmsm_limits.py) against the NLP oracle
(planner.pmsm_ocp.nlp_*) on a handful of moves, against an independent integrator, and their
fallback to the NLP. NLP solves are slow: few cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planner import load_machine
from planner.pmsm_model import dq_rhs, params_of

pmsm_ocp = pytest.importorskip("planner.pmsm_ocp")

TS = 1e-4
MILL = "vmc-yaskawa-sgmsh"
LAB = "thesis-pmsm-lab"


@pytest.mark.parametrize("preset, axis, mm", [
    (MILL, "x", 0.3), (MILL, "x", 20.0), (MILL, "x", 300.0),     # i_d ≈ 0 / field weakening
    (MILL, "z", -40.0),                                          # gravity helps, field weakening
    (LAB, "x", 74.27),                                           # thesis 6.7's 140 rad (electrical)
])
def test_phase_plane_ot_matches_the_nlp(preset, axis, mm):
    """Within 0.2 % (or one step) of the NLP's horizon: the goal of the fast path."""
    ax = load_machine(preset).axes[axis]
    d = mm * ax.rad_per_mm
    fast = pmsm_ocp.solve_ot(ax, d, TS)
    n_nlp = pmsm_ocp.nlp_min_steps(ax, d, TS)
    assert fast.solver == "phase-plane"
    assert abs(fast.n_steps - n_nlp) <= max(1, 0.002 * n_nlp), (fast.n_steps, n_nlp)
    tr = fast.trajectory
    assert tr.position_mm[-1] == pytest.approx(mm, abs=1e-9)
    assert np.all(np.sign(mm) * tr.omega_rad_s >= -1e-9)
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= ax.motor.I_max_a * (1 + 1e-6)
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= ax.motor.V_max_v * (1 + 1e-6)


@pytest.mark.parametrize("preset, ot_axis, oe_axis, mm, frac", [
    (MILL, "x", "y", 20.0, 0.3), (MILL, "x", "z", 150.0, 0.3), (LAB, "x", "y", 40.0, 0.6),
])
def test_linear_oe_copper_loss_matches_the_nlp(preset, ot_axis, oe_axis, mm, frac):
    """The i_d = 0 QP optimum (when no voltage limit is active) within 0.5 % of the NLP's copper
    loss, in the OT axis's horizon, and i_d stays 0."""
    m = load_machine(preset)
    a, b = m.axes[ot_axis], m.axes[oe_axis]
    n = pmsm_ocp.min_steps(a, mm * a.rad_per_mm, TS)
    d = frac * mm * b.rad_per_mm
    fast = pmsm_ocp.solve_oe(b, d, n, TS)
    ref = pmsm_ocp.nlp_solve_oe(b, d, n, TS)
    assert fast.solver.startswith("idq0")
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)
    assert np.all(fast.trajectory.current_d_a == 0.0)
    assert fast.trajectory.position_mm[-1] == pytest.approx(frac * mm, abs=1e-9)


@pytest.mark.parametrize("mm, n", [(0.01, 65), (0.016, 84)])
def test_slow_oe_of_an_axis_with_static_friction_is_polished_to_the_nlps_copper(mm, n, monkeypatch):
    """A 10-16 µm Z move of the mill in 3x its OT time: the i_d = 0 QP's DC model brakes with the
    full Coulomb torque near rest, where the PMSM model's fades out, and pays 0.9-1.1 % more copper
    than the NLP; the SCP polish brings it within 0.5 %."""
    from planner import pmsm_fast
    z = load_machine(MILL).axes["z"]
    d = mm * z.rad_per_mm
    ref = pmsm_ocp.nlp_solve_oe(z, d, n, TS)
    pmsm_fast.clear_caches()
    fast = pmsm_ocp.solve_oe(z, d, n, TS)
    assert fast.solver == "scp"
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)
    monkeypatch.setattr(pmsm_fast, "POLISH_COULOMB_SHARE", math.inf)
    pmsm_fast.clear_caches()
    unpolished = pmsm_ocp.solve_oe(z, d, n, TS)
    pmsm_fast.clear_caches()
    assert unpolished.solver.startswith("idq0")
    assert unpolished.copper_loss_j > 1.005 * ref.copper_loss_j


@pytest.mark.parametrize("axis, mm", [("x", 0.005), ("x", 0.009), ("y", -0.003)])
def test_micrometre_ot_is_the_linear_move_with_the_nlps_horizon(axis, mm):
    """Moves of a few µm (CAM programs have them: 12 of the corpus's largest went to the NLP at
    ~0.5 s each): the i_d = 0 OT with its q box a little below the hexagon's corner is certified,
    within one step of the NLP's horizon, and leaves neither limit circle."""
    ax = load_machine(MILL).axes[axis]
    d = mm * ax.rad_per_mm
    fast = pmsm_ocp.solve_ot(ax, d, TS)
    n_nlp = pmsm_ocp.nlp_min_steps(ax, d, TS)
    assert fast.solver.startswith("idq0")
    assert n_nlp <= fast.n_steps <= n_nlp + 1, (fast.n_steps, n_nlp)
    tr = fast.trajectory
    assert tr.position_mm[-1] == pytest.approx(mm, abs=1e-12)
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= ax.motor.I_max_a * (1 + 1e-6)
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= ax.motor.V_max_v * (1 + 1e-6)


def test_phase_plane_move_is_a_solution_of_the_model():
    """The held voltages of a field-weakening OT, fed to scipy's integrator (zero-order hold),
    land where the trajectory says."""
    ax = load_machine(MILL).axes["y"]
    p = params_of(ax)
    tr = pmsm_ocp.solve_ot(ax, 50.0 * ax.rad_per_mm, TS).trajectory
    vd, vq = tr.voltage_d_v, tr.voltage_v
    n = len(vd) - 1

    def f(t, x):
        k = min(int(t / TS), n - 1)
        return dq_rhs(p, x, (vd[k], vq[k]))

    ref = solve_ivp(f, (0, n * TS), [0, 0, 0, 0], rtol=1e-9, atol=1e-9, max_step=TS / 2)
    assert ref.y[3, -1] / p.pole_pairs == pytest.approx(tr.theta_rad[-1], rel=1e-4)
    k = n // 3
    assert abs(np.interp(k * TS, ref.t, ref.y[1]) - tr.current_a[k]) < 1e-3 * p.I_max_a
    assert abs(ref.y[2, -1]) / p.pole_pairs < 2.0          # at rest (rad/s, a step's braking)
    assert math.isfinite(ref.y[0, -1])


@pytest.mark.parametrize("mm", [150.0, 400.0])
def test_cruise_switch_starts_from_the_cruises_landing_and_finds_the_same_move(mm, monkeypatch):
    """A lab OT that switches in the cruise: the first guess from the cruise's own landings lands
    it, with the horizon of the search from the quasi-steady guess and of the NLP (150 mm); and
    the premise holds: a switch j steps later in the cruise lands exactly j·dθ further."""
    from planner import pmsm_phase
    ax = load_machine(LAB).axes["x"]
    p = params_of(ax)
    theta_e = mm * ax.rad_per_mm * p.pole_pairs
    fast = pmsm_phase.phase_ot(p, theta_e, 1.0, TS)
    prof = pmsm_phase._profile(p, 1.0, TS)
    k, dth, ends = prof.cruise
    for j, f in ((7, 0.3), (500, 0.9)):
        X0, _ = pmsm_phase._landing(prof, k + f, 4 * k + 2000)
        Xj, _ = pmsm_phase._landing(prof, k + j + f, 4 * k + 2000)
        assert len(Xj) == len(X0) + j
        assert Xj[-1, 3] - X0[-1, 3] == pytest.approx(j * dth, rel=1e-9)
    monkeypatch.setattr(pmsm_phase._Profile, "cruise_landing", lambda self, n: None)
    slow = pmsm_phase.phase_ot(p, theta_e, 1.0, TS)
    assert fast.n_steps == slow.n_steps
    for mv in (fast, slow):
        assert abs(mv.X[-1, 3] - theta_e) <= pmsm_phase.land_tolerance_e_rad(theta_e)
        assert abs(mv.X[-1, 2]) < 1e-2 * p.base_speed_e
    if mm < 200.0:
        n_nlp = pmsm_ocp.nlp_min_steps(ax, mm * ax.rad_per_mm, TS)
        assert abs(fast.n_steps - n_nlp) <= max(1, 0.002 * n_nlp), (fast.n_steps, n_nlp)


@pytest.mark.parametrize("mm", [30.0, 55.0, 80.0])
def test_medium_lab_ot_lands_in_few_landings_with_the_horizon_of_a_tight_search(mm, monkeypatch):
    """A lab OT that switches before the cruise: the switch search stops within its tolerance
    (1e-4 x the distance) after at most 4 landings, and the horizon is the one a search held to
    1e-3 rad finds (that one chased the landing's step-wise noise through up to 11 landings)."""
    from planner import pmsm_phase
    ax = load_machine(LAB).axes["x"]
    p = params_of(ax)
    theta_e = mm * ax.rad_per_mm * p.pole_pairs
    landings = []
    real = pmsm_phase._landing
    monkeypatch.setattr(pmsm_phase, "_landing", lambda *a: landings.append(a[1]) or real(*a))
    mv = pmsm_phase.phase_ot(p, theta_e, 1.0, TS)
    assert len(landings) <= 4
    assert abs(mv.X[-1, 3] - theta_e) <= pmsm_phase.land_tolerance_e_rad(theta_e)
    monkeypatch.setattr(pmsm_phase, "LAND_TOL_REL", 0.0)
    tight = pmsm_phase.phase_ot(p, theta_e, 1.0, TS)
    assert abs(tight.X[-1, 3] - theta_e) <= pmsm_phase.LAND_TOL_E_RAD
    assert abs(mv.n_steps - tight.n_steps) <= 1


def test_oe_riccati_budget_gives_the_same_answer():
    """The i_d = 0 OE's Riccati active set handed to the interior point after RICCATI_ITER
    iterations: the same states and inputs as after dc_riccati's full MAX_ITER, on a lab move where
    it creeps (the voltage box binds over stretches)."""
    from planner import dc_oe, dc_riccati, pmsm_linear
    ax = load_machine(LAB).axes["x"]
    p = params_of(ax)
    dc = pmsm_linear.dc_equivalent(ax, p, 1.0, p.V_max_v * (1.0 - pmsm_linear.OE_BOX_MARGIN))
    dc_riccati.STATS.reset()
    S, U, _ = dc_oe.solve_oe_states(dc, 29.6 * ax.rad_per_mm, 3647, TS, method="riccati",
                                    riccati_iter=pmsm_linear.RICCATI_ITER)
    assert dc_riccati.STATS.active_set == 0 and dc_riccati.STATS.interior == 1
    S60, U60, _ = dc_oe.solve_oe_states(dc, 29.6 * ax.rad_per_mm, 3647, TS, method="riccati")
    assert np.array_equal(S, S60) and np.array_equal(U, U60)


@pytest.mark.parametrize("preset,axis,direction", [(LAB, "x", 1.0), (LAB, "z", -1.0),
                                                   ("vmc-yaskawa-sgmsh", "z", 1.0)])
def test_oe_reach_bound_is_below_the_dc_equivalents_ot_time(preset, axis, direction):
    """pmsm_linear.beyond_reach (the i_d = 0 OE's QP skipped as infeasible) never calls a horizon
    beyond reach that the exact OT of the DC-equivalent axis (dc_ot.min_steps, its LP) meets, and
    it calls beyond reach the horizons 2 % shorter than that on long moves (where it saves the
    interior point's 0.2-0.3 s failure)."""
    from planner import dc_ot, pmsm_linear
    ax = load_machine(preset).axes[axis]
    p = params_of(ax)
    dc = pmsm_linear.dc_equivalent(ax, p, direction, p.V_max_v * (1.0 - pmsm_linear.OE_BOX_MARGIN))
    for mm in (0.05, 1.0, 20.0, 150.0, 400.0):
        theta_m = mm * ax.rad_per_mm
        t_ot = dc_ot.min_steps(dc, theta_m, TS) * TS
        assert not pmsm_linear.beyond_reach(dc, theta_m, t_ot)
        if mm >= 150.0:
            assert pmsm_linear.beyond_reach(dc, theta_m, 0.98 * t_ot)


def test_phase_plane_zoh_map_is_numbas_complex_arithmetic_bit_for_bit():
    """pmsm_phase writes the frozen-ω ZOH map z⁺ = α + β u in reals (numba's complex code was a
    second of a fresh install's compile): the same numbers, bit for bit, as numba's complex
    ``exp``, product and quotient (CPython's algorithm, which Python's own division follows) on
    states of every sign, speed zero included."""
    from numba import njit

    from planner import pmsm_phase
    from planner.pmsm_model import current_polygon, param_vector, voltage_hexagon

    @njit
    def reference(x, pv, Ts, u0, u1):
        R, L, lam = pv[0], pv[1], pv[2]
        w = x[2]
        s = complex(-R / L, -w)
        E = np.exp(s * Ts)
        beta = (E - 1.0) / (s * L)
        alpha = E * complex(x[0], x[1]) - beta * complex(0.0, w * lam)
        ustar = (complex(u0, u1) - alpha) / beta
        return alpha.real, alpha.imag, beta.real, beta.imag, ustar.real, ustar.imag

    p = params_of(load_machine("vmc-yaskawa-sgmsh").axes["x"])
    pv = param_vector(p, 1.0)
    Ai, bi = current_polygon(p)
    Av, bv = voltage_hexagon(p)
    rng = np.random.default_rng(7)
    for trial in range(200):
        x = rng.normal(size=4) * np.array([p.I_max_a, p.I_max_a, 2.0 * p.base_speed_e, 10.0])
        if trial % 10 == 0:
            x[2] = 0.0 if trial % 20 else -0.0
        # ω at mid-step as _rows takes it: the reference gets the same one
        xm = x.copy()
        xm[2] = x[2] + 0.5 * TS * pmsm_phase.derivative(x[0], x[1], x[2], 0.0, 0.0, pv, False)[2]
        u = rng.normal(size=2) * p.V_max_v
        _, _, ar, ai, br, bim = pmsm_phase._rows(x, pv, Ai, bi, Av, bv, TS)
        ref = reference(xm, pv, TS, u[0], u[1])
        got = (ar, ai, br, bim) + pmsm_phase._cdiv(u[0] - ar, u[1] - ai, br, bim)
        assert np.array_equal(np.array(got), np.array(ref)), (trial, got, ref)
    for a, b in rng.normal(size=(500, 2, 2)) * np.array([[1.0], [1e-3]]):
        want = complex(*a) / complex(*b)
        assert pmsm_phase._cdiv(a[0], a[1], b[0], b[1]) == (want.real, want.imag)


@pytest.mark.parametrize("mm, n", [(-0.1341, 2575), (-4.0241, 4975)])
def test_slow_z_oe_with_gravity_pulling_is_solved_by_the_scp(mm, n, monkeypatch):
    """0.13-4 mm down moves of the mill's Z in 0.26-0.5 s (OE axes of long XY rapids): the i_d = 0
    QP's constant Coulomb torque leaves its move off target on the nonlinear model, and the SCP's
    QPs, whose tangent of the concave Coulomb term promised braking that is not there, cycled
    until the NLP answered after ~1.5 s. With the speeds' proximal term at the move's own scale
    (pmsm_scp.prox_weights) the SCP answers, within 0.5 % of the NLP's copper loss."""
    z = load_machine(MILL).axes["z"]
    d = mm * z.rad_per_mm
    ref = pmsm_ocp.nlp_solve_oe(z, d, n, TS)
    fast = _oe_without_the_nlp(z, d, n, monkeypatch)
    assert fast.solver == "scp"
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)
    assert fast.trajectory.position_mm[-1] == pytest.approx(mm, abs=1e-9)


@pytest.mark.parametrize("preset, end, tied, n", [
    (MILL, {"x": -0.018, "y": 0.0784, "z": -0.1979}, "y", 60),
    (LAB, {"x": -28.8947, "y": 0.0, "z": -28.8932}, "z", 3161),
])
def test_oe_axis_that_ties_with_the_ot_axis_moves_time_optimally(preset, end, tied, n, monkeypatch):
    """Rapids whose OE axis needs as many steps as the OT axis (the mill's Y and Z: 60, the lab's
    X and Z: 3161): its OE in that horizon has no room; the SCP's QP is infeasible within its
    margins, and the NLP's own OT needs more steps (61, 3165), so its OE ran to IPOPT's CPU-time
    limit (or proved infeasibility) after 4-7 s and the rapid kept its G00. The axis's verified
    OT move is the OE answer, and the rapid is planned without the NLP."""
    from planner import pmsm_fast
    from planner.rapid import clear_cache, plan_rapid
    m = load_machine(preset)
    ax = m.axes[tied]
    d = end[tied] * ax.rad_per_mm
    assert pmsm_ocp.nlp_min_steps(ax, d, TS) >= n          # no move of the NLP's is faster
    pmsm_fast.clear_caches()
    clear_cache()
    monkeypatch.setattr(pmsm_ocp, "nlp_solve_oe", _no_nlp)
    monkeypatch.setattr(pmsm_ocp, "nlp_min_steps", _no_nlp)
    assert pmsm_ocp.min_steps(ax, d, TS) == n
    plan = plan_rapid(m, {a: 0.0 for a in end}, end)
    pmsm_fast.clear_caches()
    clear_cache()
    assert plan.roles[tied] == "OE"
    assert plan.duration_s == pytest.approx(n * TS)
    tr = plan.trajectories[tied]
    assert tr.position_mm[-1] == pytest.approx(end[tied], abs=1e-9)
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= ax.motor.I_max_a * (1 + 1e-6)
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= ax.motor.V_max_v * (1 + 1e-6)


def test_slow_z_polish_whose_speed_dips_below_zero_at_an_end_is_used():
    """A 1.3 µm up move of the mill's Z in 21 ms: the SCP's polish converges, but its re-simulated
    speed dips to -1.4e-4 rad/s (electrical) in the last step, which a bound on the speed (-1e-7 x
    base speed) refused, leaving the i_d = 0 move at 0.9 % more copper than the NLP's. The
    motion's reversal is what matters (planner.rapid checks it at 1e-6 mm): it is far below that,
    the polish is used, within 0.5 % of the NLP, and the path is monotone."""
    mm, n = 0.0013, 214
    from planner import pmsm_fast
    z = load_machine(MILL).axes["z"]
    d = mm * z.rad_per_mm
    ref = pmsm_ocp.nlp_solve_oe(z, d, n, TS)
    pmsm_fast.clear_caches()
    fast = pmsm_ocp.solve_oe(z, d, n, TS)
    pmsm_fast.clear_caches()
    assert fast.solver == "scp"
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)
    pos = fast.trajectory.position_mm
    assert np.max(np.maximum.accumulate(pos) - pos) <= 1e-6
    assert pos[-1] == pytest.approx(mm, abs=1e-9)


def test_long_lab_z_oe_below_the_speed_scale_stays_with_the_scp(monkeypatch):
    """A 252 mm lab Z OE in 1.33 s peaks below the state scale's speed but far above the Coulomb
    smoothing: its speeds are not held stiffly (pmsm_scp.SLOW_PEAK_EPS), and the SCP answers
    without the NLP (held so, it did not converge in MAX_ITER QPs), within 0.5 % of its copper."""
    z = load_machine(LAB).axes["z"]
    d = 252.2839 * z.rad_per_mm
    ref = pmsm_ocp.nlp_solve_oe(z, d, 13327, TS)
    fast = _oe_without_the_nlp(z, d, 13327, monkeypatch)
    assert fast.solver == "scp"
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)


@pytest.mark.parametrize("mm, n", [(0.1568, 787), (1.1884, 1835)])
def test_slow_z_up_polish_converges_within_the_copper_goal(mm, n, monkeypatch):
    """0.16-1.19 mm up moves of the mill's Z in 0.08-0.18 s (OE axes of the bench's XY rapids):
    the i_d = 0 move is 0.7-1.0 % above the NLP's copper. The SCP, its speeds held at the move's
    scale, crept (the trust region's ratio of actual to predicted decrease ~0.5), stopped on the
    cost's small change with defects fine at base speed's scale but not at the move's, and its
    re-simulation overshot and crept back; now a restoration step closes the defects, a dip of
    the speed between block ends pulls those ends' ω >= 0 rows up, and the polish is used,
    within 0.5 % of the NLP, monotone and on target."""
    z = load_machine(MILL).axes["z"]
    d = mm * z.rad_per_mm
    ref = pmsm_ocp.nlp_solve_oe(z, d, n, TS)
    fast = _oe_without_the_nlp(z, d, n, monkeypatch)
    assert fast.solver == "scp"
    assert fast.copper_loss_j <= 1.005 * ref.copper_loss_j
    pos = fast.trajectory.position_mm
    assert np.max(np.maximum.accumulate(pos) - pos) <= 1e-6
    assert pos[-1] == pytest.approx(mm, abs=1e-9)


def test_slow_z_up_move_that_the_nlp_does_not_solve_is_the_scps(monkeypatch):
    """Mill seed 18's rapid 155: its Z OE, 1.95 mm up in 5033 steps, where the SCP crept and the
    NLP stops at its iteration limit (after ~4 s; the rapid kept its G00; the i_d = 0 move is off
    target on the nonlinear model). The SCP answers (no oracle: the NLP has none), within the
    limits, monotone, on target."""
    mm, n = 1.9517, 5033
    z = load_machine(MILL).axes["z"]
    d = mm * z.rad_per_mm
    fast = _oe_without_the_nlp(z, d, n, monkeypatch)
    assert fast.solver == "scp"
    tr = fast.trajectory
    assert np.max(np.maximum.accumulate(tr.position_mm) - tr.position_mm) <= 1e-6
    assert tr.position_mm[-1] == pytest.approx(mm, abs=1e-9)
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= z.motor.I_max_a * (1 + 1e-6)
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= z.motor.V_max_v * (1 + 1e-6)


def _no_nlp(*a, **k):
    raise AssertionError("the NLP was asked")


def _oe_without_the_nlp(axis, d_rad, n, monkeypatch):
    """The fast paths' OE of ``axis`` over ``d_rad`` in ``n`` steps, from fresh caches, with the
    NLP forbidden for the rest of the test."""
    from planner import pmsm_fast
    pmsm_fast.clear_caches()
    monkeypatch.setattr(pmsm_ocp, "nlp_solve_oe", _no_nlp)
    fast = pmsm_ocp.solve_oe(axis, d_rad, n, TS)
    pmsm_fast.clear_caches()
    return fast
