"""Stand-stills (dwell, tool change) in closed form: simulated sample by sample only while the closed
loop settles, then the settled state's per-step energy times the steps left. The reference is the
same stand-still simulated sample by sample (``StandingTrajectory.sampled()``), from the state a
real move leaves (still settling, on axes with gravity and static friction)."""

from __future__ import annotations

import numpy as np
import pytest

from energy import simulate
from energy.simulate import CurrentNoise, simulate_axis, simulate_axis_batch
from planner.inverse_dynamics import standing_still
from simulate_refs import DT, dc_axis, dc_reference, pmsm_axis, pmsm_reference

ENERGIES = ("input_energy_j", "input_energy_noregen_j", "copper_loss_j", "friction_loss_j",
            "static_work_j", "mech_work_j", "kinetic_change_j", "magnetic_change_j")
EXACT = ("saturated_s", "final_error_mm", "max_error_mm", "peak_current_a", "peak_voltage_v",
         "duration_s")


def _after_move(kind: str):
    if kind == "dc":
        axis = dc_axis("z", B=1e-4, static=0.02, gravity=0.1)
        move = dc_reference(axis, 20.0, 0.3)
    else:   # a move too fast for the current limit: the dwell starts with the axis still moving
        axis = pmsm_axis("z", static=0.05, gravity=0.5)
        move = pmsm_reference(axis, 20.0, 0.3)
    _, state = simulate_axis(axis, move, dt_s=DT)
    return axis, float(move.position_mm[-1]), state


def _assert_same(closed, sampled):
    scale = max(abs(sampled.input_energy_j), sampled.input_energy_noregen_j, sampled.copper_loss_j)
    for name in ENERGIES:
        assert getattr(closed, name) == pytest.approx(getattr(sampled, name), rel=0,
                                                      abs=1e-11 * scale), name
    for name in EXACT:
        assert getattr(closed, name) == pytest.approx(getattr(sampled, name), rel=1e-12,
                                                      abs=1e-15), name


@pytest.mark.parametrize("kind, steps", [("dc", 30_000), ("pmsm", 20_000)])
def test_standstill_equals_the_sampled_simulation(kind, steps):
    axis, pos, state = _after_move(kind)
    ref = standing_still(axis, DT, pos, steps)
    closed, st_c = simulate_axis(axis, ref, state, dt_s=DT)
    sampled, st_s = simulate_axis(axis, ref.sampled(), state, dt_s=DT)
    assert closed.samples < sampled.samples            # the settled part is not sampled
    _assert_same(closed, sampled)
    for name in simulate._STATE_FIELDS:
        a, b = getattr(st_c, name), getattr(st_s, name)
        assert a == pytest.approx(b, rel=1e-11, abs=1e-12), name
    # the end point: time, position, cumulative energy
    assert closed.t_s[-1] == pytest.approx(steps * DT)
    assert closed.position_mm[-1] == pytest.approx(sampled.position_mm[-1], abs=1e-12)
    assert closed.energy_j[-1] == pytest.approx(sampled.energy_j[-1], rel=1e-11)
    # the kept samples are the sampled ones at the same times
    k = np.searchsorted(sampled.t_s, closed.t_s[:-1] - 1e-12)
    assert np.allclose(closed.current_a[:-1], sampled.current_a[k], rtol=0, atol=1e-12)


def test_standstill_in_a_batch_keeps_the_state_running():
    """Move, dwell, move in one batch call == the same with the dwell sampled."""
    axis = dc_axis("x", B=1e-4, static=0.02)
    a = dc_reference(axis, 10.0, 0.2)
    dwell = standing_still(axis, DT, float(a.position_mm[-1]), 12_345)
    b = dc_reference(axis, -10.0, 0.2, theta0=float(a.theta_rad[-1]))
    closed, st_c = simulate_axis_batch(axis, [a, dwell, b], dt_s=DT)
    sampled, st_s = simulate_axis_batch(axis, [a, dwell.sampled(), b], dt_s=DT)
    for c, s in zip(closed, sampled):
        _assert_same(c, s)
    assert st_c.theta_rad == pytest.approx(st_s.theta_rad, abs=1e-12)


def test_standstill_with_noise_is_chunked_but_the_same():
    """With current noise there is no rest state: every sample is simulated (in chunks, the same
    noise stream as one call)."""
    axis, pos, state = _after_move("dc")
    ref = standing_still(axis, DT, pos, 10_000)
    noise = CurrentNoise(0.01, seed=3)
    closed, _ = simulate_axis(axis, ref, state, dt_s=DT, noise=noise)
    sampled, _ = simulate_axis(axis, ref.sampled(), state, dt_s=DT, noise=noise)
    _assert_same(closed, sampled)


def test_standstill_memory_does_not_grow_with_its_duration():
    """A 10-hour dwell: only the settling and the end point are kept."""
    axis, pos, state = _after_move("dc")
    ref = standing_still(axis, DT, pos, 360_000_000)
    sim, _ = simulate_axis(axis, ref, state, dt_s=DT)
    assert sim.samples <= simulate.STANDSTILL_KEEP + simulate.STANDSTILL_CHUNK + 2
    assert sim.duration_s == pytest.approx(36_000.0)
    # at rest the axis holds its weight: copper loss R·i²·t of the holding current (settled value)
    i_hold = sim.current_a[-1]
    assert sim.copper_loss_j == pytest.approx(axis.motor.R_ohm * i_hold ** 2 * 36_000.0, rel=1e-6)


def test_audit_of_a_dwell_and_tool_change_equals_the_sampled_one(tmp_path, monkeypatch):
    """The whole pipeline: a program with a dwell and a tool change audits to the same energies
    as with those stand-stills sampled (the planner's sampled standing reference)."""
    from energy.pipeline import audit
    from planner import conventional, load_machine
    from planner.inverse_dynamics import standing_trajectory

    program = tmp_path / "dwell.ngc"
    program.write_text("G21 G90\nG0 X20 Y10 Z5\nM3 S2000\nG4 P1.5\nT2 M6\nG1 Z-1 F300\n"
                       "G0 Z10\nG4 P0.7\nG0 X0 Y0\nM5\nM30\n")
    machine = load_machine("thesis-dc")
    closed = audit(str(program), machine, keep_top=0).summary
    conventional.clear_cache()
    monkeypatch.setattr(conventional, "standing_still", standing_trajectory)
    sampled = audit(str(program), machine, keep_top=0).summary
    assert closed["samples_simulated"] < sampled["samples_simulated"]
    for key in ("cycle_time_s", "axis_energy_j", "axis_energy_noregen_j", "standby_energy_j",
                "spindle_energy_j", "total_energy_j"):
        for v in ("original", "replanned"):
            assert closed[key][v] == pytest.approx(sampled[key][v], rel=1e-10), (key, v)
