"""Fanuc/Haas G76 threading passes against lists computed by hand from the manuals' rules
(n-th cut ``dd * sqrt(n)``, at least ``dmin`` more, ``k - d`` then ``m`` finishing passes at ``k``,
flank infeed ``depth * tan(a/2)``)."""

from __future__ import annotations

import math

import pytest

from gcode.fanuc_threading import (FanucThreadingError, ThreadSetup, depths, passes,
                                   setup_from_words)


def test_constant_area_depths():
    # 0.3 sqrt(n) < 1 for n = 1..11; then the full height
    assert depths(1.0, 0.3, ThreadSetup()) == pytest.approx(
        [0.3 * math.sqrt(n) for n in range(1, 12)] + [1.0])


def test_minimum_cut_and_allowance_and_finishing_passes():
    got = depths(1.0, 0.3, ThreadSetup(min_cut_mm=0.1))
    # n = 3 on: sqrt steps under 0.1 become 0.1 steps, until 1.0243 >= 1
    assert got == pytest.approx([0.3, 0.3 * math.sqrt(2)] +
                                [0.3 * math.sqrt(2) + 0.1 * k for k in range(1, 6)] + [1.0])
    got = depths(1.0, 0.3, ThreadSetup(finish_passes=2, finish_allowance_mm=0.05))
    assert got == pytest.approx([0.3 * math.sqrt(n) for n in range(1, 11)] + [0.95, 1.0, 1.0])


def test_pass_geometry_outside_thread_with_flank_infeed():
    setup = ThreadSetup(tool_angle_deg=60.0)
    moves = passes(15.0, 2.0, 8.0, -20.0, 1.0, 0.5, 0.0, setup)
    ds = depths(1.0, 0.5, setup)
    assert len(moves) == 5 * len(ds)
    t = math.tan(math.radians(30))
    for k, d in enumerate(ds):
        a, b, c, e, f = moves[5 * k:5 * k + 5]
        # crest at 8 + 1 = 9: the pass runs at 9 - d, both ends moved d tan30 towards -Z
        assert a == pytest.approx(("rapid", 15.0, 2.0 - d * t))
        assert b == pytest.approx(("rapid", 9.0 - d, 2.0 - d * t))
        assert c == pytest.approx(("thread", 9.0 - d, -20.0 - d * t))
        assert e == pytest.approx(("rapid", 15.0, -20.0 - d * t))
        assert f == ("rapid", 15.0, 2.0)
    assert moves[-3][1] == pytest.approx(8.0)           # the last pass at the root


def test_inside_taper_thread():
    moves = passes(4.0, 1.0, 6.0, -10.0, 0.5, 0.25, -0.2, ThreadSetup())
    # inside: crest 6 - 0.5 = 5.5, passes outward at 5.5 + d; the taper starts i lower; a = 0:
    # no Z shift, so four moves a pass
    assert len(moves) == 4 * len(depths(0.5, 0.25, ThreadSetup()))
    assert moves[0] == pytest.approx(("rapid", 5.75 - 0.2, 1.0))
    assert moves[1] == pytest.approx(("thread", 5.75, -10.0))


HAAS = """%
O2007
G00 G18 G20 G40 G80 G99
T0303
G97 S1000 M03
G00 G54 X1.5 Z0.1
G00 X0.6
G76 X0.4069 Z-1.57 K0.043075 D0.01076875 F0.07692308
G76 P020060 Q20 R0.002
G76 X0.4069 Z-1.57 P431 Q108 F0.07692308
G0 X1.5
M30
%
"""


def test_haas_one_block_and_fanuc_two_block_in_a_program():
    from gcode import Source, interpret
    segs = list(interpret(Source.from_text(HAAS, name="t.nc"), dialect="fanuc"))
    threads = [s for s in segs if s.kind == "feed" and s.origin == "g76"]
    inch = 25.4
    # Haas: K0.043075 D0.01076875, A0, one finishing pass; root radius 0.20345 in
    haas = depths(0.043075 * inch, 0.01076875 * inch, ThreadSetup())
    # Fanuc: P431 Q108 in 0.0001 in; setup P020060 (2 finishing passes, 60 deg), Q20, R0.002
    fanuc_setup = ThreadSetup(2, 60.0, 0.0020 * inch, 0.002 * inch)
    fanuc = depths(0.0431 * inch, 0.0108 * inch, fanuc_setup)
    assert len(threads) == len(haas) + len(fanuc)
    crest = (0.4069 / 2 + 0.043075) * inch
    assert [t.end[0] for t in threads[:len(haas)]] == pytest.approx([crest - d for d in haas])
    assert all(t.feed_mm_min == pytest.approx(0.07692308 * inch * 1000) for t in threads)
    t30 = math.tan(math.radians(30))
    fz = [t.end[2] for t in threads[len(haas):]]
    assert fz == pytest.approx([-1.57 * inch - d * t30 for d in fanuc])
    # back at A (X0.6) after each cycle, then the next block's move
    moves = [s for s in segs if s.kind in ("rapid", "feed")]
    assert moves[-1].end[0] == pytest.approx(0.75 * inch)
    assert moves[-2].end[0] == pytest.approx(0.3 * inch)


def test_setup_words():
    s = setup_from_words(20060, 0.05, 0.02, ThreadSetup())
    assert (s.finish_passes, s.tool_angle_deg, s.min_cut_mm, s.finish_allowance_mm) == (
        2, 60.0, 0.05, 0.02)
    kept = setup_from_words(None, None, 0.1, s)
    assert (kept.finish_passes, kept.tool_angle_deg, kept.finish_allowance_mm) == (2, 60.0, 0.1)


@pytest.mark.parametrize("call", [
    lambda: depths(0.0, 0.3, ThreadSetup()),
    lambda: depths(1.0, -0.3, ThreadSetup()),
    lambda: depths(1.0, 0.3, ThreadSetup(finish_allowance_mm=1.0)),
    lambda: depths(1.0, 0.3, ThreadSetup(finish_passes=0)),
    lambda: passes(5.0, 1.0, 4.0, 1.0, 0.5, 0.1, 0.0, ThreadSetup()),
    lambda: setup_from_words(20045, None, None, ThreadSetup()),
    lambda: setup_from_words(1.5, None, None, ThreadSetup()),
    lambda: setup_from_words(None, -1.0, None, ThreadSetup()),
])
def test_malformed_words(call):
    with pytest.raises(FanucThreadingError):
        call()
