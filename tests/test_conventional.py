"""Conventional profiles against closed forms, and inverse dynamics against a forward simulation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import planner
from gcode.motion import Arc, Dwell, Feed, Rapid, Spindle, ToolChange
from planner.conventional import axis_limits, rapid_trajectories, segment_trajectories
from planner.errors import MachineError
from planner.inverse_dynamics import axis_trajectory
from planner.trapezoid import trapezoid_time_s

M = planner.load_machine("thesis-dc")
Ts = M.sample_time_s
R, L, LAM, J, IMAX, VMAX = 0.8, 0.42e-3, 0.095, 1.4e-4, 8.0, 24.0
V_RAD = VMAX / LAM                 # thesis (5.8)
A_RAD = LAM * IMAX / J             # thesis (5.8)
MM_PER_RAD = 5.0 / (2 * math.pi)


def pose(x=0.0, y=0.0, z=0.0):
    return (x, y, z, 0.0, 0.0, 0.0)


def test_limits_are_thesis_5_8():
    lim = axis_limits(M.axes["x"])
    assert math.isclose(lim.speed_rad_s, V_RAD) and math.isclose(lim.accel_rad_s2, A_RAD)
    # z: the gravity holding current 0.15/λ costs R·i of voltage and 0.15 N·m of torque
    lz = axis_limits(M.axes["z"])
    assert math.isclose(lz.speed_rad_s, (VMAX - R * 0.15 / LAM) / LAM)
    assert math.isclose(lz.accel_rad_s2, (LAM * IMAX - 0.15) / J)


def test_overrides():
    ax = dataclasses.replace(M.axes["x"], rapid_mm_min=6000.0, accel_mm_s2=1000.0)
    lim = axis_limits(ax)
    assert math.isclose(lim.speed_mm_s, 100.0) and math.isclose(lim.accel_mm_s2, 1000.0)


@pytest.mark.parametrize("rotations", [0.05, 0.5, 3.0, 12.0])
def test_independent_g00_time_is_closed_form(rotations):
    X = 2 * math.pi * rotations
    closed = X / V_RAD + V_RAD / A_RAD if X >= V_RAD ** 2 / A_RAD else 2 * math.sqrt(X / A_RAD)
    d, tr = rapid_trajectories(M, {"x": 0.0, "y": 0.0}, {"x": 5.0 * rotations, "y": 0.0})
    assert closed <= d < closed + Ts + 1e-12
    x = tr["x"]
    assert x.samples == round(d / Ts) + 1 and x.position_mm[-1] == 5.0 * rotations
    assert np.all(np.diff(x.position_mm) >= -1e-12)
    assert np.max(np.abs(x.omega_rad_s)) <= V_RAD * (1 + 1e-12)
    assert np.max(np.abs(x.current_a)) <= IMAX * (1 + 1e-9)
    assert x.omega_rad_s[-1] == 0.0 and x.omega_rad_s[0] == 0.0
    assert np.all(tr["y"].position_mm == 0.0)


def test_thesis_5_4_move_independent_and_linear():
    # x 12 rotations, y 9 rotations: G00 independent = the x trapezoid; y finishes earlier
    start, end = {"x": 0.0, "y": 0.0, "z": 5.0}, {"x": 60.0, "y": 45.0, "z": 5.0}
    d, tr = rapid_trajectories(M, start, end)
    tx = 24 * math.pi / V_RAD + V_RAD / A_RAD
    assert tx <= d < tx + Ts
    assert set(tr) == {"x", "y", "z"} and len({t.samples for t in tr.values()}) == 1
    ty = 18 * math.pi / V_RAD + V_RAD / A_RAD
    k_done = int(np.argmax(tr["y"].position_mm >= 45.0))
    assert abs(k_done * Ts - ty) <= Ts
    # z stands, holding gravity: i = 0.15/λ, v = R i
    assert np.allclose(tr["z"].current_a, 0.15 / LAM) and np.allclose(tr["z"].voltage_v, R * 0.15 / LAM)
    # linear: path length 75 mm; the slowest axis (x, share 0.8) limits speed and acceleration
    ml = dataclasses.replace(M, g00_mode="linear")
    d2, tr2 = rapid_trajectories(ml, start, end)
    lim = axis_limits(M.axes["x"])
    Vp, Ap = lim.speed_mm_s / 0.8, lim.accel_mm_s2 / 0.8
    closed = 75.0 / Vp + Vp / Ap
    assert closed <= d2 < closed + Ts
    # straight line: y/x = 0.75 at every sample
    x, y = tr2["x"].position_mm, tr2["y"].position_mm
    assert np.allclose(y, 0.75 * x, atol=1e-9)


def test_nothing_moves_and_unknown_axis():
    assert rapid_trajectories(M, {"x": 1.0}, {"x": 1.0}) == (0.0, {})
    # a, b, c in every pose: ignored when still, an error when they move on a 3-axis machine
    d, tr = segment_trajectories(M, Rapid(pose(0, 0, 5), pose(10, 0, 5), line=3))
    assert set(tr) == {"x", "y", "z"}
    with pytest.raises(MachineError, match="rapid at line 4 moves axis a"):
        segment_trajectories(M, Rapid(pose(), (0, 0, 0, 90.0, 0, 0), line=4))


def test_feed_at_programmed_rate():
    # 30 mm at 600 mm/min = 10 mm/s: accel phases V/A are tiny, t = X/V + V/A
    d, tr = segment_trajectories(M, Feed(pose(0, 0, 0), pose(30, 0, 0), 600.0, line=1))
    A = axis_limits(M.axes["x"]).accel_mm_s2
    closed = 30 / 10 + 10 / A
    assert closed <= d < closed + Ts
    assert np.max(tr["x"].speed_mm_s) == pytest.approx(10.0)
    # diagonal: path speed = feed, each axis its share
    d, tr = segment_trajectories(M, Feed(pose(0, 0, 0), pose(30, 40, 0), 600.0, line=2))
    assert np.max(tr["x"].speed_mm_s) == pytest.approx(6.0) and np.max(tr["y"].speed_mm_s) == pytest.approx(8.0)
    closed = 50 / 10 + 10 / (A / 0.8)          # y (share 0.8) limits the path acceleration
    assert closed <= d < closed + Ts


def test_arc_follows_circle_at_feed():
    # full circle radius 10 about (10, 0) from the origin, G3 in XY, F600: length 20π mm
    arc = Arc(pose(0, 0, 0), pose(0, 0, 0), (10.0, 0.0, 0.0, 0, 0, 0), "xy", False, 1, 600.0, line=5)
    d, tr = segment_trajectories(M, arc)
    x, y = tr["x"].position_mm, tr["y"].position_mm
    assert np.allclose(np.hypot(x - 10.0, y), 10.0, atol=1e-9)
    assert x[-1] == 0.0 and y[-1] == 0.0
    speed = np.hypot(tr["x"].speed_mm_s, tr["y"].speed_mm_s)
    assert np.max(speed) == pytest.approx(10.0)
    A = 0.5 * axis_limits(M.axes["x"]).accel_mm_s2
    closed = 20 * math.pi / 10 + 10 / A
    assert closed <= d < closed + Ts
    # speed is the derivative of the sampled position
    assert np.allclose(np.gradient(x, Ts)[1:-1], tr["x"].speed_mm_s[1:-1], atol=0.05)


def test_helix_moves_normal_axis_linearly():
    arc = Arc(pose(10, 0, 0), pose(-10, 0, -2), (0.0, 0.0, 0.0, 0, 0, 0), "xy", True, 1, 1200.0, line=6)
    d, tr = segment_trajectories(M, arc)
    z = tr["z"].position_mm
    assert z[-1] == -2.0 and np.all(np.diff(z) <= 1e-12)
    # z is linear in the swept angle
    phi = np.unwrap(np.arctan2(tr["y"].position_mm, tr["x"].position_mm))
    assert np.allclose(z, -2.0 * (phi / phi[-1]), atol=1e-6)
    assert phi[-1] == pytest.approx(-math.pi)


def test_dwell_toolchange_events():
    d, tr = segment_trajectories(M, Dwell(1.5, pose(1, 2, 3), line=7))
    assert d == pytest.approx(1.5) and tr["z"].position_mm[0] == 3.0
    assert tr["x"].samples == 15001
    d, tr = segment_trajectories(M, ToolChange(3, pose(), line=8))
    assert d == pytest.approx(M.tool_change_time_s)
    assert segment_trajectories(M, Spindle("cw", 1000.0, line=9)) == (0.0, {})
    assert segment_trajectories(M, Dwell(0.0, pose(), line=10)) == (0.0, {})


def test_inverse_dynamics_dc_reproduces_forward_simulation():
    """The voltage inverse dynamics computes, fed to the model (5.5) with static and gravity torque,
    reproduces the sampled motion (scipy solve_ivp as the independent reference)."""
    axis = dataclasses.replace(M.axes["z"], static_torque_n_m=0.02, motor=dataclasses.replace(
        M.axes["z"].motor, B_n_m_s_rad=1e-4))
    T = 0.2
    t = np.arange(int(T / Ts) + 1) * Ts
    tau = t / T
    X = 30.0                                                   # rad, minimum-jerk profile
    theta = X * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)
    tr = axis_trajectory(axis, Ts, theta)
    Tg, Ts_, B = 0.15, 0.02, 1e-4

    v_of_t = CubicSpline(t, tr.voltage_v)        # smooth input: the integrator need not stop per sample

    def rhs(tt, x):
        i, w, th = x
        v = v_of_t(tt)
        # the move is monotone positive: Coulomb friction opposes +ω throughout (a sign(ω) here
        # would chatter about ω = 0 at the start and stall the integrator)
        return [(-R * i - LAM * w + v) / L, (LAM * i - B * w - Ts_ - Tg) / J, w]

    sol = solve_ivp(rhs, (0, T), [tr.current_a[0], 0.0, 0.0], t_eval=t, rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(sol.y[2] - theta)) < 2e-3 * X
    assert np.max(np.abs(sol.y[0] - tr.current_a)) < 0.05 * np.max(np.abs(tr.current_a))


def test_inverse_dynamics_pmsm_dq_equations():
    motor = planner.PMSMMotor(R_ohm=0.7, L_h=43e-3, lambda_v_s_rad=0.356, poles=6, J_kg_m2=4.3e-3,
                              B_n_m_s_rad=0.0, I_max_a=5.0, V_dc_v=250.0)
    axis = planner.Axis("x", motor, mm_per_rev=10.0)
    t = np.arange(2001) * Ts
    omega = 50.0 * np.sin(np.pi * t / t[-1]) ** 2
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * Ts)])
    alpha = np.gradient(omega, Ts)
    tr = axis_trajectory(axis, Ts, theta, omega, alpha)
    kt = 1.5 * 3 * 0.356
    assert np.allclose(tr.current_a, 4.3e-3 * alpha / kt) and np.all(tr.current_d_a == 0)
    we = 3 * omega
    assert np.allclose(tr.voltage_d_v, -we * 43e-3 * tr.current_a)
    assert np.allclose(tr.voltage_v, 0.7 * tr.current_a + 43e-3 * np.gradient(tr.current_a, Ts) + we * 0.356)


def test_repeated_moves_reuse_profiles_exactly():
    from planner import conventional
    conventional.clear_cache()
    a = Feed(pose(1.0, 2.0, -1.0), pose(4.0, 6.0, -1.5), 900.0, line=1)
    b = Feed(pose(-7.25, 3.5, 2.0), pose(-4.25, 7.5, 1.5), 900.0, line=2)
    d1, t1 = segment_trajectories(M, a)
    d2, t2 = segment_trajectories(M, b)             # same displacement: a cache hit
    conventional.clear_cache()
    conventional_size = conventional.CACHE_AXIS_SAMPLES
    conventional.CACHE_AXIS_SAMPLES = 0
    try:
        d3, t3 = segment_trajectories(M, b)         # computed afresh
    finally:
        conventional.CACHE_AXIS_SAMPLES = conventional_size
    assert d1 == d2 == d3
    for name in "xyz":
        assert t2[name].omega_rad_s is t1[name].omega_rad_s            # shared ...
        assert not t2[name].current_a.flags.writeable                  # ... so read-only
        assert t2[name].position_mm.flags.writeable and t1[name].position_mm.flags.writeable
        np.testing.assert_allclose(t2[name].position_mm, t3[name].position_mm, atol=1e-12)
        np.testing.assert_allclose(t2[name].voltage_v, t3[name].voltage_v)
        assert t2[name].position_mm[-1] == b.end["xyz".index(name)]


def test_pmsm_cruise_speed_sits_on_the_voltage_circle():
    """PMSM G00 speed with i_d = 0: the steady state at V needs |v_dq| = V_max exactly (dq (6.14)),
    with the current that holds the static + gravity + viscous torque."""
    motor = planner.PMSMMotor(R_ohm=0.86, L_h=6.65e-3, lambda_v_s_rad=0.356, poles=6, J_kg_m2=0.011,
                              B_n_m_s_rad=4.65e-4, I_max_a=5.0, V_dc_v=250.0)
    axis = planner.Axis("z", motor, mm_per_rev=10.0, static_torque_n_m=0.1, gravity_torque_n_m=0.5)
    lim = axis_limits(axis)
    w = lim.speed_rad_s
    kt = 1.5 * 3 * 0.356
    iq = (0.1 + 0.5 + 4.65e-4 * w) / kt
    we = 3 * w
    vd, vq = -we * 6.65e-3 * iq, 0.86 * iq + we * 0.356
    assert math.hypot(vd, vq) == pytest.approx(250 / math.sqrt(3), rel=1e-9)
    assert lim.accel_rad_s2 == pytest.approx((kt * 5.0 - 0.6 - 4.65e-4 * w) / 0.011)


@pytest.mark.parametrize("preset", ["thesis-dc", "vmc-yaskawa-sgmsh", "lathe-yaskawa-sgmsh"])
def test_straight_moves_in_one_pass_are_the_per_axis_inverse_dynamics(preset):
    """A straight move's axes in one compiled pass (straight_trajectories) are what the numpy
    inverse dynamics of the moving axes and the standing arrays of the others give, bit for bit:
    DC and PMSM, gravity axes, both directions, a start at zero and elsewhere, with and without
    the end snapped."""
    from planner.conventional import _straight_compiled as straight_trajectories
    from planner.conventional import axes_of, moving_axes, trapezoid_samples, with_standing
    machine = planner.load_machine(preset)
    Ts = machine.sample_time_s
    names = list(machine.axes)
    rng = np.random.default_rng(3)
    for trial in range(30):
        start = {n: (0.0 if trial % 2 else float(rng.uniform(-50, 50))) for n in names}
        end = {n: start[n] + (0.0 if rng.random() < 0.3 else float(rng.uniform(-20, 20)))
               for n in names}
        axes = axes_of(machine, start, end, "the move")
        moving = [(a, s, e) for a, s, e in axes if abs(e - s) > 1e-9]
        if not moving:
            continue
        delta = np.array([e - s for _, s, e in moving])
        length = float(np.linalg.norm(delta))
        n = int(rng.integers(2, 400))
        t = np.arange(n + 1) * Ts
        s, v, a = trapezoid_samples(t, length, 40.0, 900.0)
        u = (delta / length)[:, None]
        snap = trial % 3 != 0
        got = straight_trajectories(axes, moving, Ts, u * s, u * v, u * a, snap)
        want = with_standing(axes, moving_axes(moving, Ts, u * s, u * v, u * a, snap_end=snap),
                             Ts, n)
        assert list(got) == list(want)
        for name in want:
            for field in ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a",
                          "voltage_v", "position_mm", "speed_mm_s", "current_d_a", "voltage_d_v"):
                g, w = getattr(got[name], field), getattr(want[name], field)
                if w is None:
                    assert g is None
                else:                           # the same bits (sign of zero included)
                    assert g.tobytes() == w.tobytes(), (preset, trial, name, field)
