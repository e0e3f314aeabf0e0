"""PMSM axes (thesis chapter 6): model and limits against closed forms and scipy, OT/OE against the
thesis's published numbers (6.5, 6.7 / Table 6.4), re-simulation against an independent integrator.

Electrical vs mechanical: the thesis states targets in electrical rad; the solvers take the
mechanical shaft angle (electrical = mechanical · p/2, p = 6 here)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planner import load_machine
from planner.rapid import PlanRejected
from planner.machine import Axis, PMSMMotor
from planner.pmsm_model import (current_polygon, dq_rhs, params_of, simulate_foh, simulate_zoh,
                                voltage_hexagon)

pmsm_ocp = pytest.importorskip("planner.pmsm_ocp")

TS = 1e-4
PP = 3.0          # pole pairs of both thesis machines


def notional(**kw) -> Axis:
    base = load_machine("thesis-pmsm-notional").axes["x"]
    return dataclasses.replace(base, motor=dataclasses.replace(base.motor, **kw))


def lab(**kw) -> Axis:
    base = load_machine("thesis-pmsm-lab").axes["x"]
    return dataclasses.replace(base, motor=dataclasses.replace(base.motor, **kw))


# --- model and limits -----------------------------------------------------------------------------

def test_presets_load_and_carry_the_thesis_tables():
    n = load_machine("thesis-pmsm-notional").axes["y"].motor
    assert (n.R_ohm, n.L_h, n.lambda_v_s_rad, n.poles, n.J_kg_m2, n.I_max_a, n.V_dc_v, n.id_min) == \
        (0.7, 4.3e-2, 0.356, 6, 4.3e-3, 5.0, 250.0, -2.5)
    l = load_machine("thesis-pmsm-lab").axes["z"].motor
    assert (l.R_ohm, l.L_h, l.J_kg_m2, l.B_n_m_s_rad) == (0.86, 6.65e-3, 0.011, 4.65e-4)
    mill = load_machine("vmc-yaskawa-sgmsh")
    assert {a.motor.kind for a in mill.axes.values()} == {"pmsm"}
    assert mill.axes["z"].gravity_torque_n_m > 0


def test_base_speed_and_omega_idmin_match_thesis_6_7():
    p = params_of(lab())
    assert p.base_speed_e == pytest.approx(404, abs=1)        # Table 6.4: G00 peak 404 rad/s
    assert p.omega_idmin_e == pytest.approx(424, abs=1)       # 6.7: "ω_idmin = 424 rad/s"


def test_polygon_and_hexagon_touch_the_circles_where_the_thesis_says():
    p = params_of(notional())
    A, b = current_polygon(p)
    I, idm = p.I_max_a, p.id_min_a
    for pt in ([0.0, I], [0.0, -I], [idm, I * math.sqrt(1 - (idm / I) ** 2)]):
        assert np.max(A @ pt - b) == pytest.approx(0.0, abs=1e-12)     # on the boundary
        assert math.hypot(*pt) == pytest.approx(I)                      # and on the circle
    A, b = voltage_hexagon(p)
    V, vdm = p.V_max_v, p.vd_min_v
    for pt in ([0.0, V], [vdm, math.sqrt(V * V - vdm * vdm)], [-vdm, -math.sqrt(V * V - vdm * vdm)]):
        assert np.max(A @ pt - b) == pytest.approx(0.0, abs=1e-9)
        assert math.hypot(*pt) == pytest.approx(V)
    # every hexagon vertex lies inside the circle (the hexagon is a safe inner approximation)
    for ang in np.linspace(0, 2 * np.pi, 721):
        v = 1.001 * V * np.array([math.cos(ang), math.sin(ang)])
        assert np.max(A @ v - b) > 0


def test_dq_steady_state_and_torque():
    p = params_of(lab())
    w, iq = 300.0, 2.0
    vd = -w * p.L_h * iq
    vq = p.R_ohm * iq + w * p.lambda_v_s_rad
    did, diq, dw, dth = dq_rhs(p, (0.0, iq, w, 0.0), (vd, vq))
    assert did == pytest.approx(0.0, abs=1e-12) and diq == pytest.approx(0.0, abs=1e-12)
    # J dω_m/dt = (3/2)(p/2)λ i_q - B ω_m, electrical ω = (p/2) ω_m
    expect = PP * (1.5 * PP * p.lambda_v_s_rad * iq - p.B_n_m_s_rad * w / PP) / p.J_kg_m2
    assert dw == pytest.approx(expect, rel=1e-12) and dth == w


def test_rk4_simulation_matches_scipy():
    p = params_of(load_machine("vmc-yaskawa-sgmsh").axes["z"])
    rng = np.random.default_rng(1)
    n = 200
    vd = rng.uniform(-40, 40, n + 1)
    vq = rng.uniform(0, 140, n + 1)
    X = simulate_foh(p, [0.0, 1.0, 10.0, 0.0], vd, vq, TS, 4)

    def f(t, x):
        k = min(int(t / TS), n - 1)
        a = t / TS - k
        u = (vd[k] + (vd[k + 1] - vd[k]) * a, vq[k] + (vq[k + 1] - vq[k]) * a)
        return dq_rhs(p, x, u)

    ref = solve_ivp(f, (0, n * TS), [0.0, 1.0, 10.0, 0.0], rtol=1e-10, atol=1e-10, max_step=TS / 4)
    np.testing.assert_allclose(X[-1], ref.y[:, -1], rtol=1e-6, atol=1e-6)
    Z = simulate_zoh(p, [0.0, 1.0, 10.0, 0.0], vd[:-1], vq[:-1], TS, 4)
    assert Z.shape == (n + 1, 4)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_copper_loss_of_a_simulation_matches_scipy_quadrature(hold):
    """The copper loss the solvers report, (3/2) R ∫(i_d² + i_q²) dt over the RK4 substeps,
    against scipy integrating i² as a fifth state; the Ts samples' trapezoid misses the current
    inside a held step (here by more than the substeps' error)."""
    p = params_of(load_machine("vmc-yaskawa-sgmsh").axes["z"])
    rng = np.random.default_rng(2)
    n = 200
    vd = rng.uniform(-40, 40, n + 1)
    vq = rng.uniform(0, 140, n + 1)
    x0 = [0.0, 1.0, 10.0, 0.0]
    if hold == "zoh":
        X, copper = simulate_zoh(p, x0, vd[:-1], vq[:-1], TS, 4, copper=True)
    else:
        X, copper = simulate_foh(p, x0, vd, vq, TS, 4, copper=True)

    def f(t, x):
        k = min(int(t / TS), n - 1)
        a = 0.0 if hold == "zoh" else t / TS - k
        u = (vd[k] + (vd[k + 1] - vd[k]) * a, vq[k] + (vq[k + 1] - vq[k]) * a)
        return [*dq_rhs(p, x[:4], u), x[0] ** 2 + x[1] ** 2]

    ref = solve_ivp(f, (0, n * TS), [*x0, 0.0], rtol=1e-10, atol=1e-10, max_step=TS / 8,
                    t_eval=np.arange(n + 1) * TS)
    exact = 1.5 * p.R_ohm * ref.y[4, -1]
    assert copper == pytest.approx(exact, rel=1e-4)
    samples = 1.5 * p.R_ohm * np.trapezoid(ref.y[0] ** 2 + ref.y[1] ** 2, dx=TS)
    assert abs(samples / exact - 1.0) > 10 * abs(copper / exact - 1.0)


# --- thesis 6.5: notional machine, OT to 100 rad (electrical) ---------------------------------------

@pytest.mark.parametrize("kw, thesis_s", [
    ({}, 0.2825),                                  # polygon limits, field weakening
    ({"field_weakening": False}, 0.3212),          # i_d = 0
    ({"constraints": "circle"}, 0.276),            # nonlinear limits (thesis: at Ts = 1e-3 s)
])
def test_notional_ot_times_reproduce_thesis_6_5(kw, thesis_s):
    T = pmsm_ocp.ot_time_s(notional(**kw), 100.0 / PP)
    assert T == pytest.approx(thesis_s, rel=5e-3)


def test_notional_ot_trajectory_ends_on_target_within_limits():
    ax = notional()
    sol = pmsm_ocp.nlp_solve_ot(ax, 100.0 / PP, TS)
    tr = sol.trajectory
    assert sol.role == "OT" and sol.n_steps * TS == pytest.approx(0.2825, rel=5e-3)
    assert tr.samples == sol.n_steps + 1
    assert tr.theta_rad[-1] == pytest.approx(100.0 / PP, abs=1e-9)
    assert tr.position_mm[-1] == pytest.approx(100.0 / PP / (2 * math.pi) * 10.0, abs=1e-9)
    assert abs(tr.omega_rad_s[-1]) < 1e-9 and np.all(tr.omega_rad_s >= -1e-3)
    i = np.hypot(tr.current_a, tr.current_d_a)
    assert i.max() <= 5.0 * 1.005
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= 250 / math.sqrt(3) * (1 + 1e-6)
    assert tr.current_d_a.min() < -2.0        # field weakening used (i_d down to ~ -2.5 A)
    # copper loss convention: (3/2) R ∫ (i_d² + i_q²) dt (over the re-simulation's substeps: the
    # NLP's current is smooth, so the samples' trapezoid agrees closely)
    loss = 1.5 * 0.7 * np.trapezoid(tr.current_a ** 2 + tr.current_d_a ** 2, dx=TS)
    assert sol.copper_loss_j == pytest.approx(loss, rel=1e-4)


def test_trajectory_is_consistent_with_an_independent_simulation():
    """Feed the returned dq voltages (linear between samples) to scipy's integrator: it must land
    on the returned angle and currents (the trajectory is a solution of the model, not a sketch)."""
    ax = notional()
    tr = pmsm_ocp.nlp_solve_ot(ax, 100.0 / PP, TS).trajectory      # voltages linear in between
    p = params_of(ax)
    vd, vq = tr.voltage_d_v, tr.voltage_v
    n = len(vd) - 1

    def f(t, x):
        k = min(int(t / TS), n - 1)
        a = t / TS - k
        return dq_rhs(p, x, (vd[k] + (vd[k + 1] - vd[k]) * a, vq[k] + (vq[k + 1] - vq[k]) * a))

    ref = solve_ivp(f, (0, n * TS), [0, 0, 0, 0], rtol=1e-8, atol=1e-8, max_step=TS)
    assert ref.y[3, -1] / PP == pytest.approx(tr.theta_rad[-1], rel=2e-3)
    k = n // 3
    t_k = ref.t.searchsorted(k * TS)
    assert abs(ref.y[1, t_k] - tr.current_a[k]) < 0.05


# --- thesis 6.7 / Table 6.4: lab machine --------------------------------------------------------

def test_lab_ot_reproduces_table_6_4_and_oe_saves_energy():
    ax = lab()
    ot = pmsm_ocp.solve_ot(ax, 140.0 / PP, TS)
    assert ot.n_steps * TS == pytest.approx(0.525, rel=5e-3)            # thesis: t_f = 0.525 s
    assert ot.trajectory.omega_rad_s.max() * PP == pytest.approx(426, rel=5e-3)   # 426 rad/s

    oe = pmsm_ocp.solve_oe(ax, 98.0 / PP, ot.n_steps, TS)
    tr = oe.trajectory
    assert oe.role == "OE" and tr.samples == ot.n_steps + 1
    assert tr.theta_rad[-1] == pytest.approx(98.0 / PP, abs=1e-9)
    assert abs(tr.omega_rad_s[-1]) < 1e-9 and abs(tr.current_a[-1]) < 0.05
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= 5.0 * 1.005

    # less copper loss than an OT to 98 rad ...
    ot98 = pmsm_ocp.solve_ot(ax, 98.0 / PP, TS)
    assert oe.copper_loss_j < ot98.copper_loss_j
    # ... and than the conventional trapezoid (i_d = 0) over the same distance and time: the
    # symmetric trapezoid with a third of the time accelerating, a third cruising (closed form)
    T = ot.n_steps * TS
    th_m = 98.0 / PP
    w_c = th_m / (2 * T / 3)               # cruise speed, mechanical
    acc = w_c / (T / 3)
    t = np.linspace(0, T, 30001)
    w = np.interp(t, [0, T / 3, 2 * T / 3, T], [0, w_c, w_c, 0])
    alpha = np.where(t < T / 3, acc, np.where(t > 2 * T / 3, -acc, 0.0))
    kt = 1.5 * PP * 0.356
    iq = (0.011 * alpha + 4.65e-4 * w) / kt
    trap_loss = 1.5 * 0.86 * np.trapezoid(iq ** 2, t)
    assert oe.copper_loss_j < trap_loss


def test_lab_ot_without_field_weakening_matches_the_thesis_g00_time():
    """Table 6.4: with i_d = 0 the move takes 0.532 s. That figure is the thesis's G00 trapezoid
    (full-current acceleration to ω_b, closed form below); the OT with i_d = 0 lands on the same
    time: ω_b is where full current meets the voltage limit, so i_d = 0 leaves nothing to gain
    (the trapezoid neglects R at ω_b and so is itself marginally infeasible)."""
    T = pmsm_ocp.ot_time_s(lab(field_weakening=False), 140.0 / PP)
    assert T == pytest.approx(0.532, rel=5e-3)
    p = params_of(lab())
    a = p.accel_per_a_e * p.I_max_a
    trapezoid = 140.0 / p.base_speed_e + p.base_speed_e / a          # closed form, 0.5315 s
    assert trapezoid == pytest.approx(0.532, rel=2e-3)
    assert T == pytest.approx(trapezoid, rel=2e-3)
    assert T > pmsm_ocp.ot_time_s(lab(), 140.0 / PP)                  # field weakening helps


# --- symmetry, gravity, silence --------------------------------------------------------------------

def test_negative_moves_mirror_positive_ones():
    ax = lab()
    a = pmsm_ocp.solve_ot(ax, 20.0, TS)
    b = pmsm_ocp.solve_ot(ax, -20.0, TS)
    assert a.n_steps == b.n_steps
    np.testing.assert_allclose(b.trajectory.theta_rad, -a.trajectory.theta_rad, atol=1e-3)
    np.testing.assert_allclose(b.trajectory.current_a, -a.trajectory.current_a, atol=1e-3)
    np.testing.assert_allclose(b.trajectory.current_d_a, a.trajectory.current_d_a, atol=1e-3)


def test_vertical_axis_holds_against_gravity_up_and_down(capfd):
    z = load_machine("vmc-yaskawa-sgmsh").axes["z"]
    p = params_of(z)
    hold = z.gravity_torque_n_m / p.torque_per_a
    up = pmsm_ocp.solve_ot(z, 30.0 * z.rad_per_mm, TS)
    down = pmsm_ocp.solve_ot(z, -30.0 * z.rad_per_mm, TS)
    for s, sign in ((up, 1), (down, -1)):
        tr = s.trajectory
        assert tr.current_a[0] == pytest.approx(hold, abs=1e-9)
        assert tr.current_a[-1] == pytest.approx(hold, rel=0.02)
        assert tr.position_mm[-1] == pytest.approx(sign * 30.0, abs=1e-9)
        assert np.all(sign * tr.omega_rad_s >= -1e-3)
    # gravity helps the way down: no slower than up
    assert down.n_steps <= up.n_steps
    # building and solving this axis's NLPs printed nothing (IPOPT is silenced)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_ipopt_output_is_shown_when_asked_for(capfd, monkeypatch):
    monkeypatch.setenv("OFFCUT_IPOPT_PRINT_LEVEL", "5")
    for cache in ("_PROBLEMS", "_OT_CACHE", "_FINE_CACHE"):
        monkeypatch.setattr(pmsm_ocp, cache, {})
    pmsm_ocp.nlp_solve_ot(lab(), 7.0, TS)
    out, _ = capfd.readouterr()
    assert "EXIT: Optimal Solution Found." in out and "iter" in out


def test_zero_move_and_oe_in_too_short_a_time():
    ax = lab()
    assert pmsm_ocp.min_steps(ax, 0.0, TS) == 0
    still = pmsm_ocp.solve_oe(ax, 0.0, 50, TS)
    assert still.trajectory.samples == 51 and np.all(still.trajectory.theta_rad == 0)
    n = pmsm_ocp.min_steps(ax, 10.0, TS)
    from planner.rapid import PlanRejected
    with pytest.raises(PlanRejected):
        pmsm_ocp.solve_oe(ax, 10.0, n // 2, TS)


# --- long moves ------------------------------------------------------------------------------------

def test_a_long_move_gets_a_finer_grid_and_stays_within_its_bounds():
    """60 revolutions (2.8 s) on the lab axis: RK4 on the 96-interval grid would turn the dq frame
    by ~2.9 rad per substep (it diverged: NaN); the grid doubles instead. The OT time lies between
    the unlimited-speed bound 2·sqrt(θ/a) and the trapezoid at ω_b with i_d = 0 (field weakening
    only shortens it), and the trajectory keeps the current circle."""
    ax = lab()
    p = params_of(ax)
    theta_m = 600.0 * ax.rad_per_mm
    assert pmsm_ocp.intervals_for(p, theta_m * p.pole_pairs, 2.8) > pmsm_ocp.M_INTERVALS
    ot = pmsm_ocp.solve_ot(ax, theta_m, TS)
    T = ot.n_steps * TS
    a = p.accel_per_a_e * p.I_max_a
    theta_e = theta_m * p.pole_pairs
    assert 2.0 * math.sqrt(theta_e / a) < T < theta_e / p.base_speed_e + p.base_speed_e / a
    tr = ot.trajectory
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= p.I_max_a * (1 + 1e-6)
    assert tr.theta_rad[-1] == pytest.approx(theta_m, abs=1e-9)


def test_a_move_too_long_for_the_grid_is_rejected_with_its_reason():
    ax = lab()
    with pytest.raises(PlanRejected, match="longer than the planner's grid resolves"):
        pmsm_ocp.nlp_solve_ot(ax, 5000.0 * ax.rad_per_mm, TS)      # 500 revolutions, ~24 s


@pytest.mark.parametrize("preset", ["thesis-pmsm-lab", "thesis-pmsm-notional", "vmc-yaskawa-sgmsh"])
def test_estimate_ranks_within_its_declared_error_of_the_ot(preset):
    """plan_rapid searches every axis whose estimate is within ESTIMATE_REL_ERROR of the slowest:
    the estimate must lie in [1 - that, 1] x the OT's steps (the NLP), short and long moves."""
    ax = load_machine(preset).axes["z" if preset.startswith("vmc") else "x"]
    for d_mm in (2.0, 50.0, 400.0):
        rad = d_mm * ax.rad_per_mm
        est = pmsm_ocp.estimate_steps(ax, rad, TS)
        n = pmsm_ocp.min_steps(ax, rad, TS)
        assert n * (1 - pmsm_ocp.ESTIMATE_REL_ERROR) <= est <= n + 1, (d_mm, est, n)
