"""The interpreter, feature by feature.

Where LinuxCNC's ``rs274`` is installed, each small program is also run through it and the moves
must agree (``tests.rs274``); the expected values written here are computed by hand from the
program text (closed forms), never copied from our own output.
"""

from __future__ import annotations

import math
import re
import textwrap

import pytest

from gcode import (Arc, Dwell, Event, Feed, GCodeError, GCodeErrors, ProgramEnd, Rapid, Settings,
                   Source, Spindle, ToolChange, interpret, read_motion)
from gcode.settings import Tool, load_tool_table
from tests.rs274 import compare, have_rs274, our_moves, parse_canon, run_rs274

needs_rs274 = pytest.mark.skipif(not have_rs274(), reason="LinuxCNC rs274 not installed")


def run(text: str, dialect: str = "linuxcnc", **kw) -> list:
    src = Source.from_text(textwrap.dedent(text).lstrip(), name="t.ngc")
    return [s for s in interpret(src, dialect=dialect, **kw)
            if not (isinstance(s, Event) and s.code == "dialect")]


def moves(text: str, **kw) -> list:
    return our_moves(run(text, **kw))


def ends(text: str, **kw) -> list:
    return [tuple(round(v, 6) for v in m.end[:3]) for m in moves(text, **kw)]


def agree_with_rs274(text: str, tmp_path, tool_table=None, settings=None):
    """Run ``text`` through rs274 and through us; assert the moves agree."""
    if not have_rs274():
        return
    path = tmp_path / "prog.ngc"
    path.write_text(textwrap.dedent(text).lstrip())
    out, err, rc = run_rs274(path, tool_table)
    assert rc == 0 and "error" not in err.lower(), err
    theirs = parse_canon(out)
    ours = our_moves(interpret(path, dialect="linuxcnc", settings=settings or (
        Settings.with_tool_table(tool_table) if tool_table else Settings())))
    problem = compare(theirs, ours, name="prog.ngc")
    assert problem is None, problem


# ------------------------------------------------------------------------------ straight moves
def test_rapid_and_feed_in_mm():
    segs = run("""
        G21 G90
        G0 X1 Y2 Z3
        G1 X4 F120
        M2
    """)
    rapid, feed = [s for s in segs if isinstance(s, (Rapid, Feed))]
    assert rapid.start == (0,) * 6 and rapid.end[:3] == (1, 2, 3) and rapid.line == 2
    assert feed.end[:3] == (4, 2, 3) and feed.feed_mm_min == 120 and feed.line == 3
    assert isinstance(segs[-1], ProgramEnd) and segs[-1].code == "M2"


def test_inch_program_converted_once_to_mm(tmp_path):
    text = """
        G20 G90
        G0 X1 Y0.5
        G1 Z-0.1 F10
        G91 X0.25
        M2
    """
    assert ends(text) == [(25.4, 12.7, 0.0), (25.4, 12.7, -2.54), (31.75, 12.7, -2.54)]
    feed = moves(text)[1]
    assert feed.feed_mm_min == pytest.approx(254.0)
    agree_with_rs274(text, tmp_path)


def test_f_word_is_read_in_the_units_before_a_units_change():
    # LinuxCNC applies F before G20/G21 on the same line (rs274 prints SET_FEED_RATE first)
    segs = run("""
        G21
        G20 F10 G1 X1
        M2
    """)
    feed = next(s for s in segs if isinstance(s, Feed))
    assert feed.feed_mm_min == pytest.approx(10.0)   # 10 mm/min, read while still in G21
    assert feed.end[0] == pytest.approx(25.4)


def _units_events(text: str, dialect: str) -> list:
    return [s for s in run(text, dialect) if isinstance(s, Event) and s.code == "units"]


def test_a_move_before_any_units_word_warns_once_where_the_control_has_no_fixed_default():
    # Fanuc/Haas read such a program in the units of a setting, LinuxCNC in the machine's: the
    # first move that goes somewhere (G0 X0 from X0 reads the same in both) warns, once
    text = """
        G0 X0 Y0
        G91 Z0.15
        X2.5 Y3
        M30
    """
    for dialect, control in (("fanuc", "Haas setting 9"), ("linuxcnc", "machine's units")):
        events = _units_events(text, dialect)
        assert [e.line for e in events] == [2], dialect
        assert "before any G20/G21" in events[0].detail and control in events[0].detail
        assert "25.4" in events[0].detail
    # grbl powers on in G21 (mm), a default the program can rely on; a program that sets its
    # units before it moves, in any dialect, is told nothing
    assert _units_events(text, "grbl") == []
    for dialect in ("fanuc", "linuxcnc", "grbl"):
        assert _units_events("G20\n" + textwrap.dedent(text), dialect) == []
        assert _units_events("G0 X0\nG21 G0 X1\nM30\n", dialect) == []


def test_the_units_warning_leaves_the_motion_as_rs274_reads_it(tmp_path):
    # rs274 without an INI file starts in mm (its USE_LENGTH_UNITS(CANON_UNITS_MM)); the motion
    # after the warning is the same as without it, the hot path on again after the first move
    text = """
        G0 X1 Y2
        G1 X4 F120
        G2 X6 Y4 I1 J1
        M2
    """
    assert ends(text) == [(1.0, 2.0, 0.0), (4.0, 2.0, 0.0), (6.0, 4.0, 0.0)]
    agree_with_rs274(text, tmp_path)
    if have_rs274():
        path = tmp_path / "prog.ngc"
        out = run_rs274(path)[0]
        assert 0 <= out.find("USE_LENGTH_UNITS(CANON_UNITS_MM)") < out.find("STRAIGHT_TRAVERSE")


def test_the_corpus_haas_smiley_program_warns_about_its_units():
    from pathlib import Path
    path = Path("../shared/corpus/hand_haas_training_smiley_g91.nc")
    if not path.exists():
        pytest.skip("corpus not available")
    events = [s for s in interpret(path) if isinstance(s, Event) and s.code in ("dialect",
                                                                                "units")]
    assert events[0].detail.startswith("fanuc")
    assert [e.line for e in events[1:]] == [13]      # Z0.15 in G91 (line 10's X0 Y0 Z0 stays)


def test_incremental_and_absolute(tmp_path):
    text = """
        G21 G90 G0 X10 Y10
        G91 G0 X5 Y-2
        X1
        G90 X0
        M2
    """
    assert ends(text) == [(10, 10, 0), (15, 8, 0), (16, 8, 0), (0, 8, 0)]
    agree_with_rs274(text, tmp_path)


def test_axis_words_with_no_motion_mode_is_an_error_under_linuxcnc():
    with pytest.raises(GCodeError, match="motion mode"):
        run("G21\nX1\nM2\n")
    # Fanuc and grbl power on in G00
    assert ends("G21\nX1\nM30\n", dialect="fanuc") == [(1, 0, 0)]


def test_first_feed_without_f_per_dialect():
    with pytest.raises(GCodeError, match="zero feed rate"):
        run("G21\nG1 X1\nM2\n")
    segs = run("G21\nG1 X1\nM2\n", dialect="grbl", settings=Settings(missing_feed_mm_min=500.0))
    feed = next(s for s in segs if isinstance(s, Feed))
    assert feed.feed_mm_min == 500.0
    assert any(isinstance(s, Event) and s.code == "F" for s in segs)


# -------------------------------------------------------------------------------------- arcs
def test_ijk_arc_centre_and_direction(tmp_path):
    text = """
        G21 G17 G90 G0 X0 Y0
        G2 X10 Y0 I5 J0 F100
        G3 X0 Y0 I-5 J0
        M2
    """
    cw, ccw = moves(text)[1:]
    assert cw.center[:2] == (5, 0) and cw.clockwise and cw.turns == 1
    assert cw.sweep_rad == pytest.approx(-math.pi) and cw.radius_mm == pytest.approx(5)
    assert not ccw.clockwise and ccw.center[:2] == (5, 0)
    agree_with_rs274(text, tmp_path)


def test_r_arcs_short_and_long(tmp_path):
    text = """
        G21 G17 G90 G0 X0 Y0
        G2 X10 Y0 R10 F100
        G2 X0 Y0 R-10
        M2
    """
    short, long_ = moves(text)[1:]
    # chord 10, radius 10: centre on the bisector x=5 at distance sqrt(100-25) below/above
    h = math.sqrt(100 - 25)
    assert short.center[0] == pytest.approx(5) and short.center[1] == pytest.approx(-h)
    assert long_.center[0] == pytest.approx(5) and long_.center[1] == pytest.approx(-h)
    assert abs(short.sweep_rad) == pytest.approx(math.pi / 3)
    assert abs(long_.sweep_rad) == pytest.approx(2 * math.pi - math.pi / 3)
    agree_with_rs274(text, tmp_path)


def test_full_circle_helix_and_p_turns(tmp_path):
    text = """
        G21 G17 G90 G0 X10 Y0 Z0
        G3 X10 Y0 I-10 J0 Z-2 F100
        G3 X10 Y0 I-10 J0 Z-6 P2
        M2
    """
    full, helix2 = moves(text)[1:]
    assert full.sweep_rad == pytest.approx(2 * math.pi) and full.end[2] == -2
    assert helix2.turns == 2 and helix2.sweep_rad == pytest.approx(4 * math.pi)
    agree_with_rs274(text, tmp_path)


@pytest.mark.parametrize("plane,words,center", [
    ("G18", "X10 Z0 I5 K0", (5, 0, 0)),     # ZX plane: I for X, K for Z
    ("G19", "Y10 Z0 J5 K0", (0, 5, 0)),
])
def test_arcs_in_g18_g19(plane, words, center, tmp_path):
    text = f"""
        G21 G90 G0 X0 Y0 Z0
        {plane} G2 {words} F100
        G17 M2
    """
    arc = moves(text)[1]
    assert arc.plane == {"G18": "zx", "G19": "yz"}[plane]
    assert tuple(round(v, 9) for v in arc.center[:3]) == center
    agree_with_rs274(text, tmp_path)


def test_arc_end_off_its_circle_names_both_radii():
    with pytest.raises(GCodeError) as info:
        run("G21 G0 X0 Y0\nG2 X10 Y0 I4 J0 F100\nM2\n")
    msg = str(info.value)
    assert "r1=4.0000" in msg and "r2=6.0000" in msg and info.value.line == 2


def test_arc_within_linuxcnc_tolerance_is_accepted():
    # |r1 - r2| = 0.01 mm < 0.028 mm (LinuxCNC's CENTER_ARC_RADIUS_TOLERANCE_MM)
    arc = moves("G21 G0 X0 Y0\nG2 X10.01 Y0 I5 J0 F100\nM2\n")[1]
    assert isinstance(arc, Arc)


def test_freecad_k0_on_a_g17_arc_is_accepted_by_grbl_and_fanuc_refused_as_by_rs274():
    """rs274 stops on ``G17 G2 .. K0`` ("K word given for arc in xy plane", also on K1, and on
    I0 in G19, J0 in G18); the linuxcnc dialect does too, with a hint."""
    for dialect in ("grbl", "fanuc"):
        arc = moves("G21 G0 X0 Y0\nG2 X10 Y0 I5 J0 K0 F100\nM2\n", dialect=dialect)[1]
        assert isinstance(arc, Arc)
    with pytest.raises(GCodeError, match=r"K word given .* XY plane \(rs274 refuses K0 too; "
                                         r"--dialect grbl"):
        run("G21 G0 X0 Y0\nG2 X10 Y0 I5 J0 K0 F100\nM2\n")
    with pytest.raises(GCodeError, match="K word given for an arc in the XY plane") as info:
        run("G21 G0 X0 Y0\nG2 X10 Y0 I5 J0 K1 F100\nM2\n")
    assert "refuses" not in str(info.value)                 # (the hint is for K0 only)
    with pytest.raises(GCodeError, match="I word given for an arc in the YZ plane"):
        run("G21 G19 G0 Y0 Z0\nG2 Y10 Z0 J5 K0 I0 F100\nM2\n")


def test_inverse_time_feed():
    feed = moves("G21 G0 X0\nG93 G1 X30 F2\nM2\n")[1]
    # 30 mm in 1/2 minute: 60 mm/min
    assert feed.inverse_time and feed.feed_mm_min == pytest.approx(60.0)
    with pytest.raises(GCodeError, match="G93"):
        run("G21 G93\nG1 X1 F2\nX2\nM2\n")


# ---------------------------------------------------------------------------- canned cycles
def test_g81_expansion_g99_and_modal_xy_lines(tmp_path):
    text = """
        G21 G90 G0 X0 Y0 Z10
        G99 G81 X1 Y1 Z-2 R2 F50
        X3
        G80
        M2
    """
    ms = moves(text)
    got = [(type(m).__name__, tuple(round(v, 6) for v in m.end[:3])) for m in ms[1:]]
    assert got == [("Rapid", (1, 1, 10)), ("Rapid", (1, 1, 2)), ("Feed", (1, 1, -2)),
                   ("Rapid", (1, 1, 2)),                      # G99: back to R
                   ("Rapid", (3, 1, 2)), ("Feed", (3, 1, -2)), ("Rapid", (3, 1, 2))]
    assert all(m.origin == "cycle" for m in ms[1:])
    agree_with_rs274(text, tmp_path)


def test_g98_returns_to_the_start_height(tmp_path):
    text = """
        G21 G90 G0 X0 Y0 Z10
        G98 G81 X1 Y1 Z-2 R2 F50
        X3
        G80 M2
    """
    assert ends(text)[4] == (1, 1, 10)
    agree_with_rs274(text, tmp_path)


def test_g83_pecks_retract_to_r_and_g73_backs_off(tmp_path):
    text = """
        G21 G90 G0 X0 Y0 Z5
        G99 G83 X0 Y0 Z-3 R1 Q1.5 F50
        G73 X5 Y0 Z-3 R1 Q1.5
        G80 M2
    """
    ms = moves(text)
    g83 = [m for m in ms if m.line == 2]
    # R=1, Q=1.5: pecks to -0.5, -2.0, then -3 (last); rapid back to R, down to depth + 0.254
    zs = [round(m.end[2], 6) for m in g83]
    assert zs == [5, 1, -0.5, 1, -0.246, -2.0, 1, -1.746, -3, 1]
    g73 = [m for m in ms if m.line == 3]
    zs = [round(m.end[2], 6) for m in g73]
    assert zs == [1, -0.5, -0.246, -2.0, -1.746, -3, 1]
    agree_with_rs274(text, tmp_path)


def test_g82_g85_g89_and_repeats_in_g91(tmp_path):
    text = """
        G21 G90 G0 X0 Y0 Z5
        G99 G82 X1 Z-1 R1 P0.5 F50
        G85 X2 Z-1 R1
        G89 X3 Z-1 R1 P0.25
        G98 G85 X4 Z-1 R1
        G98 G89 X5 Z-1 R0 P1
        G91 G81 X2 Z-2 R-4 L3
        G90 G80 M2
    """
    segs = run(text)
    dwells = [s.seconds for s in segs if isinstance(s, Dwell)]
    assert dwells == [0.5, 0.25, 1.0]
    g85 = [m for m in our_moves(segs) if m.line == 3]
    assert isinstance(g85[-2], Feed) and g85[-2].end[2] == 1     # G85 feeds out to R
    g98 = [m for m in our_moves(segs) if m.line == 5]
    assert g98[0].end[:3] == (4, 0, 5)     # G98: back at the height before the first cycle
    g91 = [m for m in our_moves(segs) if m.line == 7]
    assert [round(m.end[0], 6) for m in g91 if isinstance(m, Feed)] == [7, 9, 11]
    agree_with_rs274(text, tmp_path)


def test_cycle_needs_z_the_first_time():
    with pytest.raises(GCodeError, match="Z value unspecified"):
        run("G21 G0 Z5\nG81 X1 R1 F10\nM2\n")


def test_polar_bolt_circle(tmp_path):
    # LinuxCNC's hole-circle sample: six holes 60 degrees apart at radius 1.5
    text = """
        G20 G17 G90
        G0 X1.5 Y0 Z0
        G91 G81 R.1 Z-.5 ^60 L6 F10
        M2
    """
    holes = [m.end[:2] for m in moves(text) if isinstance(m, Feed)]
    for k, (x, y) in enumerate(holes, 1):
        assert x == pytest.approx(1.5 * 25.4 * math.cos(math.radians(60 * k)), abs=1e-9)
        assert y == pytest.approx(1.5 * 25.4 * math.sin(math.radians(60 * k)), abs=1e-9)
    agree_with_rs274(text, tmp_path)


# ---------------------------------------------------------------------- offsets and frames
def test_work_offsets_from_settings_g10_and_g92(tmp_path):
    settings = Settings(work_offsets={2: (100.0, 50.0, -10.0, 0, 0, 0)})
    text = """
        G21 G90
        G55 G0 X1 Y1 Z1
        G54 G0 X1 Y1
        G10 L2 P1 X5 Y5
        G0 X0 Y0
        G92 X0 Y0
        G0 X1
        G92.1
        G0 X1
        M2
    """
    assert ends(text, settings=settings) == [(101, 51, -9), (1, 1, -9), (5, 5, -9), (6, 5, -9),
                                             (6, 5, -9)]
    agree_with_rs274(text, tmp_path)      # rs274 starts with zero offsets


def test_g10_l20_and_g53_machine_moves(tmp_path):
    text = """
        G21 G90 G0 X10 Y10
        G10 L20 P1 X0 Y0
        G0 X1 Y1
        G53 G0 X0 Y0
        M2
    """
    assert ends(text) == [(10, 10, 0), (11, 11, 0), (0, 0, 0)]
    agree_with_rs274(text, tmp_path)


def test_g28_g30_via_the_intermediate_point(tmp_path):
    settings = Settings(g28_position=(0, 0, 50, 0, 0, 0), g30_position=(0, 0, 0, 0, 0, 0))
    text = """
        G21 G90 G0 X10 Y20 Z5
        G28 Z10
        G30
        M2
    """
    ms = moves(text, settings=settings)
    assert [round(v, 6) for v in ms[1].end[:3]] == [10, 20, 10] and ms[1].origin == "g28"
    assert [round(v, 6) for v in ms[2].end[:3]] == [10, 20, 50]          # only Z goes home
    assert [round(v, 6) for v in ms[4].end[:3]] == [0, 0, 0] and ms[4].origin == "g30"
    agree_with_rs274(text, tmp_path)          # rs274: stored positions are zero


def test_tool_length_offset_from_the_tool_table(tmp_path):
    tbl = tmp_path / "tools.tbl"
    # rs274 without an INI file reads its tool table in inches
    tbl.write_text("T1 P1 Z1.0 D0.25 ;\nT2 P2 Z-0.125 D0 ;\n")
    tools = load_tool_table(tbl, units_mm_per_unit=25.4)
    assert tools[1] == Tool(1, z_offset_mm=25.4, diameter_mm=6.35)
    text = """
        G21 G90
        T1 M6
        G43 H1 G0 Z0
        G49 G0 Z0
        G43 H2 G0 Z1
        M2
    """
    segs = run(text, settings=Settings(tools=tools))
    assert any(isinstance(s, ToolChange) and s.tool == 1 for s in segs)
    assert [m.end[2] for m in our_moves(segs)] == pytest.approx([25.4, 0.0, -2.175])
    agree_with_rs274(text, tmp_path, tool_table=tbl, settings=Settings(tools=tools))


def test_cutter_compensation_entry_move_ends_one_radius_left_of_its_end():
    # LinuxCNC's entry move: to the programmed end plus one radius perpendicular to the move
    segs = run("G21 G0 X0 Y0\nG41 D1 G1 X10 F100\nG40\nG1 X20\nM2\n",
               settings=Settings(tools={1: Tool(1, diameter_mm=6.0)}))
    ms = our_moves(segs)
    assert ms[1].end[:2] == pytest.approx((10, 3)) and ms[2].start[:2] == pytest.approx((10, 3))
    assert ms[2].end[:2] == pytest.approx((20, 0))


# ----------------------------------------------------------------------------- modal rules
@pytest.mark.parametrize("line,what", [("G0 G1 X1", "motion"), ("G90 G91 X1", "distance"),
                                       ("G20 G21", "units"), ("M3 M4", "spindle"),
                                       ("G17 G18", "plane")])
def test_one_code_per_modal_group(line, what):
    with pytest.raises(GCodeError, match=what) as info:
        run(f"G21\n{line}\nM2\n")
    assert info.value.line == 2 and info.value.col > 0


def test_m7_and_m8_together_are_allowed():
    segs = run("G21\nM7 M8\nM9\nM2\n")
    cool = [s for s in segs if s.kind == "coolant"]
    assert (cool[0].mist, cool[0].flood) == (True, True) and (cool[1].mist, cool[1].flood) == (
        False, False)


def test_spindle_dwell_events_and_text_after_m30():
    segs = run("""
        G21 S1200 M3
        G4 P1.5
        G61
        G64 P0.01
        M0
        M30
        this is not G-code at all
    """)
    assert Spindle("cw", 1200, 1) in segs
    assert any(isinstance(s, Dwell) and s.seconds == 1.5 for s in segs)
    codes = [s.code for s in segs if isinstance(s, Event)]
    assert codes == ["G61", "G64", "M0"]
    assert isinstance(segs[-1], ProgramEnd) and segs[-1].code == "M30"


def test_unknown_codes_per_dialect():
    with pytest.raises(GCodeError, match="unknown M code M31"):
        run("G21\nM31\nM30\n")
    segs = run("G21\nM31\nM30\n", dialect="fanuc")
    assert any(isinstance(s, Event) and s.code == "M31" for s in segs)
    with pytest.raises(GCodeError, match="unknown G code G12.3") as info:
        run("G21\nG12.3 X1\nM2\n")
    assert info.value.col == 1


def test_missing_program_end_and_eof():
    segs = run("G21\nG0 X1\n")
    assert isinstance(segs[-1], ProgramEnd) and segs[-1].code == "EOF"


def test_errors_collect_reports_every_bad_line():
    with pytest.raises(GCodeErrors) as info:
        list(interpret(Source.from_text("G21\nG0 X1 Y\nG2 X9 I1 F1\nG0 X2\nG1 G0 X3\nM2\n"),
                       dialect="linuxcnc", errors="collect"))
    assert [e.line for e in info.value.errors] == [2, 3, 5]


#: Lines that raise after changing modal state or queueing events in the order the codes run
#: (feed, units, distance mode, plane, feed mode, motion mode, cycle words, offsets).
_BAD_BLOCKS = [
    "G2 X10 Y0 R5 I1 F300",              # arc with both R and I/J, after its F
    "G2 X10 Y0 R5 I1",                   # the same without F
    "G3 X1 Y1 I5 F300",                  # end off the circle: the hot arc shape
    "G91 G2 X1 Y1 F300",                 # no centre, after G91 and F
    "G20 G2 X1 I1 R1 F10",               # after G20
    "G18 G2 X1 I1 R1",                   # after G18
    "G93 G1 X3",                         # inverse time without F, after G93
    "G80 X5 F200",                       # axis words with G80 (motion mode would be cancelled)
    "G91 G53 G0 X1",                     # G53 in G91, after G91
    "G81 X1 Y1 R1 F50",                  # cycle without Z the first time, after F and G81
    "G82 X1 Y1 Z-1 R1 F50",              # G82 without P
    "S900 M3 M8 G92 G1 X3",              # G92 and G1 both use the axis words, after S M3 M8
    "G10 L2 P1 G1 X3",                   # the same with G10
    "(MSG, hello) G4",                   # G4 without P, after the message
]


@pytest.mark.parametrize("bad", _BAD_BLOCKS)
def test_a_block_that_raises_changes_nothing(bad, tmp_path, monkeypatch):
    """grbl's order inside a block (``grbl/gcode.c``: copy the modal state, read the words,
    check everything, execute): under ``errors="collect"`` a bad line yields nothing and changes
    no state, so the program gives exactly the motion of the same program with that line blank,
    on the hot paths and on the general path."""
    head = ["G21 G90 G17 G94", "G0 X0 Y0 Z1", "S500 M3", "G1 X1 F100"]
    tail = ["X2 Y2", "G1 X3 Y3", "G0 X5 Y5 Z5", "G2 X7 Y5 I1 J0", "G81 X1 Y1 Z-1 R1", "X2",
            "G80", "G0 X0 Y0", "M2"]
    with_bad = tmp_path / "bad.ngc"
    with_bad.write_text("\n".join(head + [bad] + tail) + "\n")
    blank = tmp_path / "blank.ngc"
    blank.write_text("\n".join(head + [""] + tail) + "\n")
    bad_line = len(head) + 1
    for hot in (True, False):
        from gcode.interpreter import Interpreter
        monkeypatch.setattr(Interpreter, "hot_path", hot)
        got = []
        with pytest.raises(GCodeErrors) as info:
            for seg in interpret(with_bad, dialect="linuxcnc", errors="collect"):
                got.append(seg)
        assert [e.line for e in info.value.errors] == [bad_line], (bad, hot)
        assert got == list(interpret(blank, dialect="linuxcnc")), (bad, hot)


def test_the_saved_state_is_every_modal_attribute():
    """``_save``/``_rollback`` (and the hot loop's save with ``_rollback_move``) list the
    attributes by hand, for speed: they must be exactly ``MODAL_STATE`` (``MOVE_STATE``), in
    order."""
    from gcode.interpreter import Interpreter
    from gcode.state import MODAL_STATE, MOVE_STATE
    it = Interpreter(Source.from_text("M2\n"), "linuxcnc", Settings(), False)
    def save_move():
        return tuple(getattr(it, name) for name in MOVE_STATE) + (len(it.out),)

    for names, save, rollback in ((MODAL_STATE, it._save, it._rollback),
                                  (MOVE_STATE, save_move,
                                   lambda saved: it._rollback_move(saved, (0.0,) * 6, None, 0.0))):
        assert set(MOVE_STATE) <= set(MODAL_STATE)
        before = {name: object() for name in names}
        for name, value in before.items():
            setattr(it, name, value)
        saved = save()
        assert saved[:-1] == tuple(before.values())
        for name in names:
            setattr(it, name, object())
        rollback(saved)
        assert all(getattr(it, name) is value for name, value in before.items())
    # the hot loop's save, written out for speed
    import inspect
    from gcode.line_shapes import HotPath
    assert ("saved = " + ", ".join(f"self.{name}" for name in MOVE_STATE) + ", len(out)"
            in inspect.getsource(HotPath._hot_call))


# ------------------------------------------------------------------------ LinuxCNC O-words
def test_oword_sub_call_if_while_repeat(tmp_path):
    text = """
        G21 G90 F100
        o100 sub
          G0 X#1 Y#2
          o101 if [#3 GT 0]
            G1 Z-#3
          o101 else
            G1 Z-9
          o101 endif
        o100 endsub
        o100 call [1] [2] [3]
        o100 call [4] [5] [0]
        #10 = 0
        o200 while [#10 LT 3]
          G0 X[#10 * 10]
          #10 = [#10 + 1]
        o200 endwhile
        o300 repeat [2]
          G91 G0 X1
        o300 endrepeat
        G90
        o400 do
          #10 = [#10 - 1]
          o401 if [#10 EQ 1]
            o400 break
          o401 endif
        o400 while [#10 GT 0]
        G0 Y#10
        M2
    """
    assert ends(text) == [(1, 2, 0), (1, 2, -3), (4, 5, -3), (4, 5, -9), (0, 5, -9),
                          (10, 5, -9), (20, 5, -9), (21, 5, -9), (22, 5, -9), (22, 1, -9)]
    agree_with_rs274(text, tmp_path)


def test_oword_locals_are_restored_after_a_call():
    text = """
        G21 G90
        #1 = 7
        o1 sub
          #1 = 99
        o1 endsub
        o1 call [5]
        G0 X#1
        M2
    """
    assert ends(text) == [(7, 0, 0)]


def test_runaway_loop_is_stopped_naming_the_loop_line():
    with pytest.raises(GCodeError) as info:
        run("G21\n#1=0\no10 while [1]\n#1=[#1+1]\no10 endwhile\nM2\n",
            settings=Settings(loop_limit=500))
    assert info.value.line == 3 and "o10" in str(info.value) and "500" in str(info.value)


def test_external_subroutine_only_from_the_programs_folder(tmp_path):
    (tmp_path / "hop.ngc").write_text("o<hop> sub\nG0 X#1\no<hop> endsub\n")
    main = tmp_path / "main.ngc"
    main.write_text("G21\no<hop> call [3]\nM2\n")
    assert [m.end[0] for m in our_moves(interpret(main, dialect="linuxcnc"))] == [3]
    with pytest.raises(GCodeError, match="unknown subroutine"):
        list(interpret(Source.from_text("G21\no<../hop> call\nM2\n", name=str(main)),
                       dialect="linuxcnc"))


# ------------------------------------------------------------------------ Fanuc / Haas
def test_fanuc_m98_m99_subprogram_after_m30():
    text = """
        %
        O1000
        G21 G90 G0 X0 Y0 Z1
        M98 P2000 L2
        G0 X5
        M30
        O2000
        G91 G1 Z-1 F100
        G90
        M99
        %
    """
    assert ends(text, dialect="fanuc") == [(0, 0, 1), (0, 0, 0), (0, 0, -1), (5, 0, -1)]


def test_fanuc_macro_b_while_if_goto_and_g65_args():
    text = """
        O0001
        G21 G90
        #100 = 0
        WHILE [#100 LT 3] DO1
          G0 X#100
          #100 = [#100 + 1]
        END1
        IF [#100 EQ 3] GOTO 50
        G0 Y99
        N50 G65 P9000 A7. B2.
        M30
        O9000
        G0 Y[#1 * #2]
        M99
    """
    assert ends(text, dialect="fanuc") == [(0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 14, 0)]


def test_fanuc_m97_local_subprogram_and_system_variable():
    text = """
        O0002
        G21 G90 G10 L2 P1 X12.5
        G0 X#5221
        M97 P100
        M30
        N100 G0 Y3
        M99
    """
    assert ends(text, dialect="fanuc") == [(25, 0, 0), (25, 3, 0)]


def test_fanuc_dwell_units():
    segs = run("O1\nG21\nG04 P500\nG04 P1.5\nG04 X2.\nM30\n", dialect="fanuc")
    assert [s.seconds for s in segs if isinstance(s, Dwell)] == [0.5, 1.5, 2.0]


def test_grbl_dollar_lines_are_events():
    segs = run("$H\nG21 G0 X1\n$X\nM2\n", dialect="grbl")
    codes = [s.code for s in segs if isinstance(s, Event)]
    assert codes[:2] == ["$H", "$X"]


# ------------------------------------------------------------------- dialect and streaming
@pytest.mark.parametrize("text,dialect", [
    ("O1234 (PART)\nG20\nM30\n", "fanuc"),
    ("G21\nM98 P100\nM30\n", "fanuc"),
    ("#100=1\nIF [#100 EQ 1] GOTO 10\nN10 M30\n", "fanuc"),
    ("$H\nG21\n", "grbl"),
    ("o100 sub\no100 endsub\nG21\nM2\n", "linuxcnc"),
    ("G21 G0 X1\nM2\n", "linuxcnc"),
])
def test_dialect_detection_is_reported_first(text, dialect):
    first = next(interpret(Source.from_text(text)))
    assert isinstance(first, Event) and first.code == "dialect"
    assert first.detail.split()[0] == dialect


def test_interpret_streams_and_read_motion_lists(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text("G21 F100\n" + "".join(f"G1 X{i % 50} Y{i % 7}\n" for i in range(2000))
                    + "M2\n")
    it = interpret(path)
    assert iter(it) is it                       # a generator, not a list
    assert len(read_motion(path)) == len(list(interpret(path)))


def test_hot_path_segments_equal_normally_built_ones():
    from gcode.segment_build import new_feed, new_rapid
    a, b = (1.0, 2.0, 3.0, 0.0, 0.0, 0.0), (4.0, 5.0, 6.0, 0.0, 0.0, 0.0)
    assert new_rapid(a, b, 7) == Rapid(a, b, 7)
    assert new_rapid(a, b, 7, "cycle") == Rapid(a, b, 7, "cycle")
    assert new_feed(a, b, 120.0, 8) == Feed(a, b, 120.0, 8)
    assert new_feed(a, b, 1.0, 8, "cycle", True) == Feed(a, b, 1.0, 8, "cycle", True)
    assert repr(new_feed(a, b, 120.0, 8)) == repr(Feed(a, b, 120.0, 8))
    from dataclasses import FrozenInstanceError
    from gcode.segment_build import new_arc
    arc = new_arc(a, b, a, "zx", True, 2, 90.0, 9, True)
    assert arc == Arc(a, b, a, "zx", True, 2, 90.0, 9, True)
    assert hash(arc) == hash(Arc(a, b, a, "zx", True, 2, 90.0, 9, True))
    assert repr(arc) == repr(Arc(a, b, a, "zx", True, 2, 90.0, 9, True))
    for seg in (arc, new_rapid(a, b, 7), new_feed(a, b, 1.0, 8)):
        assert type(seg) in (Arc, Rapid, Feed)    # the real class, not the twin
        with pytest.raises(FrozenInstanceError):
            seg.line = 1


def test_hot_path_and_general_path_agree():
    # the same moves written so that every line takes the general path (a comment-free O-word
    # program would too); here a no-op parameter assignment on each line forces it
    lines = ["G21 G90 F300", "G0 X1 Y2", "G1 X3 Z-1", "Y4 F200", "G0 Z5", "X-2.5 Y0.5",
             "G91 G1 X1 Y1", "G90 G0 X0 Y0 Z0"]
    fast = moves("\n".join(lines) + "\nM2\n")
    slow = moves("\n".join(line + " #999=0" for line in lines) + "\nM2\n")
    assert fast == slow


def _run_with_hot_path(path, hot: bool, monkeypatch, **kw) -> list:
    """Every segment of a program (or the error it stops with), with the interpreter's hot paths
    on, or off (every line through the parser and the general path)."""
    from gcode.interpreter import Interpreter
    monkeypatch.setattr(Interpreter, "hot_path", hot)
    out = []
    try:
        for seg in interpret(path, **kw):
            out.append(seg)
    except (GCodeError, GCodeErrors) as exc:
        out.append(("error", str(exc)))
    return out


def test_hot_paths_equal_the_general_path_on_every_corpus_program(corpus, monkeypatch):
    """The plain-line loop and _fast/_fast_words must mean exactly what the parser + general path
    mean: identical segments (values, lines, order) and errors on every real program."""
    from tests.conftest import corpus_files
    checked = 0
    for path in corpus_files():
        for errors in ("raise", "collect"):
            hot = _run_with_hot_path(path, True, monkeypatch, errors=errors)
            general = _run_with_hot_path(path, False, monkeypatch, errors=errors)
            assert hot == general, (path.name, errors)
            checked += len(hot)
            if not isinstance(hot[-1], tuple):
                break               # no error: "collect" would run the same
    assert checked > 100_000


@pytest.mark.parametrize("seed", [1, 2])
def test_hot_paths_equal_the_general_path_on_a_generated_program(seed, tmp_path, monkeypatch):
    """The benchmark's CAM-style program (arcs both forms, G81/G83 with modal X/Y lines, N
    numbers, comments, tool changes): the same segments either way."""
    import subprocess
    import sys
    from tests.conftest import ROOT
    path = tmp_path / "gen.ngc"
    subprocess.run([sys.executable, str(ROOT / "bench" / "gen_program.py"), "20000", str(path),
                    "--seed", str(seed)], check=True)
    hot = _run_with_hot_path(path, True, monkeypatch, dialect="linuxcnc")
    assert len(hot) > 40_000 and not isinstance(hot[-1], tuple)
    assert hot == _run_with_hot_path(path, False, monkeypatch, dialect="linuxcnc")


@pytest.mark.parametrize("text", [
    "G21 G90\nG1 X1 F0\nM2\n",                      # zero feed: the general path's error
    "G21 G90\nF100\nX1 Y2\nM2\n",                   # axis words with no motion mode yet
    "G21 G90 F100\nG1 X1 X2\nM2\n",                  # repeated word
    "G21 G90 F100\nG1 G0 X1\nM2\n",                  # two motion codes
    "G21 G90 F100\nG0 X1\nG1\nG0\nF200\nF200\nG2 X3 I1\nX5 I1\nG1 X0 Y0\nM2\n",
    "G20 G91 F10\ng1 x1 y.5\nX-1 Z+.25 F20\nG90 G0 X0\nM2\n",
    "G21 G90 F100 G81 X1 Y1 Z-1 R1\nX2\nY3 F50\nG80\nX4\nM2\n",
    "G21 G90 G55 G10 L2 P2 X10\nG0 X1 A30\nG1 B5 C6 F100\nM2\n",
    "G21 G90 G10 L2 P1 X1 A10 B20 C30\nG54 G0 X1 A1\nG1 Y2 B2 F100\nZ3 C3\nG20 X1 A1 B1 C1\nM2\n",
    "G21 G90 F100\nG1 X1\n",                          # no program end: EOF
    "G21 G90\nG01 X1 F100\nG00 Y2\nG1X3Y4Z5F200\nN7G0X0 \nG0 Z1 F100\nG1\nF300\nM2\n",
    "G21 G90 F100\nG1 X1.5.5\nG1 X 2\nG1 Y-.5 Z+.5\nG10 L20 P1 X0\nG0 X1\nM2\n",
    "G21 G91 F100\nG1 X1 Y1\nX1\nG90 X1\nG20 X1 Y1 Z1 F10\nG0 X0\nM2\n",
    "G21 G90\nG1 X1 F0\nM2\n",
    "G21 G90\nG2 X1 Y1 F100\nM2\n",                  # an arc without centre: error after F
    "G21 G90 F100\n(a)\nN5 (b)\n  n6(c)\t\n(MSG, hi)\nN7 ( msg,lo)\n(x (y))\n(z)(w)\nG1 X1 (c)\n"
    "/(d)\n(\u00e9t\u00e9)\nM2\n",
    "G21 G90 F100 G0 Z5\nG81 X1 Z-1 R1\nX2 Y1\nZ-2 R2 F50\nX3 R-3 F70\nM2\n",  # R below Z
    "G21 G90 F100 G0 Z5\nG98 G83 X1 Z-1 R1 Q.4\nX2 Q.3\nN9 Y2 F80\nG99 G73 X0 Z-2 R1 Q1\n"
    "X1\nG82 X2 Z-1 R1 P.5\nX3\nY3 P1\nG80\nX0 Y0\nM2\n",
    "G21 G91 F100 G0 Z5\nG81 X1 Z-1 R-1\nX1\nY1 Z-2\nG90 G80\nM2\n",
    "G20 G90 F10 G0 Z1\nG81 X.1 Z-.1 R.1\nX.2 Y.1\nG80\nM2\n",
    "G21 G90 F100\nG3 X1 Y1 I5 F200\nM2\n",           # end not on the circle
    "G21 G90 F100\nG2 X1 R0.1\nM2\n",                 # radius too small
    "G21 G90 F100\nG2 X1 I1 R1\nM2\n",                # both forms
    "G21 G90 F100\nG18 G2 X2 Z0 I1\nX4 I1 K0\nG19 G3 Y2 Z0 J1\nG17 G91 G2 X2 I1\nM2\n",
    "G20 G90 F10\nG2 X1 Y1 J1\nX2 Y0 I1 J-1 F20\nN5 G3 X1 Y1 R1\nG1 X0\nM2\n",
    "G21 G90 G10 L2 P1 X1 Y2 Z3\nG54 G0 X1 Y1 Z1\nG1 X2 Y2 Z2 F100\nY3\nZ4\nM2\n",
    "G21 G90 F100\nG2 X2 Y0 I1 J0\nX4 Y0 I1\nG1 X5\nG3 X7 R1\nX9 R1\nM2\n",
    "G21 G90 F100\nG2 X2 I1\nJ1\nR1\nK1\nF50\nG81 X2 Z-1 R1\nI1\nR2\nQ1\nF60\nG80\nM2\n",
    # line numbers
    "G21 G90 F100\nN10 G1 X1\nN 20 X2\nn30 x3\nN40\nN50 N60 X4\nN-70 X5\nN80.5 X6\nX7 N90\nM2\n",
    "G21 G90 F100\nN10G1X1Y2\nN20 G80\nN30 G2 X3 I1\nN40 (c)\nN50 G0 X0\nM2\n",
])
def test_hot_paths_equal_the_general_path_on_edge_cases(text, tmp_path, monkeypatch):
    path = tmp_path / "e.ngc"
    path.write_text(text)
    for errors in ("raise", "collect"):
        hot = _run_with_hot_path(path, True, monkeypatch, dialect="linuxcnc", errors=errors)
        assert hot == _run_with_hot_path(path, False, monkeypatch, dialect="linuxcnc",
                                         errors=errors), (text, errors)


def _run_with_move_runs(path, **kw) -> tuple:
    """:func:`_run_with_hot_path` (hot paths on) with ``move_runs``: each ``MoveRun`` replaced by
    its segments; and the number of runs."""
    from gcode.motion import MoveRun
    out = []
    runs = 0
    try:
        for seg in interpret(path, move_runs=True, **kw):
            if seg.__class__ is MoveRun:
                assert seg.bases and all(len(leg.levels) == len(leg.feeds) for leg in seg.legs)
                assert seg.end == seg.segments()[-1].end
                out.extend(seg.segments())
                runs += 1
            else:
                out.append(seg)
    except (GCodeError, GCodeErrors) as exc:
        out.append(("error", str(exc)))
    return out, runs


def test_move_runs_are_the_segments_of_the_stream_without_them(corpus, tmp_path, monkeypatch):
    """``interpret(..., move_runs=True)``: a drilling hole's moves in columns, the same moves
    (values, starts, lines, order, errors) as without, on every corpus program, the benchmark's
    generated program and the edge cases of the hot paths (cycles that raise, G98/G99, L
    repeats, G91, every plane, a rotary axis)."""
    import subprocess
    import sys
    from tests.conftest import ROOT, corpus_files
    monkeypatch.setattr("gcode.interpreter.Interpreter.hot_path", True)
    runs = 0
    gen = tmp_path / "gen.ngc"
    subprocess.run([sys.executable, str(ROOT / "bench" / "gen_program.py"), "20000", str(gen)],
                   check=True)
    edge = []
    for k, text in enumerate([
            "G21 G90 F100 G0 Z5\nG98 G83 X1 Z-1 R1 Q.4\nX2 Q.3\nN9 Y2 F80\nG99 G73 X0 Z-2 R1 Q1\n"
            "X1\nG82 X2 Z-1 R1 P.5\nX3\nY3 P1\nG85 X4 Z-1 R1\nG80\nX0 Y0\nM2\n",
            "G21 G90 F100 G0 Z5\nG81 X1 Z-1 R1\nX2 Y1\nZ-2 R2 F50\nX3 R-3 F70\nX4\nM2\n",
            "G21 G91 F100 G0 Z5\nG81 X1 Z-1 R-1 L3\nX1\nY1 Z-2\nG90 G80\nM2\n",
            "G21 G90 F100 G0 Z5 A30\nG18 G81 X1 Y-1 Z1 R1\nG19 G83 Y1 X-1 Z2 R1 Q.5\nG80\nM2\n",
            "G21 G90 G93 G0 Z5\nG81 X1 Z-1 R1 F2\nX2 F3\nG80\nM2\n",
            "G21 G90 F100 G0 Z5\nG81 X1 Z-1 R1\nG10 L2 P1 R30\nG81 X2 Z-1 R1\nM2\n"]):
        edge.append(tmp_path / f"edge{k}.ngc")
        edge[-1].write_text(text)
    # (the corpus programs with a canned cycle: the others have no runs)
    cycles = re.compile(rb"G0?(73|8[1-9])(?![0-9.])", re.IGNORECASE)
    drilled = [p for p in corpus_files() if cycles.search(p.read_bytes())]
    assert len(drilled) >= 5
    for path in [*drilled, gen, *edge]:
        for errors in ("raise", "collect"):
            expected = _run_with_hot_path(path, True, monkeypatch, errors=errors)
            got, n = _run_with_move_runs(path, errors=errors)
            assert got == expected, (path.name, errors)
            runs += n
            if not isinstance(expected[-1], tuple):
                break               # no error: "collect" would run the same
    assert runs > 1000


def test_plain_line_reader_equals_the_parser_on_every_corpus_line(corpus):
    """The fused hot path reads plain lines without the parser; wherever it accepts a line, the
    words must be exactly the parser's (and the line must have nothing else in it)."""
    from gcode.interpreter import plain_words
    from gcode.parser import parse_line
    from tests.conftest import corpus_files
    checked = 0
    for path in corpus_files():
        src = Source.from_path(path)
        for line_no, text, _raw in src.lines():
            words = plain_words(text)
            if words is None:
                continue
            blk = parse_line(text, line_no, dialect="linuxcnc")
            assert [(w.letter, w.value) for w in blk.words] == words, (path.name, line_no, text)
            assert not (blk.comments or blk.assignments or blk.block_delete or blk.oword
                        or blk.macro or blk.special or blk.program_number is not None), text
            checked += 1
    assert checked > 100_000


@pytest.mark.parametrize("text", ["G1 X1 (c)", "G1 X#1", "/G1 X1", "G1 X1 ; c", "%", "", "  ",
                                  "G1 X1 E2", "O100", "G1 X1.2.3", "X 1 2", "N10", "G1X-.5Y+2.",
                                  "n5 g1 x1", "G1 X1\r"])
def test_plain_line_reader_on_edge_cases(text):
    from gcode.interpreter import plain_words
    from gcode.parser import parse_line
    words = plain_words(text)
    if words is not None:
        blk = parse_line(text)
        assert [(w.letter, w.value) for w in blk.words] == words
        assert not blk.comments and not blk.block_delete


def test_block_delete_switch(tmp_path):
    text = """
        G21
        G0 X1
        /G0 X5
        G0 X2
        M2
    """
    assert [e[0] for e in ends(text)] == [1, 5, 2]          # switch off (rs274's default)
    assert [e[0] for e in ends(text, settings=Settings(block_delete=True))] == [1, 2]
    agree_with_rs274(text, tmp_path)


# ----------------------------------------------------------------- more features, vs rs274
RS274_PROGRAMS = {
"g18cycle": "G21 G90 G18 G0 X0 Y10 Z0\nG99 G81 X1 Z2 Y-2 R2 F50\nZ4\nG80 G17 M2\n",
"g19cycle": "G21 G90 G19 G0 X10 Y0 Z0\nG98 G83 X-3 Y1 Z1 R2 Q1 F50\nG80 G17 M2\n",
"g91g28": "G21 G90 G0 X10 Y10 Z10\nG91 G28 Z0\nG28 X0 Y0\nG90 M2\n",
"g30axes": "G21 G90 G0 X10 Y10 Z10\nG30.1\nG0 X0 Y0 Z0\nG30 Z5\nG30\nM2\n",
"g28_1": "G21 G90 G0 X3 Y4 Z5\nG28.1\nG0 X0 Y0 Z0\nG28\nM2\n",
"g92_3": "G21 G90 G0 X5\nG92 X0\nG92.2\nG0 X1\nG92.3\nG0 X1\nG92.1\nM2\n",
"g43_1": "G21 G90 G43.1 Z2.5\nG0 Z0\nG49\nG0 Z0\nM2\n",
"g90_1": "G21 G90 G90.1 G0 X10 Y0\nG3 X-10 Y0 I0 J0 F100\nG91.1 M2\n",
"g10l20g92": "G21 G90 G0 X10\nG92 X5\nG10 L20 P1 X0\nG0 X1\nM2\n",
"g20cycle91": "G20 G90 G0 X0 Y0 Z1\nG91 G99 G81 X0.5 Z-0.5 R-0.5 L2 F10\nG90 G80 M2\n",
"g55g92": "G21 G90 G10 L2 P2 X10 Y20\nG55 G0 X1 Y1\nG92 X0 Y0\nG54 G0 X0 Y0\nG55 G0 X0 Y0\nM2\n",
"helixR": "G21 G90 G0 X0 Y0 Z0\nG2 X10 Y0 Z-1 R5 F100\nG3 X0 Y0 Z-2 R-5\nM2\n",
"g18arcR": "G21 G90 G18 G0 X0 Z0\nG2 X10 Z0 R5 F100\nG3 X0 Z0 R5\nG17 M2\n",
"g19full": "G21 G90 G19 G0 Y0 Z0\nG2 Y0 Z0 J5 K0 F100\nG17 M2\n",
"abc": "G21 G90 G0 X0 A0\nG1 X10 A90 F100\nG0 B45 C-10\nM2\n",
"g93arc": "G21 G90 G0 X0 Y0\nG93 G2 X10 Y0 I5 F2\nG94 M2\n",
"g73inc": "G21 G90 G0 Z10\nG98 G73 X1 Y1 Z-5 R1 Q2 F100\nX2\nG80 M2\n",
"g82_l": "G21 G90 G0 Z10\nG99 G82 X1 Y1 Z-5 R1 P0.2 L3 F100\nG80 M2\n",
"g86": "G21 G90 S1000 M3 G0 Z10\nG99 G86 X1 Y1 Z-5 R1 P0.2 F100\nG80 M2\n",
"g84": "G21 G90 S500 M3 G0 Z10\nG99 G84 X1 Y1 Z-5 R1 F100\nX2 P0.5\nG80 M2\n",
"polar_g0": "G21 G90 G0 @10 ^45\nG1 @5 F100\n^90\nM2\n",
"g64": "G21 G64 P0.1 Q0.05\nG61.1\nG0 X1\nM2\n",
"g53g1": "G21 G90 G10 L2 P1 X5\nG53 G1 X1 F100\nG0 X1\nM2\n",
"oreturn": "G21\no10 sub\no10 if [#1 GT 1]\no10 return [7]\no10 endif\nG0 X#1\no10 endsub\no10 call [5]\nG0 Y#<_value>\no10 call [0]\nM2\n",
"ocontinue": "G21\n#1=0\no1 while [#1 LT 5]\n#1=[#1+1]\no2 if [#1 EQ 3]\no1 continue\no2 endif\nG0 X#1\no1 endwhile\nM2\n",
"named": "G21\n#<depth> = 3\n#<_g> = 2\nG0 Z-#<depth> X#<_g>\nM2\n",
# a modal arc repeats for in-plane centre offsets alone (rs274 rejects R, Q, cycle words alone)
"modal_ij_alone": "G21 G90 F100\nG2 X2 I1\nJ1\nI-1\nG18 G2 X0 Z0 I-1\nI1\nG17 M2\n",
}


@needs_rs274
@pytest.mark.parametrize("name", sorted(RS274_PROGRAMS))
def test_feature_programs_agree_with_rs274(name, tmp_path):
    agree_with_rs274(RS274_PROGRAMS[name], tmp_path)


def test_g43_without_h_uses_the_tool_in_the_spindle():
    segs = run("G21 G90 T2 M6\nG43\nG0 Z1\nM2\n",
               settings=Settings(tools={2: Tool(2, z_offset_mm=2.54)}))
    assert our_moves(segs)[0].end[2] == pytest.approx(3.54)


def test_g30_1_stores_the_position_and_g30_returns_to_it():
    ms = moves("G21 G90 G0 X10 Y10 Z10\nG30.1\nG0 X0 Y0 Z0\nG30 Z5\nG30\nM2\n")
    assert ms[2].end[:3] == (0, 0, 5) and ms[3].end[:3] == (0, 0, 10)
    assert ms[-1].end[:3] == (10, 10, 10)


def test_g90_1_absolute_arc_centre():
    arc = moves("G21 G90 G90.1 G0 X10 Y0\nG3 X-10 Y0 I0 J0 F100\nM2\n")[1]
    assert arc.center[:2] == (0, 0)


def test_oword_return_value():
    text = RS274_PROGRAMS["oreturn"]
    assert [m.end[:2] for m in moves(text)] == [(0, 7), (0, 7)]


def test_memory_does_not_grow_with_the_program(tmp_path):
    """Streaming: interpreting 4x more lines needs no more memory (the Source's bytes aside)."""
    import tracemalloc
    from bench.bench_interpret import write_program
    list(interpret(Source.from_text("G21 G0 X1\nG1 X2 F10\nG2 X4 I1\nM2\n"), dialect="linuxcnc"))
    peaks = []
    for n in (5_000, 20_000):
        path = tmp_path / f"p{n}.ngc"
        write_program(n, path)
        src = Source.from_path(path)
        tracemalloc.start()
        for _ in interpret(src, dialect="linuxcnc"):
            pass
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 2_000_000 and peaks[1] < peaks[0] + 500_000, peaks


def test_fanuc_least_increment_for_integers_without_a_point():
    text = "O1\nG21 G90\nG0 X100 Y2.5\nG1 Z-1500 F100\nM30\n"
    assert ends(text, dialect="fanuc") == [(100, 2.5, 0), (100, 2.5, -1500)]
    got = ends(text, dialect="fanuc", settings=Settings(fanuc_least_increment=0.001))
    assert got == [(0.1, 2.5, 0), (0.1, 2.5, -1.5)]


def test_fanuc_lathe_program_diameter_x_and_turret_tools():
    text = """
        O0100
        G18 G20 G99
        G50 S2500
        T0303
        G96 S500 M3
        G0 X1.0 Z0.1
        G1 X0.5 F0.01
        G71 P10 Q20 U0.01 W0.005 D0.05 F0.010
        N10 G0 X0.3
        N20 G1 Z-0.5
        M30
    """
    segs = run(text, dialect="fanuc")
    assert any(isinstance(s, ToolChange) and s.tool == 3 for s in segs)
    ms = our_moves(segs)
    assert ms[0].end[0] == pytest.approx(0.5 * 25.4) and ms[1].end[0] == pytest.approx(0.25 * 25.4)
    # the G71 is expanded (tests/test_fanuc_lathe_cycles.py), not an event
    assert any(m.kind == "feed" and m.origin == "g71" for m in ms)
    assert not any(isinstance(s, Event) and s.code == "G71" for s in segs)


def test_g84_tapping_reverses_the_spindle_and_needs_m3():
    segs = run("G21 G90 S500 M3 G0 Z10\nG99 G84 X1 Y1 Z-5 R1 P0.5 F100\nG80 M2\n")
    spindles = [s.direction for s in segs if isinstance(s, Spindle)]
    assert spindles == ["cw", "ccw", "cw"]
    assert [s.seconds for s in segs if isinstance(s, Dwell)] == [0.5]
    with pytest.raises(GCodeError, match="clockwise"):
        run("G21 G90 G0 Z10\nG99 G84 X1 Y1 Z-5 R1 F100\nM2\n")


def test_numbered_texts_are_the_lines_without_their_bytes(corpus):
    """The interpreter reads Source.numbered_texts (cheaper); it must be Source.lines' numbers
    and texts exactly (CRLF/CR/LF, BOM, NULs, CP1252 lines), on every corpus program."""
    from tests.conftest import corpus_files
    for path in corpus_files():
        src = Source.from_path(path)
        assert list(src.numbered_texts()) == [(n, t) for n, t, _ in src.lines()], path.name
    for raw in (b"", b"G0\r\nX1\rY2\n\n", b"\xef\xbb\xbfG0 X1\x00\n(caf\xe9)\r\nM2"):
        src = Source.from_bytes(raw)
        assert list(src.numbered_texts()) == [(n, t) for n, t, _ in src.lines()], raw


def test_a_plain_program_does_not_load_the_grammar():
    """Lines the fast path reads never import the parser (lark and its grammar cost a tenth of a
    second, a tenth of a 100k-line run); a line that needs the grammar still gets it."""
    import subprocess
    import sys
    code = ("import sys; from gcode import Source, interpret; "
            "list(interpret(Source.from_text('%\\nG21 G90 (mm)\\nG0 X1\\nG1 Y2 F100\\nM2\\n%\\n')));"
            "print('lark' in sys.modules); "
            "list(interpret(Source.from_text('#1=2\\nG0 X#1\\nM2\\n'))); "
            "print('lark' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_line_shapes_read_what_the_parser_reads(corpus):
    """Where a hot-loop shape regex matches a line, its words are exactly the parser's (and
    the line has nothing else), on every corpus line and on the benchmark's program."""
    import subprocess
    import sys
    from gcode.interpreter import _ARC_SHAPE, _CYCLE_SHAPE, _PLAIN_SHAPE
    from gcode.parser import parse_line
    from tests.conftest import ROOT, corpus_files
    shapes = ((_PLAIN_SHAPE, "GXYZABCF"), (_ARC_SHAPE, "GXYZIJRF"), (_CYCLE_SHAPE, "XYZRQF"))
    texts = []
    for path in corpus_files():
        texts += [t for _, t in Source.from_path(path).numbered_texts()]
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "gen_program.py"), "5000", "-"],
                         capture_output=True, text=True, check=True)
    texts += out.stdout.splitlines() + ["G0", "G00", "G01 X1", "G10 L2", "G1X1.5.5", "X1 ",
                                        "X1  Y2", "N10", "N10G1", "G0 1", "X+.5Y-5.", "G02X1I1"]
    matched = 0
    for text in texts:
        for regex, letters in shapes:
            m = regex.fullmatch(text)
            if m is None:
                continue
            words = [(letter, float(v)) for letter, v in zip(letters, m.groups()) if v is not None]
            if words:
                blk = parse_line(text)
                assert [(w.letter, w.value) for w in blk.words] == words, text
                assert not (blk.comments or blk.assignments or blk.block_delete), text
                matched += 1
    assert matched > 200_000
    from gcode.interpreter import _COMMENT_LINE
    comments = 0
    for text in texts + ["(a)", " N5 ( b ) ", "n6(c)\t", "(x (y))", "(z)(w)", "/(d)", "N1.5 (e)"]:
        m = _COMMENT_LINE.fullmatch(text)
        if m is not None:               # a comment-only line, as the parser reads it
            blk = parse_line(text)
            assert [c.text for c in blk.comments] == [m.group(1)], text
            assert not (blk.words or blk.assignments or blk.block_delete or blk.oword
                        or blk.macro or blk.special or blk.tape_mark), text
            comments += 1
    assert comments > 10_000


@pytest.mark.parametrize("end", ["\n", "\r\n"])
def test_a_program_number_line_is_a_fanuc_sign_with_either_line_end(end):
    # Fusion's Haas posts write CRLF files starting "%", "O01023": (?m)$ did not match before
    # the \r, so fusion360_haas_desktop_rebels5.nc was read as linuxcnc "(no Fanuc/Haas signs)"
    from gcode import dialects
    text = end.join(["%", "O01023", "(Using high feed G1 F140. instead of G0.)", "G20 G90",
                     "G0 X1", "M30", "%", ""])
    assert dialects.detect(text.encode()) == ("fanuc", "program number line")
