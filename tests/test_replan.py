"""replan on real programs: eligible rapids get a plan that ends on target, stays in the box, and is
never slower than an executable G00."""

from __future__ import annotations

import importlib
import itertools
import math

import numpy as np
import pytest

import gcode
import planner
from gcode.motion import AXES, Rapid
from planner.trapezoid import trapezoid_time_s
from planner.replan import ReplanOptions, replan

M = planner.load_machine("thesis-dc")


def _executable_g00_time_s(start, end) -> float:
    """An independent bound: the (5.9)-feasible trapezoid, V_c = (V_max − R·I_max)/λ with
    A = λ·I_max/J (less the gravity torque on z): a G00 a DC drive can actually follow. No
    OT plan may be slower."""
    worst = 0.0
    for k, name in enumerate(AXES[:3]):
        ax = M.axes[name]
        mot = ax.motor
        T0 = abs(ax.gravity_torque_n_m)
        V = (mot.V_max_v - mot.R_ohm * mot.I_max_a) / mot.lambda_v_s_rad
        A = (mot.lambda_v_s_rad * mot.I_max_a - T0) / mot.J_kg_m2
        worst = max(worst, trapezoid_time_s(abs(end[k] - start[k]) * ax.rad_per_mm, V, A))
    return worst


def test_public_surface():
    for name in ("load_machine", "list_presets", "DEFAULT_MACHINE", "plan_rapid", "replan",
                 "ReplanOptions", "RapidPlan", "PlannedSegment", "AxisTrajectory", "Machine"):
        assert getattr(planner, name) is not None
    importlib.import_module("planner.replan")   # the submodule import must not shadow the function
    assert callable(planner.replan) and planner.replan.__name__ == "replan"
    assert callable(planner.plan_rapid)


def test_replan_corpus_program(corpus):
    path = corpus / "fusion360_mach3_heatsink_Rarcs.tap"
    # the first part of the program (to line 2700: ten traverses at the retract height)
    segs = list(itertools.takewhile(lambda s: s.line <= 2700, gcode.interpret(path)))
    out = list(replan(M, segs))
    assert [p.index for p in out] == list(range(len(segs)))
    rapids = [p for p in out if isinstance(p.segment, Rapid)]
    assert all(p.rapid_class is not None and p.reason for p in rapids)
    eligible = [p for p in rapids if p.eligible]
    assert len(eligible) >= 5
    planned = [p for p in eligible if p.plan is not None]
    assert len(planned) == len(eligible), [p.reason for p in eligible if p.plan is None]
    for p in planned:
        seg, plan = p.segment, p.plan
        assert plan.duration_s <= _executable_g00_time_s(seg.start, seg.end) + 1e-9
        assert plan.duration_s <= p.duration_s + 1e-9 or "cannot be followed" in " ".join(plan.checks)
        for k, name in enumerate(AXES[:3]):
            tr = plan.trajectories[name]
            assert tr.position_mm[-1] == pytest.approx(seg.end[k], abs=1e-9)
            lo, hi = sorted((seg.start[k], seg.end[k]))
            assert lo - 1e-9 <= tr.position_mm.min() and tr.position_mm.max() <= hi + 1e-9
        assert "OT" in plan.roles.values()
        assert p.replanned is plan.trajectories
    # every non-rapid keeps its conventional profile; durations add up to a plausible program time
    for p in out:
        if p.conventional:
            lens = {tr.samples for tr in p.conventional.values()}
            assert len(lens) == 1 and math.isclose((lens.pop() - 1) * M.sample_time_s, p.duration_s)


def test_plan_failure_keeps_conventional(tmp_path, monkeypatch):
    import planner.rapid as rapid
    path = tmp_path / "p.ngc"
    path.write_text("G21 G90\nG0 Z10\nG0 X30 Y20\nM30\n")

    def refuse(machine, start, end):
        raise rapid.PlanRejected("test refusal")

    def crash(machine, start, end):
        raise FloatingPointError("boom")

    for fake, words in ((refuse, "test refusal"), (crash, "solver failed (FloatingPointError: boom)")):
        monkeypatch.setattr(rapid, "plan_rapid", fake)
        out = [p for p in replan(M, list(gcode.interpret(path))) if p.rapid_class == "traverse"]
        assert len(out) == 1 and out[0].eligible and out[0].plan is None
        assert words in out[0].reason and "kept the original" in out[0].reason
        assert out[0].replanned is out[0].conventional


def test_tool_tracking(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text("G21 G90\nT1 M6\nG0 Z10\nT2 M6\nG0 X5 Y5\nM30\n")
    out = list(replan(M, list(gcode.interpret(path)), options=ReplanOptions(plan=False)))
    tools = {p.line: p.tool for p in out if p.segment.kind in ("rapid", "tool_change")}
    assert tools[3] == 1 and tools[5] == 2
    tc = [p for p in out if p.segment.kind == "tool_change"]
    assert all(math.isclose(p.duration_s, M.tool_change_time_s) for p in tc)
