"""plan_rapid: the OT/OE set for one rapid, its safety checks, and properties over random moves
and random machines."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

import planner
from planner import dc_common, dc_ot
from planner.conventional import rapid_trajectories
from planner.machine import Axis, DCMotor, Machine
from planner.rapid import PlanRejected, check_plan, plan_rapid

from dc_reference import clarabel_oe


@pytest.fixture(scope="module")
def thesis():
    return planner.load_machine("thesis-dc")


def _assert_safe(machine, plan, start, end):
    Ts = machine.sample_time_s
    lengths = {len(tr.t_s) for tr in plan.trajectories.values()}
    assert lengths == {round(plan.duration_s / Ts) + 1}
    for name, tr in plan.trajectories.items():
        axis = machine.axes[name]
        s, e = start.get(name, end.get(name)), end.get(name, start.get(name))
        assert tr.position_mm[0] == pytest.approx(s, abs=1e-9)
        assert tr.position_mm[-1] == e
        assert abs(tr.speed_mm_s[-1]) < 1e-6
        assert np.abs(tr.current_a).max() <= axis.motor.I_max_a * (1 + 1e-6) + 1e-9
        assert np.abs(tr.voltage_v).max() <= axis.motor.V_max_v * (1 + 1e-6) + 1e-9
        lo, hi = min(s, e), max(s, e)
        assert tr.position_mm.min() >= lo - 1e-9 and tr.position_mm.max() <= hi + 1e-9
        if e != s:
            assert (np.sign(e - s) * np.diff(tr.position_mm)).min() >= -1e-9
    conv_T, conv = rapid_trajectories(machine, start, end)
    assert plan.conventional_duration_s == conv_T
    if plan.duration_s > conv_T:
        # only allowed for the thesis's (5.8) reference (see planner.rapid): it breaks a limit
        # itself, or it is less than one step shorter than the fewest zero-order-hold steps that
        # reach the target -- checked here by the exact LP over the whole horizon. The executable
        # G00 is a ZOH move within the limits: never an exception.
        assert machine.controller.g00_reference == "thesis"
        assert "cannot be followed" in plan.checks[-1]
        worst = max(np.abs(tr.voltage_v).max() / machine.axes[n].motor.V_max_v
                    for n, tr in conv.items())
        if worst <= 1.0 + 1e-6:
            assert plan.duration_s <= conv_T + Ts + 1e-12
            ot = next(n for n, r in plan.roles.items() if r == "OT")
            X = (plan.end_mm[ot] - plan.start_mm[ot]) * machine.axes[ot].rad_per_mm
            p, _ = dc_common.oriented_plant(machine.axes[ot], X)
            n_steps = round(plan.duration_s / Ts)
            assert dc_ot.reach_lp(p, Ts, n_steps - 1) < abs(X)


def test_thesis_5_4_roles_time_and_energy(thesis):
    """x 12 rotations (60 mm) OT, y 9 rotations (45 mm) OE on thesis-dc, z still."""
    start = {"x": 0.0, "y": 0.0, "z": 10.0}
    end = {"x": 60.0, "y": 45.0, "z": 10.0}
    plan = plan_rapid(thesis, start, end)
    assert plan.roles == {"x": "OT", "y": "OE", "z": "still"}
    assert plan.duration_s == pytest.approx(0.347, abs=0.001)
    _assert_safe(thesis, plan, start, end)
    # OE copper loss against a high-accuracy interior-point solve of the same QP
    N = round(plan.duration_s / thesis.sample_time_s)
    y = thesis.axes["y"]
    p, _ = dc_common.oriented_plant(y, 45.0 * y.rad_per_mm)
    status, Z, _ = clarabel_oe(p, thesis.sample_time_s, N, 45.0 * y.rad_per_mm)
    ref = dc_common.copper_loss_j(y.motor.R_ohm, Z[:, 0], thesis.sample_time_s)
    assert plan.copper_loss_j["y"] == pytest.approx(ref, rel=1e-3)
    # OE uses less copper loss than OT, as in thesis Fig. 5.13 (lower, smoother current)
    assert plan.copper_loss_j["y"] < plan.copper_loss_j["x"]
    assert np.abs(plan.trajectories["y"].current_a).max() < 8.0 * 0.6
    # z holds against gravity on the same grid
    z = plan.trajectories["z"]
    assert np.all(z.position_mm == 10.0)
    assert z.current_a[0] == pytest.approx(0.15 / 0.095)
    assert 0.0 < plan.max_path_deviation_mm < 5.0


def test_slowest_axis_by_time_not_distance():
    """A y axis with a slow motor (J x 4) is OT over a shorter distance than x."""
    m = planner.load_machine("thesis-dc")
    y = m.axes["y"]
    slow = replace(y, load_inertia_kg_m2=3 * y.motor.J_kg_m2)
    m = replace(m, axes={**m.axes, "y": slow})
    plan = plan_rapid(m, {"x": 0, "y": 0}, {"x": 40, "y": 30})
    assert plan.roles["y"] == "OT" and plan.roles["x"] == "OE"


def test_negative_moves_mirror_and_reuse(thesis):
    a = plan_rapid(thesis, {"x": 0, "y": 0}, {"x": 17.5, "y": 9.0})
    b = plan_rapid(thesis, {"x": 17.5, "y": 9.0}, {"x": 0, "y": 0})
    assert a.duration_s == b.duration_s
    assert a.copper_loss_j["x"] == pytest.approx(b.copper_loss_j["x"])
    np.testing.assert_allclose(b.trajectories["y"].position_mm, 9.0 - a.trajectories["y"].position_mm,
                               atol=1e-9)


def test_diagonal_and_single_axis(thesis):
    plan = plan_rapid(thesis, {"x": 0, "y": 0}, {"x": 25, "y": 25})
    assert sorted(plan.roles.values()) == ["OE", "OT", "still"]
    assert plan.max_path_deviation_mm < 1e-6           # equal axes, equal moves: a straight line
    single = plan_rapid(thesis, {"x": 0, "y": 0}, {"x": 5})
    assert single.roles == {"x": "OT", "y": "still", "z": "still"}


def test_checks_reject_a_tampered_plan(thesis):
    start, end = {"x": 0, "y": 0}, {"x": 10, "y": 4}
    plan = plan_rapid(thesis, start, end)
    _, conv = rapid_trajectories(thesis, start, end)
    plan.trajectories["y"].current_a[100] = 9.0
    with pytest.raises(PlanRejected, match="current") as info:
        check_plan(thesis, plan, conv)
    assert info.value.code == "current_limit" and info.value.value == pytest.approx(9.0)
    assert info.value.limit == thesis.axes["y"].motor.I_max_a
    plan = plan_rapid(thesis, start, end)
    plan.trajectories["x"].position_mm[-1] = 10.01
    with pytest.raises(PlanRejected, match="target") as info:
        check_plan(thesis, plan, conv)
    assert info.value.code == "off_target"
    plan = plan_rapid(thesis, start, end)
    plan.conventional_duration_s = plan.duration_s / 2
    plan.trajectories = {k: v for k, v in plan.trajectories.items()}
    with pytest.raises(PlanRejected, match="slower than G00") as info:
        check_plan(thesis, plan, {})
    assert info.value.code == "slower_than_g00"
    assert info.value.value == pytest.approx(plan.duration_s / 2 * 1e3)     # ms slower


@pytest.mark.parametrize("tier", ["compiled", "first"])
def test_the_checks_one_pass_is_numpys_max_and_argmax(thesis, tier, monkeypatch):
    """check_plan reads every sample once, compiled (planner.rapid._peaks; the first plans of a
    process in numpy, planner.compiled.Tiered): the same maxima and first arguments as numpy's
    expressions, NaNs included, and the same reversal and still-axis figures."""
    from planner import rapid
    from planner.rapid import P_ACCEL, P_CURRENT, P_MOTION, P_RPM, P_SPEED, P_VOLTAGE, _peaks
    from planner.trajectory import AxisTrajectory
    monkeypatch.setattr(rapid, "_peaks_kernel", getattr(rapid._peaks_kernel, tier))
    rng = np.random.default_rng(7)
    axis = thesis.axes["x"]
    for trial in range(40):
        n = int(rng.integers(1, 300))
        cols = [rng.normal(size=n) for _ in range(8)]
        if trial % 3 == 0:                                    # ties: the first one counts
            cols[4][rng.integers(0, n, size=3)] = np.abs(cols[4]).max()
        if trial % 5 == 1:
            cols[4][rng.integers(0, n)] = np.nan
        tr = AxisTrajectory(*cols)
        for sgn, start in ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.3)):
            peak, at = _peaks(axis, tr, sgn, start)
            expect = [np.abs(tr.current_a), np.abs(tr.voltage_v), np.abs(tr.speed_mm_s),
                      np.abs(tr.alpha_rad_s2) / axis.rad_per_mm,
                      np.abs(tr.omega_rad_s) * 60.0 / (2.0 * np.pi)]
            for row, x in zip((P_CURRENT, P_VOLTAGE, P_SPEED, P_ACCEL, P_RPM), expect):
                np.testing.assert_array_equal(peak[row], x.max())
                assert at[row] == x.argmax()
            steps = np.diff(tr.position_mm)
            motion = (np.max(np.abs(tr.position_mm - start)) if sgn == 0.0 else
                      -(sgn * steps).min() if len(steps) else 0.0)
            np.testing.assert_array_equal(peak[P_MOTION], motion)


def test_nothing_moves_is_rejected(thesis):
    with pytest.raises(PlanRejected) as info:
        plan_rapid(thesis, {"x": 1.0}, {"x": 1.0})
    assert info.value.code == "zero_length"


def test_one_plan_rejected_class_with_a_default_code():
    from planner import errors, pmsm_ocp, rapid
    assert rapid.PlanRejected is errors.PlanRejected is pmsm_ocp.PlanRejected
    exc = PlanRejected("a reason in words")
    assert exc.reason == str(exc) == "a reason in words" and exc.code == errors.Reason.REJECTED
    assert issubclass(pmsm_ocp._Infeasible, rapid.PlanRejected)


# ---------------------------------------------------------------------------------------------
# Properties
# ---------------------------------------------------------------------------------------------

# ranges kept moderate so the examples stay fast (a near-time-optimal OE axis takes the Clarabel
# fallback, ~1 s at N = 3500); bench/bench_plan_rapid.py covers longer moves
moves = st.fixed_dictionaries({
    "x": st.floats(-40, 40), "y": st.floats(-40, 40), "z": st.floats(-15, 15)})


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(a=moves, b=moves)
def test_property_random_moves_on_thesis_dc(thesis, a, b):
    try:
        plan = plan_rapid(thesis, a, b)
    except PlanRejected as exc:
        assert all(abs(a[k] - b[k]) <= 1e-9 for k in a), exc.reason
        return
    _assert_safe(thesis, plan, a, b)


long_moves = st.fixed_dictionaries({
    "x": st.floats(-800, 800), "y": st.floats(-800, 800), "z": st.floats(-200, 200)})


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(a=long_moves, b=long_moves)
def test_property_long_moves_on_thesis_dc(thesis, a, b):
    # up to 1.6 m and 80,000 steps: the Riccati OE and the OT search stay exact and safe
    assume(any(abs(a[k] - b[k]) > 1.0 for k in a))
    plan = plan_rapid(thesis, a, b)
    _assert_safe(thesis, plan, a, b)


@st.composite
def machines(draw):
    axes = {}
    for name in ("x", "y", "z"):
        motor = DCMotor(R_ohm=draw(st.floats(0.2, 3.0)), L_h=draw(st.floats(1e-4, 5e-3)),
                        lambda_v_s_rad=draw(st.floats(0.03, 0.3)),
                        J_kg_m2=draw(st.floats(3e-5, 2e-3)), B_n_m_s_rad=draw(st.floats(0, 1e-4)),
                        I_max_a=draw(st.floats(2.0, 20.0)), V_max_v=draw(st.floats(12.0, 80.0)))
        axes[name] = Axis(name, motor, mm_per_rev=draw(st.sampled_from([2.0, 4.0, 5.0, 10.0])),
                          static_torque_n_m=draw(st.floats(0, 0.02)),
                          gravity_torque_n_m=draw(st.floats(0, 0.1)) if name == "z" else 0.0)
    # keep the loads well inside what each motor can hold
    # (viscous friction at the no-load speed V_max/λ included: a weak motor with B = 1e-4 can
    # otherwise need more torque than it has just to hold top speed)
    for name, ax in axes.items():
        m = ax.motor
        hold = (ax.static_torque_n_m + abs(ax.gravity_torque_n_m)
                + m.B_n_m_s_rad * m.V_max_v / m.lambda_v_s_rad)
        if hold > 0.3 * m.lambda_v_s_rad * m.I_max_a:
            axes[name] = replace(ax, static_torque_n_m=0.0, gravity_torque_n_m=0.0,
                                 motor=replace(m, B_n_m_s_rad=0.0))
    return Machine(name="random", description="hypothesis", axes=axes)


short_moves = st.fixed_dictionaries({
    "x": st.floats(-15, 15), "y": st.floats(-15, 15), "z": st.floats(-5, 5)})


@settings(max_examples=8, deadline=None)
@given(m=machines(), a=short_moves, b=short_moves)
def test_property_random_machines(m, a, b):
    # keep each example to a move of a few thousand steps: the property is about shapes and
    # limits, and a weak random motor can otherwise need seconds of travel (10^5 steps)
    from planner.conventional import rapid_trajectories
    assume(rapid_trajectories(m, a, b)[0] < 0.25)
    try:
        plan = plan_rapid(m, a, b)
    except PlanRejected as exc:
        # a rejection must say why; it is allowed (replan keeps G00), but not for trivial reasons
        assert exc.reason
        assert "slower than G00" not in exc.reason
        return
    assert m.controller.g00_reference == "executable"
    assert plan.duration_s <= plan.conventional_duration_s + 1e-12
    _assert_safe(m, plan, a, b)


# found by the property test above (a developer's random run): an axis whose electrical time
# constant (L/R = 16 ms) is long against the OT search's window, where the greedy/window family
# reached 18 mm only in 1710 steps while the exact LP reaches it in 1622: the plan was "slower than
# G00" (0.171 s > 0.1658 s) and refused
def test_an_axis_slow_electrically_gets_the_fewest_steps():
    def axis(name, R, J, I, V, mm_per_rev):
        return Axis(name=name, motor=DCMotor(R_ohm=R, L_h=0.00390625, lambda_v_s_rad=0.25, J_kg_m2=J,
                                             B_n_m_s_rad=0.0, I_max_a=I, V_max_v=V),
                    mm_per_rev=mm_per_rev, load_inertia_kg_m2=0.0, static_torque_n_m=0.0,
                    gravity_torque_n_m=0.0, current_bw_hz=350.0, speed_bw_hz=35.0, position_bw_hz=3.5)
    m = Machine(name="random", description="hypothesis", axes={
        "x": axis("x", 1.0, 0.001953125, 2.0, 12.0, 2.0),
        "y": axis("y", 0.25, 0.0012876620548852454, 9.0, 32.0, 10.0),
        "z": axis("z", 1.0, 0.001953125, 2.0, 12.0, 2.0)})
    a, b = {"x": 0.0, "y": 15.0, "z": 0.0}, {"x": 0.0, "y": -3.0, "z": 0.0}
    dc_ot.clear_cache()
    plan = plan_rapid(m, a, b)
    assert plan.duration_s <= plan.conventional_duration_s + 1e-12
    _assert_safe(m, plan, a, b)
    y = m.axes["y"]
    X = -18.0 * y.rad_per_mm
    p, _ = dc_common.oriented_plant(y, X)
    N = round(plan.duration_s / m.sample_time_s)
    # the fewest steps by the exact LP over the whole horizon
    assert dc_ot.reach_lp(p, m.sample_time_s, N) >= abs(X) > dc_ot.reach_lp(p, m.sample_time_s, N - 1)


# found by the property test above: downward Z moves (gravity helps, the braking is weak) whose
# fewest steps reach farther than the target by more than the short window around the switch can
# shed; the OT search widens the window
@pytest.mark.parametrize("start_z, end_z", [(9.369140625, -12.212890625), (0.0, -24.5)])
def test_downward_z_moves_whose_fewest_steps_overshoot_the_window(thesis, start_z, end_z):
    start, end = {"x": 0.0, "y": 0.0, "z": start_z}, {"x": 0.0, "y": 0.0, "z": end_z}
    plan = plan_rapid(thesis, start, end)
    _assert_safe(thesis, plan, start, end)
    # the fewest steps: the exact LP over the whole horizon cannot reach in one step less
    z = thesis.axes["z"]
    X = (end_z - start_z) * z.rad_per_mm
    p, _ = dc_common.oriented_plant(z, X)
    N = round(plan.duration_s / thesis.sample_time_s)
    assert dc_ot.reach_lp(p, thesis.sample_time_s, N) >= abs(X) > dc_ot.reach_lp(
        p, thesis.sample_time_s, N - 1)


# ---------------------------------------------------------------------------------------------
# The machine's configured axis limits (rapid_mm_min, accel_mm_s2)
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def limited():
    """thesis-dc with LinuxCNC-like axis limits, 50 mm/s and 500 mm/s², far below the motors'."""
    m = planner.load_machine("thesis-dc")
    return replace(m, axes={n: replace(a, rapid_mm_min=3000.0, accel_mm_s2=500.0)
                            for n, a in m.axes.items()})


def test_configured_axis_limits_bind_ot_and_oe(limited):
    start, end = {"x": 0.0, "y": 0.0, "z": 5.0}, {"x": 60.0, "y": 45.0, "z": 5.0}
    plan = plan_rapid(limited, start, end)
    _assert_safe(limited, plan, start, end)
    assert plan.roles == {"x": "OT", "y": "OE", "z": "still"}
    for name, tr in plan.trajectories.items():
        ax = limited.axes[name]
        assert np.abs(tr.speed_mm_s).max() <= 50.0 * (1 + 1e-9)
        assert np.abs(tr.alpha_rad_s2).max() / ax.rad_per_mm <= 500.0 * (1 + 1e-9)
    assert any("configured axis limits" in c for c in plan.checks)
    # OT is the closed-form trapezoid d/v + v/a within one step: the motor is far stronger
    Ts = limited.sample_time_s
    assert abs(plan.duration_s - (60.0 / 50.0 + 50.0 / 500.0)) <= Ts + 1e-12
    # the OE axis's speed limit binds too (45 mm in 1.3 s: a free cubic would peak at 52 mm/s)
    assert np.abs(plan.trajectories["y"].speed_mm_s).max() >= 50.0 * (1 - 1e-6)


def test_configured_limits_in_the_checks(limited, thesis):
    # a plan made without the limits breaks them: the check refuses it
    start, end = {"x": 0.0, "y": 0.0}, {"x": 20.0, "y": 5.0}
    plan = plan_rapid(thesis, start, end)
    _, conv = rapid_trajectories(limited, start, end)
    with pytest.raises(PlanRejected, match="configured 50 mm/s"):
        check_plan(limited, plan, conv)
    only_accel = replace(limited, axes={n: replace(a, rapid_mm_min=None)
                                        for n, a in limited.axes.items()})
    with pytest.raises(PlanRejected, match="configured 500 mm/s²"):
        check_plan(only_accel, plan, conv)


def test_configured_limits_ot_is_the_fewest_steps(limited):
    x = limited.axes["x"]
    Ts = limited.sample_time_s
    X = 12.0 * x.rad_per_mm
    N = dc_ot.min_steps(x, X, Ts)
    p, _ = dc_common.oriented_plant(x, X)
    assert dc_ot.reach_lp(p, Ts, N) >= X > dc_ot.reach_lp(p, Ts, N - 1)


def test_the_solution_cache_is_bounded_in_bytes(thesis, monkeypatch):
    from planner import rapid
    rapid.clear_cache()
    monkeypatch.setattr(rapid, "CACHE_BYTES", 2 << 20)
    for k in range(12):
        plan_rapid(thesis, {"x": 0, "y": 0}, {"x": 30 + 3 * k, "y": 7 + k})
    held = sum(rapid._solution_bytes(s) for s in rapid._solution_cache.values())
    assert held == rapid._cache_bytes[0] and held <= 2 << 20 and len(rapid._solution_cache) >= 1
    rapid.clear_cache()


# ---------------------------------------------------------------------------------------------
# The executable G00 (g00_reference = "executable"): within every limit, never faster than OT
# ---------------------------------------------------------------------------------------------

def _g00_excess(machine, conv):
    """Largest relative excess of the G00's inverse-dynamics current and voltage over the limits
    the OT/OE solvers use (DC: |i| <= I_max, |v| <= V_max; PMSM: the current circle and the
    solver's voltage hexagon), and of its speed/acceleration over the configured axis limits."""
    from planner.pmsm_model import params_of, voltage_violation
    worst = 0.0
    for n, tr in conv.items():
        ax = machine.axes[n]
        m = ax.motor
        i = np.abs(tr.current_a) if tr.current_d_a is None else np.hypot(tr.current_a, tr.current_d_a)
        worst = max(worst, i.max() / m.I_max_a - 1.0)
        if m.kind == "dc":
            worst = max(worst, np.abs(tr.voltage_v).max() / m.V_max_v - 1.0)
        else:
            worst = max(worst, voltage_violation(params_of(ax), tr.voltage_d_v, tr.voltage_v).max()
                        / m.V_max_v)
        if ax.rapid_mm_min is not None:
            worst = max(worst, np.abs(tr.speed_mm_s).max() / (ax.rapid_mm_min / 60.0) - 1.0)
        if ax.accel_mm_s2 is not None:
            worst = max(worst, np.abs(tr.alpha_rad_s2).max() / ax.rad_per_mm / ax.accel_mm_s2 - 1.0)
    return worst


@settings(max_examples=40, deadline=None)
@given(m=machines(), a=short_moves, b=short_moves)
def test_property_executable_g00_within_every_limit_on_random_machines(m, a, b):
    _, conv = rapid_trajectories(m, a, b)
    assert _g00_excess(m, conv) <= 1e-6


@pytest.mark.parametrize("preset", ["thesis-pmsm-lab", "thesis-pmsm-notional", "vmc-yaskawa-sgmsh"])
def test_every_preset_executable_g00_within_limits_and_not_faster_than_ot(preset):
    """A sweep of moves per preset (both G00 modes, with and without configured limits): the
    executable G00 stays inside every limit at every sample; a few short moves (where the margin
    is smallest) also replan, OT no slower than it with no exception in the check."""
    base = planner.load_machine(preset)
    assert base.controller.g00_reference == "executable"
    limited = replace(base, axes={n: replace(ax, rapid_mm_min=6000.0, accel_mm_s2=2000.0)
                                  for n, ax in base.axes.items()})
    rng = np.random.default_rng(11)
    for machine in (base, replace(base, g00_mode="linear"), limited):
        for scale in (0.5, 5.0, 50.0, 400.0):
            for _ in range(3):
                b = {n: float(rng.uniform(-1, 1) * scale) for n in machine.axes}
                _, conv = rapid_trajectories(machine, {n: 0.0 for n in machine.axes}, b)
                assert _g00_excess(machine, conv) <= 1e-6, (machine.g00_mode, b)
    for b in ({"x": 0.5, "y": 18.0, "z": -14.2}, {"x": 13.1, "y": -3.6, "z": 2.0}):
        start = {"x": 0.0, "y": 0.0, "z": 0.0}
        plan = plan_rapid(base, start, b)
        assert plan.duration_s <= plan.conventional_duration_s + 1e-12
        assert "cannot be followed" not in " ".join(plan.checks)


def test_thesis_dc_executable_g00_within_limits_and_not_faster_than_ot(thesis):
    """thesis-dc with the executable reference instead of (5.8): a sweep of moves, G00 inside
    every limit, OT never slower."""
    m = replace(thesis, controller=replace(thesis.controller, g00_reference="executable"))
    rng = np.random.default_rng(5)
    for _ in range(12):
        a = {n: float(rng.uniform(-30, 30)) for n in m.axes}
        b = {n: float(rng.uniform(-30, 30)) for n in m.axes}
        plan = plan_rapid(m, a, b)
        _, conv = rapid_trajectories(m, a, b)
        assert _g00_excess(m, conv) <= 1e-6
        assert plan.duration_s <= plan.conventional_duration_s + 1e-12
        _assert_safe(m, plan, a, b)
