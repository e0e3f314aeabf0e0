"""G52 local offsets, G10 L2/L20 R coordinate-system rotation and G10 L1/L10/L11 tool table
writes, as LinuxCNC does them: hand-computed machine positions (``R(p + g92) + g5x + tool``, the
order of LinuxCNC's canon), and every program compared move by move with ``rs274`` where it is
installed."""

from __future__ import annotations

import math

import pytest

from gcode import GCodeError, Source, interpret
from gcode.frames import rotate_xy, to_machine, to_program
from tests.rs274 import agree, our_moves, refuses


def moves(text: str, tmp_path=None) -> list:
    ours = our_moves(interpret(Source.from_text(text, name="t.ngc"), dialect="linuxcnc"))
    if tmp_path is not None:
        agree(text, ours, tmp_path)
    return ours


def ends(ms) -> list:
    return [tuple(round(v, 6) for v in m.end[:3]) for m in ms]


def test_frames_round_trip_and_order():
    g92, work, tool = [1, 2, 3, 0, 0, 0], [10, 20, 30, 0, 0, 5], [0, 0, 7, 0, 0, 0]
    m = to_machine([4, 0, 1, 0, 0, 0], g92, work, tool, 90.0)
    # (4, 0) + (1, 2) = (5, 2), turned 90 deg = (-2, 5), + (10, 20)
    assert m == pytest.approx([8, 25, 41, 0, 0, 5])
    assert to_program(m, g92, work, tool, 90.0) == pytest.approx([4, 0, 1, 0, 0, 0])
    assert rotate_xy(1, 0, 30) == pytest.approx((math.sqrt(3) / 2, 0.5))


def test_g52_sets_the_g92_offsets_named_axes_only_in_any_distance_mode(tmp_path):
    ms = moves("G21 G90 G0 X1\nG52 X10 Y5\nG0 X0 Y0\nG91 G52 X1\nG0 X1\n"
               "G90 G52 X0 Y0\nG0 X0\nG52 Z2\nG0 Z0\nG92.1\nG0 X0 Y0 Z0\nM2\n", tmp_path)
    assert ends(ms) == [(1, 0, 0), (10, 5, 0), (11, 5, 0), (0, 5, 0), (0, 5, 2), (0, 0, 0)]


def test_rotation_moves_lines_arcs_and_offsets(tmp_path):
    text = ("G21 G90\nG10 L2 P1 X10 Y20 R30\nG0 X10 Y0\nG1 X10 Y10 F100\nG2 X0 Y10 I-5 J0\n"
            "G3 X0 Y0 R5\nG90.1 G2 X10 Y0 I5 J0\nG91.1\nG52 X1 Y2\nG0 X0 Y0\nG91 G0 X1\n"
            "G90 G52 X0 Y0\nG0 @5 ^90\nG0 X[#5420 + #5230]\nG10 L2 P1 R0\nG0 X1 Y1\nM2\n")
    ms = moves(text, tmp_path)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))

    def at(x, y):
        return (round(10 + x * c - y * s, 6), round(20 + x * s + y * c, 6))
    assert [e[:2] for e in ends(ms)[:5]] == [at(10, 0), at(10, 10), at(0, 10), at(0, 0),
                                            at(10, 0)]
    arc = ms[2]
    assert arc.center[:2] == pytest.approx(at(5, 10))
    assert [e[:2] for e in ends(ms)[5:9]] == [at(1, 2), at(2, 2), at(0, 5), at(30, 5)]
    assert ends(ms)[-1][:2] == (11, 21)


def test_g92_and_g10_l20_in_a_rotated_system(tmp_path):
    ms = moves("G21 G90 G0 X10 Y5\nG10 L2 P1 R30\nG92 X1\nG91 G0 X0\nG90 G92.1\n"
               "G10 L20 P1 X0\nG91 G0 X0\nG90 G0 X0 Y0\nM2\n", tmp_path)
    # G10 L2 R30 keeps the tool at (10, 5): program y = -10 sin30 + 5 cos30
    y = -10 * 0.5 + 5 * math.cos(math.radians(30))
    assert ends(ms)[1][:2] == (10, 5)
    # G10 L20 X0 puts the origin so that the tool reads x = 0, y unchanged: X0 Y0 is
    # (10, 5) - R30 (0, y)
    ox, oy = rotate_xy(0, y, 30)
    assert ends(ms)[-1][:2] == pytest.approx((10 - ox, 5 - oy))


def test_canned_cycle_in_a_rotated_system(tmp_path):
    ms = moves("G21 G90 G0 Z5\nG10 L2 P1 R90\nG99 G81 X5 Y0 Z-1 R1 F100\nX6\nG80\nM2\n",
               tmp_path)
    holes = [m.end[:2] for m in ms if m.kind == "feed"]
    assert holes == [pytest.approx((0, 5)), pytest.approx((0, 6))]


def test_tool_table_writes_l1_l10_l11(tmp_path):
    # L1: as written; L10: the current point reads Z5 with the new offset; L11: reads Z5 in G59.3
    text = ("G21 G90\nG10 L2 P1 Z30\nG0 Z0\nG10 L1 P2 Z7 R3\nG43 H2\nG0 Z0\nG10 L10 P1 Z5\n"
            "G43 H1\nG91 G0 Z0\nG90 G0 Z10\nG92 Z3\nG10 L2 P9 Z7\nG10 L11 P3 Z5\nG43 H3\n"
            "G91 G0 Z0\nG90 M2\n")
    ms = moves(text, tmp_path)
    z = [e[2] for e in ends(ms)]
    # G0 Z0 = 30; with H2 (7): 37; L10 at 37: 37 - 30 - 5 = 2, so Z0 still 37 then Z10 = 42;
    # G92 Z3 there; L11: 42 - 7 - 5 = 30, where the tool stays
    assert z == [30, 37, 37, 42, 42]


BAD = [
    ("G10 L20 P1 X0 R30", "R"),
    ("G10 L1 Z1", "P word"),
    ("G10 L2 P10 X1", "work system"),
    ("G52", "axis word"),   # rs274: "All axes missing with g52 or g92"
    ("G0 G52 X1", "axis words"),
]


@pytest.mark.parametrize("line,words", BAD)
def test_malformed_frame_words(line, words, tmp_path):
    text = f"G21\n{line}\nM2\n"
    with pytest.raises(GCodeError, match=words) as info:
        moves(text)
    assert info.value.line == 2
    assert refuses(text, tmp_path)


@pytest.mark.parametrize("text,words", [
    ("G21 G10 L2 P1 R10\nG18 G2 X1 Z1 I1 F100\nM2\n", "ZX plane"),
    ("G21 G10 L2 P1 R10\nG91 G81 X1 Z-1 R1 F100\nM2\n", "G17 G90"),
])
def test_what_a_rotation_does_not_support_is_a_positioned_error(text, words):
    with pytest.raises(GCodeError, match=words) as info:
        moves(text)
    assert info.value.line == 2
