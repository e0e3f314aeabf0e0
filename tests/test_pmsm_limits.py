"""PMSM field-weakening OE (planner.pmsm_scp), the speed and acceleration limits (the motor's
maximum speed, the configured rapid_mm_min / accel_mm_s2) and history-independent answers.

References: the NLP (planner.pmsm_ocp.nlp_*, IPOPT on its own discretisation, with the speed limit
as a row) for copper loss and OT time; closed form (distance / speed limit) for the capped OT;
the data sheet's 5000 rpm for the SGMSH presets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner import load_machine, pmsm_fast
from planner.errors import PlanRejected
from planner.pmsm_model import params_of
from planner.conventional import rapid_trajectories
from planner.rapid import check_plan, clear_cache, plan_rapid

pmsm_ocp = pytest.importorskip("planner.pmsm_ocp")

TS = 1e-4
MILL = "vmc-yaskawa-sgmsh"


def _fresh():
    clear_cache()
    pmsm_fast.clear_caches()
    pmsm_ocp.clear_solution_caches()


def test_field_weakening_oe_matches_the_nlp():
    """y over 70 % of an x move's 100 mm in x's horizon: the i_d = 0 optimum runs into the
    hexagon at speed, so the OE needs field weakening. The SCP answer uses i_d < 0, passes the
    re-simulation check and has the NLP's copper loss within 0.5 %."""
    m = load_machine(MILL)
    a, b = m.axes["x"], m.axes["y"]
    n = pmsm_ocp.min_steps(a, 100.0 * a.rad_per_mm, TS)
    d = 0.7 * 100.0 * b.rad_per_mm
    fast = pmsm_ocp.solve_oe(b, d, n, TS)
    ref = pmsm_ocp.nlp_solve_oe(b, d, n, TS)
    assert fast.solver == "scp"
    assert fast.trajectory.current_d_a.min() < -0.01 * b.motor.I_max_a      # field weakening
    assert fast.copper_loss_j == pytest.approx(ref.copper_loss_j, rel=5e-3)
    assert fast.trajectory.position_mm[-1] == pytest.approx(70.0, abs=1e-9)
    tr = fast.trajectory
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= b.motor.I_max_a * (1 + 1e-6)
    assert np.hypot(tr.voltage_v, tr.voltage_d_v).max() <= b.motor.V_max_v * (1 + 1e-6)


@pytest.mark.parametrize("preset, axis, mm, slack", [
    ("thesis-pmsm-lab", "x", 108.85, 1.041),     # 7061 steps: beyond the old 4000-step cap
    ("vmc-yaskawa-sgmsh", "z", -242.77, 1.074),  # the current bulged out between block ends
])
def test_long_field_weakening_oe_is_the_scp_and_matches_the_nlp(preset, axis, mm, slack):
    """Long OE moves a few % above the axis's own OT time need field weakening: the SCP answers
    (the NLP fell back on both, at 1-7 s), its current stays inside the circle at every sample, and
    its copper loss is at most the NLP's + 0.5 % (on the mill's z it is 0.5 % below: the NLP's
    coarse intervals leave some on the table; more than 2 % below would mean another problem)."""
    _fresh()
    ax = load_machine(preset).axes[axis]
    d = mm * ax.rad_per_mm
    n = round(slack * pmsm_ocp.min_steps(ax, d, TS))
    fast = pmsm_ocp.solve_oe(ax, d, n, TS)
    ref = pmsm_ocp.nlp_solve_oe(ax, d, n, TS)
    assert fast.solver == "scp"
    tr = fast.trajectory
    assert np.hypot(tr.current_a, tr.current_d_a).max() <= ax.motor.I_max_a * (1 + 1e-6)
    assert tr.position_mm[-1] == pytest.approx(mm, abs=1e-9)
    assert 0.98 * ref.copper_loss_j <= fast.copper_loss_j <= 1.005 * ref.copper_loss_j


def test_sgmsh_presets_carry_the_data_sheet_maximum_speed():
    for name in (MILL, "vmc-yaskawa-sgmsh-4axis"):
        for ax in load_machine(name).axes.values():
            assert ax.motor.max_speed_rpm == 5000.0


def test_the_rotary_axis_of_the_4axis_mill_stays_below_5000_rpm():
    """X 100 mm + A 90°: A (4° per motor revolution) is the OT axis; without the limit its motor
    would run past 5000 rpm (field weakening goes far beyond base speed)."""
    m = load_machine("vmc-yaskawa-sgmsh-4axis")
    start = {k: 0.0 for k in m.axes}
    plan = plan_rapid(m, start, {**start, "x": 100.0, "a": 90.0})
    rpm = {k: np.abs(tr.omega_rad_s).max() * 60 / (2 * math.pi) for k, tr in plan.trajectories.items()}
    assert plan.roles["a"] == "OT"
    assert 4900.0 < rpm["a"] <= 5000.0 * (1 + 1e-6)
    assert rpm["x"] <= 5000.0 * (1 + 1e-6)
    # without the limit the same axis turns faster: the limit is what holds it
    free = dataclasses.replace(m.axes["a"], motor=dataclasses.replace(m.axes["a"].motor,
                                                                      max_speed_rpm=None))
    ot = pmsm_ocp.solve_ot(free, 90.0 * free.rad_per_mm, TS)
    assert np.abs(ot.trajectory.omega_rad_s).max() * 60 / (2 * math.pi) > 5500.0


def test_check_plan_rejects_a_motor_above_its_maximum_speed():
    m = load_machine(MILL)
    start = {k: 0.0 for k in m.axes}
    plan = plan_rapid(m, start, {**start, "x": 200.0})
    rated = dataclasses.replace(m.axes["x"].motor, max_speed_rpm=4000.0)
    slower = dataclasses.replace(m, axes={**m.axes, "x": dataclasses.replace(m.axes["x"], motor=rated)})
    _, conv = rapid_trajectories(slower, start, {**start, "x": 200.0})
    with pytest.raises(PlanRejected, match="above its maximum 4000 rpm"):
        check_plan(slower, plan, conv)


def test_the_executable_g00_keeps_below_the_motor_maximum_speed():
    """With a data-sheet maximum below the speed the voltage allows (1500 rpm against ~1945 rpm on
    the mill's X), the G00 cruises at the maximum: the simulated shaft speed peaks at 1500 rpm (to
    the ZOH move's smoothing), not above, and the rapid takes as long as closed form says it must
    at least (distance / top speed)."""
    m = load_machine(MILL)
    start = {k: 0.0 for k in m.axes}
    rated = dataclasses.replace(m.axes["x"].motor, max_speed_rpm=1500.0)
    slower = dataclasses.replace(m, axes={**m.axes, "x": dataclasses.replace(m.axes["x"], motor=rated)})
    T, conv = rapid_trajectories(slower, start, {**start, "x": 200.0})
    top = np.abs(conv["x"].omega_rad_s).max() * 30.0 / math.pi
    assert 1490.0 < top <= 1500.0 * (1 + 1e-6)
    assert T > 200.0 * slower.axes["x"].rad_per_mm / (1500.0 * math.pi / 30.0)
    _, free = rapid_trajectories(m, start, {**start, "x": 200.0})
    assert np.abs(free["x"].omega_rad_s).max() * 30.0 / math.pi > 1900.0   # the limit holds it


def test_capped_phase_plane_ot_matches_the_nlp_with_the_speed_row():
    """At the 5000 rpm limit the constructed OT (a cruise at the limit) within 0.2 % of the NLP,
    whose speed row carries the same limit, and no faster than closed form allows."""
    ax = load_machine(MILL).axes["x"]
    d = 300.0 * ax.rad_per_mm
    fast = pmsm_ocp.solve_ot(ax, d, TS)
    n_nlp = pmsm_ocp.nlp_min_steps(ax, d, TS)
    assert fast.solver == "phase-plane"
    assert abs(fast.n_steps - n_nlp) <= 0.002 * n_nlp
    w_cap = 5000.0 * 2 * math.pi / 60
    assert fast.n_steps * TS > d / w_cap
    assert np.abs(fast.trajectory.omega_rad_s).max() <= w_cap * (1 + 1e-6)


@pytest.mark.parametrize("role", ["OT", "OE"])
def test_configured_axis_limits_hold_in_ot_and_oe(role):
    """rapid_mm_min = 15 m/min and accel_mm_s2 = 3000 on y (motor: ~50 m/min, ~20 m/s²): both
    limits bind and hold at every sample of the fast answer."""
    m = load_machine(MILL)
    y = dataclasses.replace(m.axes["y"], rapid_mm_min=15000.0, accel_mm_s2=3000.0)
    d_mm = 120.0
    if role == "OT":
        sol = pmsm_ocp.solve_ot(y, d_mm * y.rad_per_mm, TS)
        assert sol.solver == "phase-plane"
        # closed-form lower bound of a trapezoid at the two limits
        v, a = 15000.0 / 60, 3000.0
        assert sol.n_steps * TS >= d_mm / v + v / a
    else:
        d_mm = 40.0
        n = pmsm_ocp.min_steps(y, d_mm * y.rad_per_mm, TS) + 500
        sol = pmsm_ocp.solve_oe(y, 0.9 * d_mm * y.rad_per_mm, n, TS)
        assert sol.solver in ("scp",) or sol.solver.startswith("idq0")
    tr = sol.trajectory
    assert np.abs(tr.speed_mm_s).max() <= 250.0 * (1 + 1e-6)
    # the acceleration as the trajectory records it (planner.rapid.check_plan checks the same)
    assert np.abs(tr.alpha_rad_s2).max() / y.rad_per_mm <= 3000.0 * (1 + 1e-6)
    assert np.abs(tr.speed_mm_s).max() > 0.98 * 250.0 or role == "OE"


def test_an_answer_does_not_depend_on_what_was_solved_before():
    """The same rapid planned in a fresh process state and after other rapids (the caches
    cleared in between: nothing but warm state could carry over) gives bit-identical
    trajectories, for the fast paths and for the NLP."""
    m = load_machine(MILL)
    start = {k: 0.0 for k in m.axes}
    target = {**start, "x": 80.0, "y": 55.0, "z": -20.0}
    _fresh()
    first = plan_rapid(m, start, target)
    for other in ({"x": 81.0, "y": 55.5}, {"x": -30.0, "z": 10.0}, {"y": 200.0, "x": 140.0}):
        plan_rapid(m, start, {**start, **other})
    _fresh()
    again = plan_rapid(m, start, target)
    for k in first.trajectories:
        for f in ("position_mm", "current_a", "current_d_a", "voltage_v"):
            assert np.array_equal(getattr(first.trajectories[k], f),
                                  getattr(again.trajectories[k], f)), (k, f)
    # the NLP: an OE solved cold, then after neighbours
    y = m.axes["y"]
    n = pmsm_ocp.min_steps(m.axes["x"], 40.0 * m.axes["x"].rad_per_mm, TS)
    pmsm_ocp.clear_solution_caches()
    a = pmsm_ocp.nlp_solve_oe(y, 20.0 * y.rad_per_mm, n, TS)
    pmsm_ocp.nlp_solve_oe(y, 21.0 * y.rad_per_mm, n, TS)
    pmsm_ocp.clear_solution_caches()
    b = pmsm_ocp.nlp_solve_oe(y, 20.0 * y.rad_per_mm, n, TS)
    assert np.array_equal(a.trajectory.current_a, b.trajectory.current_a)
    assert a.copper_loss_j == b.copper_loss_j


def test_scp_stopping_rule_costs_no_copper(monkeypatch):
    """The SCP stops once a QP changes the copper loss by less than COST_TOL_REL (the first one
    against the start's own cost): the answer of the field-weakening case above is within that of
    the one iterated to a 1e-6 cost change, and both pass the re-simulation check."""
    from planner import pmsm_scp
    m = load_machine(MILL)
    a, b = m.axes["x"], m.axes["y"]
    n = pmsm_ocp.min_steps(a, 100.0 * a.rad_per_mm, TS)
    d = 0.7 * 100.0 * b.rad_per_mm
    tol = pmsm_scp.COST_TOL_REL
    _fresh()
    fast = pmsm_ocp.solve_oe(b, d, n, TS)
    _fresh()
    monkeypatch.setattr(pmsm_scp, "COST_TOL_REL", 1e-6)
    tight = pmsm_ocp.solve_oe(b, d, n, TS)
    _fresh()
    assert fast.solver == tight.solver == "scp"
    assert abs(fast.copper_loss_j / tight.copper_loss_j - 1.0) <= tol


def test_scp_shooting_pass_and_its_jacobians():
    """pmsm_scp._shoot (the defects of a candidate) is planner.pmsm_model.simulate_zoh's RK4 over
    each block, bit for bit; _linearise's A_k, B_k are its derivatives (central differences)."""
    from planner import pmsm_scp
    from planner.pmsm_model import param_vector, simulate_zoh
    p = params_of(load_machine("thesis-pmsm-lab").axes["x"])
    pv = param_vector(p, 1.0)
    rng = np.random.default_rng(3)
    steps = rng.integers(1, 20, size=50).astype(np.int64)
    X = rng.normal(size=(51, 4)) * np.array([2.0, 2.0, 300.0, 10.0])
    U = rng.normal(size=(50, 2)) * 30.0
    F = pmsm_scp._shoot(X, U, steps, pv, 1e-4, 4)
    A, B = pmsm_scp._linearise(X, U, steps, pv, 1e-4, 4)
    scale = np.array([2.0, 2.0, 300.0, 10.0, 30.0, 30.0])
    for j in range(6):
        h = 1e-6 * scale[j]
        plus, minus = X[:-1].copy(), X[:-1].copy()
        uplus, uminus = U.copy(), U.copy()
        if j < 4:
            plus[:, j] += h
            minus[:, j] -= h
        else:
            uplus[:, j - 4] += h
            uminus[:, j - 4] -= h
        fd = (pmsm_scp._shoot(plus, uplus, steps, pv, 1e-4, 4)
              - pmsm_scp._shoot(minus, uminus, steps, pv, 1e-4, 4)) / (2.0 * h)
        jac = A[:, :, j] if j < 4 else B[:, :, j - 4]
        assert np.allclose(jac, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())
    for k in (0, 17, 49):
        ref = simulate_zoh(p, X[k], np.full(steps[k], U[k, 0]), np.full(steps[k], U[k, 1]), 1e-4, 4)
        assert np.array_equal(F[k], ref[-1])
