"""G80 beside another motion code (the Fanuc-style safe-start line) under LinuxCNC's rule.

LinuxCNC's ``read_g`` ignores a G80 that shares a block with another code of the motion group,
in either order; two other motion codes stay an error. Each line below says by hand whether
rs274 accepts it; where rs274 is installed the test also runs it and compares the moves (or that
both refuse).
"""

from __future__ import annotations

import textwrap

import pytest

from gcode import GCodeError, Source, interpret
from gcode.modal import add_g_code
from tests.rs274 import agree, our_moves, refuses

#: (line, accepted by LinuxCNC) -- G21 before and M2 after each line.
LINES = [
    ("N1 G00 G17 G21 G40 G49 G80 G90", True),
    ("G80 G0 X1", True),
    ("G0 G80 X1", True),
    ("G1 G80 X1 F100", True),
    ("G80 G1 X1 F100", True),
    ("G80 G0 G80 X1", True),
    ("G80 G80", True),
    ("G0 G80", True),
    ("G81 G80 X1 Z-1 R1 F100", True),
    ("G80 G81 X1 Z-1 R1 F100", True),
    ("G80 G4 P1", True),
    ("G80 G0 G53 X1", True),
    ("G0 G1 X1", False),
    ("G0 G80 G0 X1", False),
    ("G0 X1 G80 G1", False),
    ("G80 X1", False),
    ("G0 G80 G28 X1", False),
    ("G0 G80 G92 X1", False),
]


def program(line: str) -> str:
    return f"G21\n{line}\nM2\n"


def ours(text: str) -> list:
    return our_moves(interpret(Source.from_text(text, name="t.ngc"), dialect="linuxcnc"))


@pytest.mark.parametrize("line,accepted", LINES)
def test_g80_beside_another_motion_code(line, accepted, tmp_path):
    text = program(line)
    if accepted:
        moves = ours(text)
    else:
        with pytest.raises(GCodeError) as info:
            ours(text)
        assert info.value.line == 2
    if accepted:
        agree(text, moves, tmp_path)
    else:
        assert refuses(text, tmp_path)


def test_safe_start_line_is_one_zero_length_rapid():
    # rs274: a G0 without axis words is a traverse to where the tool is
    moves = ours("G21 G0 X2 Y3\nN1 G00 G17 G21 G40 G49 G80 G90\nM2\n")
    assert [m.kind for m in moves] == ["rapid", "rapid"]
    assert moves[1].start == moves[1].end == (2.0, 3.0, 0.0, 0.0, 0.0, 0.0)


def test_safe_start_cancels_a_canned_cycle_then_moves():
    # after G81, "G0 G80 X5" is a rapid (G0 wins), and the next X line moves, not drills
    moves = ours("G21 G0 Z5\nG99 G81 X1 Z-1 R1 F100\nG0 G80 X5\nX6\nM2\n")
    assert [m.kind for m in moves][-2:] == ["rapid", "rapid"]
    assert [m.end[0] for m in moves][-2:] == [5.0, 6.0]


def test_add_g_code_rule():
    groups: dict = {}
    assert add_g_code(groups, 1, 800) is None and groups == {1: 800}
    assert add_g_code(groups, 1, 0) is None and groups == {1: 0}
    assert add_g_code(groups, 1, 800) is None and groups == {1: 0}
    assert add_g_code(groups, 1, 10) == 0
    assert add_g_code(groups, 3, 900) is None and add_g_code(groups, 3, 910) == 900


def test_fanuc_safe_start_too():
    text = textwrap.dedent("""\
        O1000
        N1 G00 G17 G21 G40 G49 G80 G90
        G0 X1
        M30
        """)
    moves = our_moves(interpret(Source.from_text(text, name="t.nc"), dialect="fanuc"))
    assert [m.end[0] for m in moves] == [0.0, 1.0]
