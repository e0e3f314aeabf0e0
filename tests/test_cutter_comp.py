"""Cutter radius compensation (gcode.cutter_comp) against LinuxCNC's own interpreter.

Every program here is run through ``rs274 -g -t TABLE`` and through us with the same tool table,
and the moves are compared one by one (tests/rs274.py): outside and inside corners, arcs into
and out of corners, entry and exit moves, G41/G42/G41.1/G42.1, XZ (G18), inch programs,
incremental moves, Z plunges between held moves; then the corpus programs that use G41/G42,
with a table giving every tool a non-zero diameter. The refusals carry LinuxCNC's messages, and
rs274 refuses the same programs.
"""

from __future__ import annotations

import random
import re
import textwrap

import pytest

from gcode import GCodeError, GCodeErrors, Settings, Source, interpret
from gcode.cutter_comp import find_turn
from gcode.motion import Arc
from gcode.settings import Tool, load_tool_table
from tests.rs274 import compare, have_rs274, our_moves, parse_canon, run_rs274

needs_rs274 = pytest.mark.skipif(not have_rs274(), reason="LinuxCNC rs274 not installed")

#: rs274 without an INI file reads its tool table in inches.
TABLE = "T1 P1 D0.25 Z0 ;\nT2 P2 D0.5 Z0 ;\n"
HEAD = "G21 G17 G90 G40\nT1 M6\nG0 X0 Y0\nF100\n"


def _table(tmp_path):
    path = tmp_path / "tools.tbl"
    path.write_text(TABLE)
    return path


def _ours(path, table, dialect="linuxcnc"):
    settings = Settings(tools=load_tool_table(table, units_mm_per_unit=25.4))
    return our_moves(interpret(path, dialect=dialect, settings=settings))


def _agree(path, table, dialect="linuxcnc"):
    out, err, rc = run_rs274(path, table)
    assert rc == 0 and "error" not in err.lower(), err
    theirs = parse_canon(out)
    ours = _ours(path, table, dialect)
    problem = compare(theirs, ours, name=path.name)
    assert problem is None, problem
    return ours


PROGRAMS = {
    "outside_square_and_arcs": """
        G21 G17 G90 G40
        T1 M6
        G0 X-20 Y-20
        F300
        G41 D1 G1 X0 Y0
        G1 X50
        G1 Y30
        G1 X0
        G1 Y0
        G40 G1 X-20 Y-20
        G42 D1 G1 X0 Y0
        G1 Y30
        G3 X20 Y50 R20
        G1 X50
        G2 X60 Y40 I0 J-10
        G1 Y0 Z-1
        G1 Z-2
        G1 X0
        G40 G0 X-20 Y-20
        M2
    """,
    "inside_pocket_arcs_g42_1_g41_1_incremental": """
        G21 G17 G90 G40
        T2 M6
        G0 X25 Y15 Z5
        G1 Z-1 F200
        G41 G1 X40 Y15
        G1 Y30
        M8
        G1 X10 F250
        G1 Y0
        G1 X40
        G1 Y15
        G40 G1 X25 Y15
        G0 Z5
        G0 X0 Y0
        G42.1 D4 G1 X10 Y10
        G3 X30 Y10 I10 J0
        G3 X50 Y10 R10
        G2 X70 Y10 R10
        G1 X70 Y-10
        G2 X50 Y-10 I-10
        G1 X20 Y-10
        G3 X10 Y-20 J-10
        G40 G1 X0 Y0
        G41.1 D3 G3 X20 Y0 I10 J5
        G1 X20 Y10
        G91 G1 X-5 Y5
        G1 X-10
        G90 G40 G0 X0 Y0
        M2
    """,
    "xz_plane_inch": """
        G20 G18 G90 G40
        T1 M6
        G0 X1 Z0.5
        F10
        G42 G1 X0.5 Z0.1
        G1 Z-1
        G2 X0.8 Z-1.3 R0.3
        G1 X0.8 Z-2
        G3 X1.3 Z-2.5 K-0.5
        G1 X1.2
        G40 G0 X2 Z0.5
        G41.1 D0.1 G1 X0.5 Z0
        G91 G1 Z-0.5
        G1 X0.2 Z-0.2
        G90 G40 G1 X2
        M2
    """,
    "offsets_and_rapids_with_comp": """
        G21 G17 G90 G40
        G10 L2 P1 X5 Y-3
        T1 M6
        G0 X-10 Y-10
        G42 G0 X0 Y0
        G0 X20
        G1 Y20 F120
        G0 X0
        G1 Y0
        G40 G0 X-10 Y-10
        M2
    """,
}


@needs_rs274
@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_same_moves_as_rs274(name, tmp_path):
    path = tmp_path / f"{name}.ngc"
    path.write_text(textwrap.dedent(PROGRAMS[name]).lstrip())
    ours = _agree(path, _table(tmp_path))
    assert any(isinstance(s, Arc) and s.line != 0 for s in ours)


def test_corners_by_hand():
    """Radius 3 along (-10,-10) -> (0,0) -> (20,0) -> (20,20), hand-computed."""
    def path(side):
        src = Source.from_text(f"G21 G0 X-10 Y-10\n{side} D6 G1 X0 Y0 F100\nX20\nY20\n"
                               "G40 X30 Y30\nM2\n", name="t.ngc")
        return [(s.kind, s.end[:2], getattr(s, "center", (None, None))[:2])
                for s in our_moves(interpret(src, dialect="linuxcnc"))][1:]
    h = 3 / 2 ** 0.5
    # left: the entry ends perpendicular left of (0,0); the right turn at (0,0) is outside:
    # an arc about (0,0); the left turn at (20,0) is inside: the offset lines meet at (17,3)
    left = path("G41.1")
    assert [k for k, _e, _c in left] == ["feed", "arc", "feed", "feed", "feed"]
    assert left[0][1] == pytest.approx((-h, h)) and left[1][2] == pytest.approx((0, 0))
    assert left[1][1] == pytest.approx((0, 3)) and left[2][1] == pytest.approx((17, 3))
    assert left[3][1] == pytest.approx((17, 20)) and left[4][1] == pytest.approx((30, 30))
    # right: the corner at (0,0) is inside, the entry is cut back to y = -3 (3 tan 22.5 deg
    # along x); the corner at (20,0) is outside: an arc about (20,0) to (23,0)
    right = path("G42.1")
    assert [k for k, _e, _c in right] == ["feed", "feed", "arc", "feed", "feed"]
    assert right[0][1] == pytest.approx((3 * (2 ** 0.5 - 1), -3))
    assert right[1][1] == pytest.approx((20, -3)) and right[2][2] == pytest.approx((20, 0))
    assert right[2][1] == pytest.approx((23, 0)) and right[3][1] == pytest.approx((23, 20))


def test_find_turn_closed_form():
    assert find_turn(1, 0, 0, 0, 1, 0, 1) == pytest.approx(1.5707963)
    assert find_turn(1, 0, 0, 0, -1, 0, 1) == pytest.approx(-4.712389)
    assert find_turn(1, 0, 0, 0, 2, 0, 1) == pytest.approx(1.5707963 + 6.2831853)


def test_no_compensation_keeps_the_hot_loop():
    src = Source.from_text("G21 G0 X1\nG41 D1\nG1 X5 F100\nG40\nM2\n", name="t.ngc")
    # D1 not in an (empty) table: compensation cannot be applied, said once, path as written
    segs = list(interpret(src, dialect="linuxcnc"))
    assert [s.code for s in segs if s.kind == "event" and s.code == "G41"] == ["G41"]
    assert our_moves(segs)[1].end[0] == 5


# ---------------------------------------------------------------------------- refusals
REFUSALS = [
    ("arc_smaller_than_tool", "G41 G1 X10 Y0\nG3 X14 Y0 R2\n",
     "Tool radius not less than arc radius with comp", 6),
    ("short_entry", "G41 G1 X2 Y0\nG1 X20\n",
     "Length of cutter compensation entry move is not greater than the tool radius", 5),
    ("notch_narrower_than_tool", "G42 G1 X10 Y-10\nG1 X10 Y0\nG1 X12 Y0\nG1 X12 Y-10\n",
     "Straight feed in concave corner cannot be reached by the tool without gouging", 8),
    ("arc_in_g19", "G19\nG41 G1 Y10 Z0\n", "Cutter radius compensation allowed only in XY", 6),
    ("on_twice", "G41 G1 X10 Y0\nG42 G1 X20\n", "Cannot turn cutter radius comp on when on", 6),
    ("g41_1_without_d", "G41.1 G1 X10 Y0\n", "G41.1 with no D word", 5),
    ("d_not_whole", "G41 D1.5 G1 X10 Y0\n", "G41 requires D word to be a whole number", 5),
    ("d_not_in_table", "G41 D7 G1 X10 Y0\n", "Requested tool 7 not found in the tool table", 5),
    ("tool_change", "G41 G1 X10 Y0\nT2 M6\n",
     "Cannot change tools with cutter radius compensation on", 6),
    ("g2_in_g18_after_g17_comp", "G41 G1 X10 Y0\nG18 G2 X20 Z0 R5\n",
     "Cannot change planes with cutter radius compensation on", 6),
    ("canned_cycle", "G41 G1 X10 Y0\nG81 X20 Y0 Z-1 R1\n",
     "Cannot use canned cycles with cutter compensation on", 6),
    ("g28", "G41 G1 X10 Y0\nG28\n", "Cannot use G28 or G30 with cutter radius comp", 6),
    ("g92", "G41 G1 X10 Y0\nG92 X0\n", "Cannot change axis offsets with cutter radius comp", 6),
    ("g55", "G41 G1 X10 Y0\nG55\n",
     "Cannot change coordinate systems with cutter radius compensation on", 6),
    ("g53", "G41 G1 X10 Y0\nG53 G1 X20\n", "Cannot use G53 with cutter radius comp", 6),
    ("arc_after_g40", "G41 G1 X10 Y0\nG1 X20\nG40\nG2 X30 Y0 R5\n",
     "The move just after exiting cutter compensation mode must be straight, not an arc", 8),
    ("spline", "G41 G1 X10 Y0\nG5.1 X20 Y0 I5 J5\n",
     "Cannot convert spline with cutter radius compensation", 6),
    ("arc_into_corner_smaller_than_tool", "G42 G1 X10 Y-10\nG1 X10 Y0\nG2 X10.5 Y0 R0.25\n"
     "G1 X10.5 Y-10\n", "Tool radius not less than arc radius with comp", 7),
]


@pytest.mark.parametrize("name,body,message,line", REFUSALS, ids=[r[0] for r in REFUSALS])
def test_refusals_are_positioned_and_rs274_refuses_too(name, body, message, line, tmp_path):
    path = tmp_path / f"{name}.ngc"
    path.write_text(HEAD + body + "G40 G1 X0 Y0\nM2\n")
    table = _table(tmp_path)
    with pytest.raises(GCodeError) as info:
        _ours(path, table)
    err = info.value
    assert message.lower() in str(err).lower()
    assert (err.line, err.col > 0) == (line, True)
    if have_rs274():
        out, stderr, _rc = run_rs274(path, table)
        # rs274 stops there with its message (ours says the same, but for the case of a code)
        assert "PROGRAM_END" not in out and message.lower() in (stderr + out).lower()


def test_malformed_compensation_never_crashes():
    """Seeded fuzz over compensated programs: the outcome is moves or a GCodeError."""
    rng = random.Random(12)
    pieces = ["G41", "G42", "G41.1 D4", "G42.1 D-2", "G40", "D1", "D99", "D#1", "G41 D0",
              "G1 X10", "G1 Y10", "G1 X0 Y0", "G2 X5 Y5 R3", "G3 X0 Y0 I-2", "G2 X1 Y1 R0.1",
              "G0 Z5", "G1 Z-1", "G18", "G17", "G19", "G91", "G90", "G81 X1 Y1 Z-1 R1",
              "G80", "M6 T2", "G92 X0", "G2 X10 Z0 R6", "G20", "G21", "G43 H1", "M3 S100"]
    tools = {1: Tool(1, diameter_mm=6.0), 2: Tool(2, diameter_mm=2.0)}
    for _ in range(400):
        body = "\n".join(" ".join(rng.sample(pieces, rng.randint(1, 2)))
                         for _ in range(rng.randint(2, 8)))
        src = Source.from_text(f"G21 G17 F100 T1 M6\n{body}\nM2\n", name="f.ngc")
        try:
            list(interpret(src, dialect="linuxcnc", settings=Settings(tools=dict(tools)),
                           errors="collect"))
        except (GCodeError, GCodeErrors):
            pass


# ------------------------------------------------------------------------------ corpus
#: Corpus programs with G41/G42 (file, dialect, machine M codes rs274 does not know, last line
#: to keep: rs274 reads the Haas drilling cycles that follow differently, for reasons that are
#: not compensation's).
CORPUS_COMP = [
    ("fusion360_haas_inspection_plate_O1003.nc", "linuxcnc", None),
    ("fusion360_haas_motor_bracket_O1006.nc", "fanuc", None),
    ("linuxcnc_example_mmount.ngc", "linuxcnc", None),
    ("hand_haas_nims_g83_g99.nc", "fanuc", 72),
    ("hand_haas_mill_hp4.nc", "fanuc", 50),
]
_HAAS_M = re.compile(r"\bM(?:29|31|33|88|89|97|0?1)\b")


@needs_rs274
@pytest.mark.parametrize("name,dialect,last", CORPUS_COMP, ids=[c[0] for c in CORPUS_COMP])
def test_corpus_programs_with_compensation_agree_with_rs274(name, dialect, last, corpus,
                                                            tmp_path):
    lines = (corpus / name).read_text(encoding="utf-8", errors="replace").splitlines()
    if last is not None:
        lines = lines[:last] + ["M30"]
    text = "\n".join(_HAAS_M.sub("", line) for line in lines) + "\n"
    path = tmp_path / name
    path.write_text(text)
    table = tmp_path / "tools.tbl"
    table.write_text("".join(f"T{n} P{n} D{0.1 + 0.01 * n:.3f} Z0 ;\n" for n in range(1, 100)))
    ours = _agree(path, table, dialect)
    # and compensation moved the path: the same program with zero diameters differs
    flat = tmp_path / "flat.tbl"
    flat.write_text("".join(f"T{n} P{n} D0 Z0 ;\n" for n in range(1, 100)))
    plain = _ours(path, flat, dialect)
    moved = sum(1 for a, b in zip(ours, plain) if a.end[:3] != pytest.approx(b.end[:3]))
    assert moved > 10
