"""Rapid classification on small hand-written programs (through the real interpreter)."""

from __future__ import annotations

import pytest

import gcode
import planner
from gcode.motion import Rapid
from planner.classify import ClearanceTracker, classify_move, program_clearance_mm
from planner.replan import ReplanOptions, replan

M = planner.load_machine("thesis-dc")

# A drilling-style program: safe height 15, retract height 5, feed moves at Z -1.
PROGRAM = """%
G21 G90 G17
G0 Z15
G0 X10 Y10
G0 Z5
G1 Z-1 F100
G1 X20 F300
G0 Z5
G0 X40 Y30
G0 Z2
G0 X50 Y40
G0 X60 Y50 Z10
G0 X70 Y60 Z3
G1 X80 Y70 F5000
G1 X90 Y70 Z1 F6000
G0 X0
M30
%
"""


def _run(tmp_path, text=PROGRAM, **opts):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    segs = list(gcode.interpret(path))
    out = list(replan(M, segs, options=ReplanOptions(plan=False, **opts)))
    return {p.line: p for p in out if p.rapid_class is not None}


def test_clearance_from_retracts(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text(PROGRAM)
    # upward rapids end at 15, 5 and 10; all above the cut at Z -1 -> the lowest, 5
    assert program_clearance_mm(gcode.interpret(path)) == pytest.approx(5.0)


def test_classes_and_reasons(tmp_path):
    by_line = _run(tmp_path)
    assert by_line[3].rapid_class == "single-axis" and "nothing to replan" in by_line[3].reason
    assert (by_line[4].rapid_class, by_line[4].eligible) == ("traverse", True)
    assert "Z=15.000 >= clearance 5.000" in by_line[4].reason
    assert (by_line[9].rapid_class, by_line[9].eligible) == ("traverse", True)
    assert by_line[10].rapid_class == "single-axis"
    t = by_line[11]
    assert (t.rapid_class, t.eligible) == ("traverse", False)
    assert t.reason == "traverse below clearance Z=2.000 < 5.000 mm"
    r = by_line[12]
    assert t.reason_code == "below_clearance" and t.reason_values == (2.0, 5.0)
    # the hint names the command-line flag a user types
    assert (r.rapid_class, r.eligible) == ("retract", False) and "--allow-retract" in r.reason
    assert r.reason_code == "retract_not_allowed"
    a = by_line[13]
    assert (a.rapid_class, a.eligible) == ("approach", False) and "--allow-approach" in a.reason
    assert a.reason_code == "approach_not_allowed"
    # G1 moves are not rapids unless the fast-feed threshold says so
    assert 14 not in by_line and 15 not in by_line
    assert by_line[16].rapid_class == "single-axis"


def test_opt_ins(tmp_path):
    by_line = _run(tmp_path, allow_retract=True, allow_approach=True, fast_feed_mm_min=5000.0)
    assert by_line[12].eligible and by_line[13].eligible
    f = by_line[14]
    assert f.rapid_class == "fast-feed" and "F5000" in f.reason
    assert not f.eligible          # a traverse at Z3, below the clearance 5
    g = by_line[15]
    assert g.rapid_class == "fast-feed" and "approach" in g.reason and g.eligible


def test_configured_clearance(tmp_path):
    by_line = _run(tmp_path, clearance_mm=1.0)
    assert by_line[11].eligible and "Z=2.000 >= clearance 1.000" in by_line[11].reason
    by_line = _run(tmp_path, clearance_mm=20.0)
    assert not by_line[4].eligible


def test_streaming_running_clearance(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text(PROGRAM)
    out = {p.line: p for p in replan(M, gcode.interpret(path), options=ReplanOptions(plan=False))
           if p.rapid_class}
    # while streaming the first traverse only knows the retract to 15
    assert out[4].eligible and "clearance 15.000" in out[4].reason
    assert not out[11].eligible and "< 5.000" in out[11].reason


def test_no_clearance_known():
    c = classify_move((0, 0, 2, 0, 0, 0), (5, 5, 2, 0, 0, 0), None)
    assert c.rapid_class == "traverse" and not c.eligible and "no clearance height known" in c.reason


def test_lift_inside_a_pocket_is_not_a_clearance():
    pose = lambda x, y, z: (x, y, z, 0.0, 0.0, 0.0)
    tr = ClearanceTracker()
    from gcode.motion import Feed
    tr.observe(Rapid(pose(0, 0, 0), pose(0, 0, 10), line=1))
    tr.observe(Feed(pose(0, 0, 10), pose(0, 0, 3), 100.0, line=2))      # plunge: no XY, not a cut Z
    tr.observe(Feed(pose(0, 0, 3), pose(20, 0, 3), 300.0, line=3))      # cut at Z3
    tr.observe(Rapid(pose(20, 0, 3), pose(20, 0, 4), line=4))           # a 1 mm lift
    assert tr.clearance_mm == pytest.approx(4.0)
    tr.observe(Feed(pose(20, 0, 4), pose(40, 0, 6), 300.0, line=5))     # cut up to Z6
    assert tr.clearance_mm == pytest.approx(10.0)                      # 4 no longer clears it


def test_rotary_and_single_axis():
    c = classify_move((0, 0, 5, 0, 0, 0), (0, 0, 5, 90.0, 0, 0), 5.0)
    assert c.rapid_class == "single-axis" and "(A)" in c.reason
    c = classify_move((0, 0, 5, 0, 0, 0), (0, 0, 5, 0, 0, 0), 5.0)
    assert c.rapid_class == "single-axis" and "zero-length" in c.reason


def test_fast_feed_program_without_g0(tmp_path):
    """jscut / Haas-desktop style: every positioning move is a G1 at high feed."""
    text = """G21 G90
G1 Z10 F3000
G1 X10 Y10 F3000
G1 Z-1 F200
G1 X20 F500
G1 Z10 F3000
G1 X40 Y30 F3000
M30
"""
    by_line = _run(tmp_path, text)
    assert by_line == {}                     # without the opt-in nothing is a rapid
    by_line = _run(tmp_path, text, fast_feed_mm_min=3000.0)
    assert by_line[3].rapid_class == "fast-feed" and by_line[3].eligible
    assert by_line[7].eligible and "clearance 10.000" in by_line[7].reason


def test_traverse_at_machine_home_z_after_g53_is_eligible():
    """Haas/Fanuc posts retract with G53 G0 Z0 before moving XY: that Z is the machine's home
    height (above any part), whatever zero work offsets make of it; a cut clears it again."""
    from gcode import interpret
    from gcode.source import Source
    from planner import load_machine
    from planner.replan import ReplanOptions, replan

    text = ("G21 G90 G17\nG0 X0 Y0 Z5\nG1 Z-1 F100\nG1 X10 F300\nG53 G0 Z0\nG0 X50 Y40\n"
            "G0 Z5\nG1 Z-1 F100\nG0 X60 Y50\nM30\n")
    planned = list(replan(load_machine("thesis-dc"), interpret(Source.from_text(text, "t.ngc")),
                          options=ReplanOptions(plan=False)))
    by_line = {p.line: p for p in planned if p.rapid_class is not None}
    assert by_line[6].eligible and "machine-home" in by_line[6].reason
    assert not by_line[9].eligible          # at Z-1 after a cut: no longer at home
