"""G38.2-G38.5 probing: a feed to the commanded end point marked as a probe, rs274's 0.254 mm
back-off, #5061-#5070 as rs274 reads them, and rs274's refusals. Expected values are computed by
hand from the program text; where rs274 is installed every program also runs through it."""

from __future__ import annotations

import math

import pytest

from gcode import GCodeError, Source, interpret
from gcode.probe import BACKOFF_MM, is_probe
from tests.rs274 import agree, our_moves, refuses


def run(text: str, tmp_path=None, **kw) -> list:
    segs = list(interpret(Source.from_text(text, name="t.ngc"), dialect="linuxcnc", **kw))
    if tmp_path is not None:
        agree(text, our_moves(segs), tmp_path)
    return segs


def test_probe_is_a_marked_feed_to_the_end_point_then_rs274s_back_off(tmp_path):
    segs = run("G21 G90\nG0 X0 Y0 Z0\nF100\nG38.2 X3 Y4\nG91 G0 X0\nG90 M2\n", tmp_path)
    moves = our_moves(segs)
    probe, back, after = moves[1], moves[2], moves[3]
    assert is_probe(probe) and probe.origin == "g38.2" and probe.feed_mm_min == 100
    assert probe.end[:3] == (3.0, 4.0, 0.0)
    # back 0.254 mm towards the start along (3, 4)/5
    assert back.origin == "probe_retract" and not is_probe(back)
    assert back.end[:2] == pytest.approx((3 - 0.6 * BACKOFF_MM, 4 - 0.8 * BACKOFF_MM))
    assert after.start == back.end and after.end == back.end
    assert any(s.kind == "event" and s.code == "G38" and "upper bound" in s.detail for s in segs)


@pytest.mark.parametrize("code", ["38.2", "38.3", "38.4", "38.5"])
def test_every_probe_code_and_modal_repeat(code, tmp_path):
    moves = our_moves(run(f"G21 G90 G0 Z10\nF50\nG{code} Z-5\nZ-8\nG91 G0 X0\nG90 M2\n",
                          tmp_path))
    probes = [m for m in moves if is_probe(m)]
    assert [p.end[2] for p in probes] == [-5.0, -8.0] and probes[0].origin == "g" + code
    # the second probe starts from the back-off point of the first
    assert probes[1].start[2] == pytest.approx(-5 + BACKOFF_MM)
    assert moves[-1].end[2] == pytest.approx(-8 + BACKOFF_MM)


def test_probe_parameters_are_the_end_point_in_program_units_and_frame(tmp_path):
    text = ("G21 G90\nG10 L2 P1 X1 Y2 Z3\nG0 X5 Y5 Z10\nF100\nG38.2 Z-5 A10\n"
            "G0 X#5061 Y#5062 Z#5063 A[#5064 + 1]\nG0 X[#5070 * 10 + 1]\n"
            "G20 G38.3 X1\nG21 G0 Y[#5061 * 25.4 + 7]\nM2\n")
    moves = our_moves(run(text, tmp_path))
    assert moves[3].end[:4] == pytest.approx((6.0, 7.0, -2.0, 11.0))     # (5, 5, -5) + offset
    assert moves[4].end[0] == pytest.approx(2.0)                        # #5070 = 0, + offset
    # #5061 after the inch probe is 1 (inch), so Y = 1 * 25.4 + 7 mm in the G54 frame
    assert moves[-1].end[1] == pytest.approx(25.4 + 7 + 2)


def test_incremental_inch_probe_backs_off_a_hundredth_of_an_inch(tmp_path):
    moves = our_moves(run("G20 G91 F10\nG38.2 X1\nG0 Y0\nG90 M2\n", tmp_path))
    assert moves[0].end[0] == pytest.approx(25.4)
    assert moves[-1].end[0] == pytest.approx(25.4 - 0.254)


def test_rotary_only_probe_has_no_back_off(tmp_path):
    moves = our_moves(run("G21 G90 F100\nG38.2 A10\nG91 G0 X0\nG90 M2\n", tmp_path))
    assert [m.origin for m in moves[:2]] == ["g38.2", "g0"] and moves[1].end[3] == 10.0


#: Malformed probes and the words of rs274's refusals (each rs274 refuses too).
BAD = [
    ("G38.2 Z-5", "zero feed"),
    ("F100 G38.2", "needs an axis word"),
    ("F100 G38.2 X0", "length zero"),
    ("G93 F100 G38.2 Z-5", "zero feed"),
    ("F100 G95 S100 G38.2 Z-1", "feed per revolution"),
    ("F100 G41 G38.2 Z-1", "cutter radius compensation"),
    ("F100 G38.2 X1 G38.3 Z-1", "motion group"),
    ("F100 G38.2 Z-1 G92 X1", "axis words"),
    ("F100 G38.6 Z-5", "unknown G code"),
]


@pytest.mark.parametrize("line,words", BAD)
def test_malformed_probes_are_positioned_errors(line, words, tmp_path):
    text = f"G21 G90\n{line}\nM2\n"
    with pytest.raises(GCodeError, match=words) as info:
        run(text)
    assert info.value.line == 2
    assert refuses(text, tmp_path)


def test_probe_grid_for_auto_levelling_runs_on(tmp_path):
    """An auto-levelling probe grid (the shape of PCB posts): each probe's Z read back from #5063
    into named parameters, then used."""
    text = """G21 G90 F60
#<n> = 0
o1 while [#<n> LT 3]
G0 Z2
G0 X[#<n> * 10] Y0
G38.2 Z-1
#[100 + #<n>] = #5063
#<n> = [#<n> + 1]
o1 endwhile
G0 Z[#100 + #101 + #102 + 5]
M2
"""
    moves = our_moves(run(text, tmp_path))
    assert sum(is_probe(m) for m in moves) == 3
    assert moves[-1].end[2] == pytest.approx(-3 + 5)
    assert math.isclose(sum(m.feed_mm_min for m in moves if is_probe(m)), 180)
