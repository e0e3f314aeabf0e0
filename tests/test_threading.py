"""LinuxCNC G33 and G76 threading: a hand-computed pass list, and rs274 move by move on the
cycle's options (compound angle, degression, spring passes, tapers, boring, diameter mode,
inch); rs274's refusals."""

from __future__ import annotations

import pytest

from gcode import GCodeError, Source, interpret
from tests.rs274 import agree, our_moves, refuses


def moves(text: str, tmp_path=None) -> list:
    ours = our_moves(interpret(Source.from_text(text, name="t.ngc"), dialect="linuxcnc"))
    if tmp_path is not None:
        agree(text, ours, tmp_path)
    return ours


def test_g76_pass_list_by_hand(tmp_path):
    # from X5 Z1: I-1 -> thread crest at X4; first cut J0.1, full depth K0.5, degression 1:
    # depths 1.1, 1.2, 1.3, 1.4 (1 + 0.1 n while < 1.5), then 1.5; each pass back to
    # X = 5 - depth + 1.5, in to 5 - depth, feed to Z-5 at 1 mm/rev x S100, out
    ms = moves("G21 G18 G90 G0 X5 Z1\nS100 M3\nG76 P1 Z-5 I-1 J0.1 K0.5\nM2\n", tmp_path)
    feeds = [m for m in ms if m.kind == "feed"]
    assert [round(f.end[0], 9) for f in feeds] == [3.9, 3.8, 3.7, 3.6, 3.5]
    assert all(f.end[2] == -5 and f.feed_mm_min == 100 and f.origin == "g76" for f in feeds)
    first = ms[1:5]
    assert [m.kind for m in first] == ["rapid", "rapid", "feed", "rapid"]
    assert [tuple(round(v, 9) for v in (m.end[0], m.end[2])) for m in first] == [
        (5.4, 1), (3.9, 1), (3.9, -5), (5.4, -5)]
    assert ms[-1].end[:3] == (5, 0, -5)              # the closing traverse to the block's end


@pytest.mark.parametrize("words", [
    "P1.5 Z-20 I-1 J0.2 R2 K1.2 Q29.5 H3 E1 L2",
    "P1.5 Z-20 I-1 J0.2 R1.5 K1.2 Q29.5 E2 L3",
    "P1 Z-10 I1 J0.1 K0.6 Q30 L1 E0.5",              # boring (I > 0)
    "P2 Z10 I-1 J0.25 K1.5 Q29 H1",                  # threading towards +Z
    "P1.25 X19 Z-15 I-0.8 J0.1 K0.7 R3",
])
def test_g76_against_rs274(words, tmp_path):
    ms = moves(f"G21 G18 G90 G7\nG0 X20 Z5\nS500 M3\nG76 {words}\nG0 X30\nM2\n", tmp_path)
    assert any(m.origin == "g76" for m in ms if m.kind == "feed")


def test_g76_inch_and_g33(tmp_path):
    ms = moves("G20 G18 G90 G0 X1 Z0.1\nS300 M4\nG76 P0.05 Z-1 I-0.05 J0.005 K0.03 Q29.5\n"
               "G0 X1 Z0.1\nG33 Z-1 K0.05\nG0 X1.1\nM2\n", tmp_path)
    g33 = [m for m in ms if m.kind == "feed" and m.origin == "g33"]
    assert len(g33) == 1 and g33[0].feed_mm_min == pytest.approx(0.05 * 25.4 * 300)


BAD = [
    ("G33 Z-5 K1", "spindle not turning"),
    ("S100 M3\nG33 Z-5", "K"),
    ("G76 P1 Z-5 I-1 J0.1 K0.5", "spindle not turning"),
    ("S100 M3\nG76 Z-5 I-1 J0.1 K0.5", "needs P"),
    ("S100 M3\nG76 P1 Z-5 J0.1 K0.5", "needs I"),
    ("S100 M3\nG76 P1 Z-5 I0 J0.1 K0.5", "I must not be 0"),
    ("S100 M3\nG76 P1 Z-5 I-1 J0 K0.5", "J must be greater than 0"),
    ("S100 M3\nG76 P1 Z-5 I-1 J0.6 K0.5", "K must be greater than J"),
    ("S100 M3\nG76 P1 Z-5 I-1 J0.1 K0.5 A1", "rotary"),
]


@pytest.mark.parametrize("lines,words", BAD)
def test_malformed_threading(lines, words, tmp_path):
    text = f"G21 G18 G90 G0 X5 Z1\n{lines}\nM2\n"
    with pytest.raises(GCodeError, match=words) as info:
        moves(text)
    assert info.value.line == text.count("\n") - 1
    assert refuses(text, tmp_path)
