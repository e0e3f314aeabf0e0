"""The audit pipeline: streaming order, state and time carried per version, accounts and summary
consistent with each other and with closed forms (stand-by = P·t, spindle = P·t_on), top rapids."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from energy import pipeline
from energy.accounts import segment_table, summarize
from energy.pipeline import SimulationOptions, audit, scaled_plant
from gcode.motion import Dwell, Feed, ProgramEnd, Rapid, Spindle, ToolChange
from planner import load_machine
from planner.plan import PlannedSegment, RapidPlan
from planner.trajectory import AxisTrajectory

segment_trajectories = pytest.importorskip("planner.conventional").segment_trajectories

O = (0.0,) * 6


def pose(x=0.0, y=0.0, z=0.0):
    return (x, y, z, 0.0, 0.0, 0.0)


PROGRAM = [
    ToolChange(3, O, 1),
    Spindle("cw", 8000.0, 2),
    Rapid(O, pose(40, 25, 0), 3),
    Feed(pose(40, 25, 0), pose(40, 25, -1), 300.0, 4),
    Feed(pose(40, 25, -1), pose(60, 25, -1), 900.0, 5),
    Rapid(pose(60, 25, -1), pose(60, 25, 5), 6),
    Rapid(pose(60, 25, 5), pose(10, 45, 5), 7),
    Dwell(0.2, pose(10, 45, 5), 8),
    Spindle("off", 0.0, 9),
    Rapid(pose(10, 45, 5), pose(0, 0, 5), 10),
    ProgramEnd("M30", pose(0, 0, 5), 11),
]


def oe_cubic(axis, start_mm, end_mm, n, dt) -> AxisTrajectory:
    m = axis.motor
    k = axis.rad_per_mm
    X = (end_mm - start_mm) * k
    T = n * dt
    u = np.arange(n + 1) * dt / T
    th = start_mm * k + X * (3 * u**2 - 2 * u**3)
    w = X / T * (6 * u - 6 * u**2)
    a = X / T**2 * (6 - 12 * u)
    i = (axis.J_total_kg_m2 * a + axis.gravity_torque_n_m) / m.lambda_v_s_rad
    v = m.R_ohm * i + m.L_h * np.gradient(i, dt) + m.lambda_v_s_rad * w
    return AxisTrajectory(np.arange(n + 1) * dt, th, w, a, i, v, th / k, w / k)


def fake_replan(machine, motion, options=None):
    """Conventional profiles from the planner; traverses replanned as x/y OT + OE cubic for the
    shorter axis (a stand-in for planner.replan, independent of the OT/OE solvers)."""
    tool = None
    for index, seg in enumerate(motion):
        if seg.kind == "tool_change":
            tool = seg.tool
        duration, conv = segment_trajectories(machine, seg)
        ps = PlannedSegment(index=index, segment=seg, conventional=conv, duration_s=duration,
                            tool=tool)
        if seg.kind == "rapid":
            moving = [a for a, s, e in zip("xyz", seg.start, seg.end) if abs(e - s) > 1e-9]
            ps.rapid_class = "single-axis" if len(moving) == 1 else "traverse"
            if ps.rapid_class == "traverse" and seg.line != 10 and {"x", "y"} <= set(conv):
                n = conv["x"].samples - 1
                d = {a: abs(e - s) for a, s, e in zip("xyz", seg.start, seg.end)}
                ot = max(("x", "y"), key=d.get)
                oe = "y" if ot == "x" else "x"
                i_oe = "xyz".index(oe)
                trajs = dict(conv)
                trajs[oe] = oe_cubic(machine.axes[oe], seg.start[i_oe], seg.end[i_oe], n,
                                     machine.sample_time_s)
                ps.eligible = True
                ps.plan = RapidPlan(start_mm=dict(zip("xyz", seg.start)),
                                    end_mm=dict(zip("xyz", seg.end)), duration_s=duration,
                                    roles={ot: "OT", oe: "OE", "z": "still"}, trajectories=trajs,
                                    copper_loss_j={}, conventional_duration_s=duration)
            else:
                ps.reason = ("single-axis: nothing to replan" if ps.rapid_class == "single-axis"
                             else "home move")
                ps.reason_code = "single_axis" if ps.rapid_class == "single-axis" else "no_clearance"
        yield ps


@pytest.fixture
def result(monkeypatch):
    monkeypatch.setattr(pipeline, "_replan", lambda m, motion, options: fake_replan(m, motion))
    calls = []
    machine = load_machine("thesis-dc")
    r = audit(PROGRAM, machine, keep_top=1,
              on_segment=lambda v, ps, t0, sims: calls.append((v, ps.index, t0, dict(sims))))
    return r, calls, machine


def test_on_segment_streams_both_versions_in_order_with_running_time(result):
    r, calls, machine = result
    moving = [i for i, s in enumerate(PROGRAM) if s.kind in ("rapid", "feed", "dwell",
                                                             "tool_change")]
    assert [c[1] for c in calls if c[0] == "original"] == moving
    assert [c[1] for c in calls if c[0] == "replanned"] == moving
    for version in ("original", "replanned"):
        t = 0.0
        for v, index, t0, sims in calls:
            if v != version:
                continue
            assert t0 == pytest.approx(t)
            assert set(sims) == set(machine.axes)
            t += sims["x"].duration_s
    # the machine state is carried: each segment starts where the previous ended
    orig = [c[3] for c in calls if c[0] == "original"]
    for prev, nxt in zip(orig, orig[1:]):
        for a in machine.axes:
            assert nxt[a].position_mm[0] == prev[a].position_mm[-1]
            assert nxt[a].current_a[0] == prev[a].current_a[-1]


def test_accounts_rows_and_balance(result):
    r, calls, machine = result
    acc = r.accounts
    assert len(acc) == len(calls) * len(machine.axes)
    assert set(acc.version) == {"original", "replanned"}
    bal = acc.input_energy_j - acc.copper_loss_j - acc.magnetic_change_j - acc.mech_work_j
    assert np.all(np.abs(bal) <= 1e-9 * np.maximum(acc.copper_loss_j, 1e-9))
    assert acc.loc[acc.line == 3, "replanned"].all()
    assert (acc.loc[acc.line == 6, "reason"] == "single-axis: nothing to replan").all()
    assert acc.loc[acc.line == 3, "tool"].eq(3).all()
    assert acc.loc[acc.line == 3, "spindle_on"].all() and not acc.loc[acc.line == 10,
                                                                        "spindle_on"].any()
    seg = segment_table(acc)
    assert len(seg) == len(calls)
    one = acc[(acc.version == "original") & (acc.segment == 2)]
    row = seg[(seg.version == "original") & (seg.segment == 2)].iloc[0]
    assert row.input_energy_j == pytest.approx(one.input_energy_j.sum())
    assert row.duration_s == pytest.approx(one.duration_s.max())


def test_summary_closed_forms(result):
    r, calls, machine = result
    s = r.summary
    durations = {v: sum(sims["x"].duration_s for vv, _, _, sims in calls if vv == v)
                 for v in ("original", "replanned")}
    spin = {v: sum(sims["x"].duration_s for vv, i, _, sims in calls if vv == v and 2 <= i <= 7)
            for v in ("original", "replanned")}
    for v in ("original", "replanned"):
        assert s["cycle_time_s"][v] == pytest.approx(durations[v])
        assert s["standby_energy_j"][v] == pytest.approx(machine.standby_power_w * durations[v])
        assert s["spindle_energy_j"][v] == pytest.approx(machine.spindle_power_w * spin[v])
        assert s["total_energy_j"][v] == pytest.approx(
            s["axis_energy_j"][v] + s["standby_energy_j"][v] + s["spindle_energy_j"][v])
        cats = s["energy_by_category_j"]
        assert sum(cats[c][v] for c in ("rapids", "feeds", "arcs", "dwell", "tool_change")) == \
            pytest.approx(s["axis_energy_j"][v])
        assert sum(t["time_s"][v] for t in s["by_tool"].values()) == pytest.approx(durations[v])
    assert s["rapids"] == 4 and s["replanned_rapids"] == 2
    assert s["not_replanned"] == {"no_clearance": 1, "single_axis": 1}    # opt-in ones first
    assert s["axis_energy_j"]["replanned"] < s["axis_energy_j"]["original"]
    assert s["savings_pct"] > 0 and s["axis_savings_pct"] > s["savings_pct"]
    assert list(s["by_tool"]) == [3]
    # summarize() on the table alone gives the same totals
    again = summarize(r.accounts, machine)
    for key in ("cycle_time_s", "axis_energy_j", "total_energy_j"):
        assert again[key] == pytest.approx(s[key])


def test_top_rapids_and_records(result):
    r, calls, machine = result
    assert len(r.top_rapids) == 1
    ps, sims = r.top_rapids[0]
    assert set(sims) == {"original", "replanned"} and set(sims["original"]) == set(machine.axes)
    rec = {x.index: x for x in r.segments}
    best = max((x for x in r.segments if x.replanned), key=lambda x: x.saving_j)
    assert ps.index == best.index
    assert rec[2].roles == {"x": "OT", "y": "OE", "z": "still"}
    assert rec[5].reason == "single-axis: nothing to replan"
    assert len(r.segments) == len(PROGRAM)


def test_plant_error_option(monkeypatch):
    monkeypatch.setattr(pipeline, "_replan", lambda m, motion, options: fake_replan(m, motion))
    machine = load_machine("thesis-dc")
    heavy = scaled_plant(machine, inertia_factor=1.1)
    assert heavy.axes["x"].J_total_kg_m2 == pytest.approx(1.1 * machine.axes["x"].J_total_kg_m2)
    nominal = audit(PROGRAM[:4], machine, keep_top=0)
    wrong = audit(PROGRAM[:4], machine, keep_top=0, simulation=SimulationOptions(plant=heavy))
    assert wrong.summary["axis_energy_j"]["original"] > nominal.summary["axis_energy_j"]["original"]


def test_real_pipeline_on_a_sample():
    pytest.importorskip("planner.replan")
    pytest.importorskip("planner.rapid")
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "samples" / "drill_pattern.ngc"
    progress = []
    r = audit(path, "thesis-dc", progress=lambda d, t: progress.append((d, t)))
    s = r.summary
    assert s["rapids"] > 0
    # a plan may exceed a nominal G00 that needs more than V_max (planner.rapid: no executable G00
    # is faster); never by more than a fraction of a percent of the program
    assert s["cycle_time_s"]["replanned"] <= s["cycle_time_s"]["original"] * 1.001
    assert progress and progress[-1][0] == progress[-1][1]
    assert isinstance(r.accounts, pd.DataFrame) and not r.accounts.empty
    for ps, sims in r.top_rapids:
        for a, sim in sims["replanned"].items():
            motor = r.machine.axes[a].motor
            assert np.max(np.abs(sim.voltage_v)) <= motor.V_max_v + 1e-9
            assert abs(sim.final_error_mm) < 0.05


def test_batching_does_not_change_the_results(monkeypatch):
    monkeypatch.setattr(pipeline, "_replan", lambda m, motion, options: fake_replan(m, motion))
    machine = load_machine("thesis-dc")
    batched = audit(PROGRAM, machine, keep_top=2)
    monkeypatch.setattr(pipeline, "BATCH_SEGMENTS", 1)
    single = audit(PROGRAM, machine, keep_top=2)
    pd.testing.assert_frame_equal(batched.accounts, single.accounts)
    assert [p.index for p, _ in batched.top_rapids] == [p.index for p, _ in single.top_rapids]
