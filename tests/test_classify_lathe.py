"""Rapid classification on a lathe: X is the tool axis (the radius), the part lies below the turned
radii and behind the face, and a rapid is replanned only when the box of its end points is clear
of both (a replanned rapid stays in that box: plan_rapid checks monotone motion)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import gcode
import planner
from gcode.motion import Arc, Feed, Rapid
from planner.classify import LatheClearance, classify_lathe_move, highest_mm, is_lathe
from planner.errors import describe_group
from planner.replan import ReplanOptions, replan

LATHE = planner.load_machine("lathe-yaskawa-sgmsh")
CORPUS = Path(__file__).resolve().parent.parent.parent / "shared" / "corpus"


def _pose(x, z):
    return (x, 0.0, z, 0.0, 0.0, 0.0)


def test_a_lathe_is_a_machine_with_x_and_z_and_no_y():
    assert is_lathe(LATHE)
    assert not is_lathe(planner.load_machine("vmc-yaskawa-sgmsh"))


@given(st.lists(st.floats(-50, 50, allow_nan=False), min_size=4, max_size=4),
       st.one_of(st.none(), st.floats(-20, 30)), st.one_of(st.none(), st.floats(-20, 30)))
@settings(max_examples=300, deadline=None)
def test_eligible_exactly_when_every_point_of_the_box_is_clear(ends, x_c, z_c):
    """Against a dense sample of the box: no point in the corner X < X_c, Z < Z_c."""
    x0, z0, x1, z1 = ends
    if abs(x1 - x0) < 1e-3 or abs(z1 - z0) < 1e-3:
        return
    c = classify_lathe_move(_pose(x0, z0), _pose(x1, z1), x_c, z_c)

    def clear(x, z):
        return (x_c is not None and x >= x_c - 1e-6) or (z_c is not None and z >= z_c - 1e-6)

    grid = [(x0 + (x1 - x0) * a / 8, z0 + (z1 - z0) * b / 8) for a, b in
            itertools.product(range(9), repeat=2)]
    assert c.eligible == all(clear(x, z) for x, z in grid)
    if not c.eligible:      # not clear: a retract when X rises, an approach when it falls
        assert c.rapid_class == ("retract" if x1 > x0 else "approach")
        assert c.code.value == ("lathe_retract_not_allowed" if x1 > x0 else "lathe_approach_not_allowed")
        assert (c.value, c.limit) == (x0, x1)


def test_opt_ins_and_words():
    pull_off = (_pose(10.0, -30.0), _pose(11.0, -29.0))
    c = classify_lathe_move(*pull_off, 20.0, 1.0)
    assert not c.eligible and "--allow-retract" in c.reason and "X 10.000 -> 11.000" in c.reason
    assert classify_lathe_move(*pull_off, 20.0, 1.0, allow_retract=True).eligible
    a = classify_lathe_move(pull_off[1], pull_off[0], None, None)
    assert a.rapid_class == "approach" and "no clearance known" in a.reason
    assert classify_lathe_move(pull_off[1], pull_off[0], None, None, allow_approach=True).eligible
    assert describe_group(c.code, 3, (10.0, 10.0), (11.0, 11.0)) == (
        "lathe retract near the part: X 10.0 -> 11.0 mm, 3 rapids (opt in with --allow-retract)")
    # one axis: as on a mill, already time-optimal
    assert classify_lathe_move(_pose(0, 5), _pose(0, -5), 1.0, 1.0).rapid_class == "single-axis"


def _arc(start, end, center, clockwise):
    return Arc(start=_pose(*start), end=_pose(*end), center=_pose(*center), plane="zx",
               clockwise=clockwise, turns=1, feed_mm_min=100.0, line=1)


def test_an_arc_reaches_its_bulge():
    """A G18 arc's highest X from its end points and its sweep (closed form: centre + radius
    where the sweep crosses +X), against a dense sampling of the arc."""
    for arc in (_arc((5, 0), (5, -10), (5, -5), False), _arc((5, 0), (5, -10), (5, -5), True),
                _arc((8, -1), (3, -6), (3, -1), True), _arc((8, -1), (3, -6), (3, -1), False)):
        i, j = 2, 0        # zx: first axis Z, second X
        c = arc.center
        a0 = math.atan2(arc.start[j] - c[j], arc.start[i] - c[i])
        r = arc.radius_mm
        sampled = max(c[j] + r * math.sin(a0 + arc.sweep_rad * k / 20000) for k in range(20001))
        assert highest_mm(arc, 0) == pytest.approx(sampled, abs=1e-6)
        assert highest_mm(arc, 2) == pytest.approx(
            max(c[i] + r * math.cos(a0 + arc.sweep_rad * k / 20000) for k in range(20001)), abs=1e-6)


def test_clearances_count_every_feed_not_the_pull_offs():
    """A roughing pass starts beyond the face and ends with a 45° pull-off (a rapid raising X and
    Z by 1 mm): the pull-off heights are below the pass's start, so they are no clearance."""
    t = LatheClearance()
    moves = [Rapid(start=_pose(0, 0), end=_pose(22, 3), line=1),
             Rapid(start=_pose(22, 3), end=_pose(18, 3), line=2),
             Feed(start=_pose(18, 3), end=_pose(18, -40), feed_mm_min=200.0, line=3),
             Rapid(start=_pose(18, -40), end=_pose(19, -39), line=4),
             Rapid(start=_pose(19, -39), end=_pose(19, 3), line=5)]
    for m in moves:
        t.observe(m)
    assert t.clearance_mm == (pytest.approx(19.0), pytest.approx(3.0))
    # the pull-off's box reaches X 18 at Z -40: near the part
    assert not classify_lathe_move(moves[3].start, moves[3].end, *t.clearance_mm).eligible
    # a given face clearance wins over the program's
    assert LatheClearance(face_mm=5.0).clearance_mm == (None, 5.0)


PROGRAM = """%
G18 G21 G90
G0 X44 Z3 (X words are radii here: no G7)
G0 X36 Z2
G1 Z-40 F200
G0 X38 Z-39
G0 Z2
G0 X30
G1 Z-30
G0 X32 Z-29
G0 X46 Z2.5
G0 X60 Z60
G0 X40 Z-20
G0 X20 Z-25
M30
%
"""


def test_a_lathe_program_replans_only_its_clear_rapids(tmp_path):
    path = tmp_path / "turn.ngc"
    path.write_text(PROGRAM)
    segs = list(gcode.interpret(path))

    def classes(**opts):
        return {p.line: p for p in replan(LATHE, segs, options=ReplanOptions(plan=False, **opts))
                if p.rapid_class is not None}

    by_line = classes()
    # X_c = 38: the lowest X-raising rapid at or above every feed's X (36); Z_c = 2: every feed
    # starts at Z 2, and rapids climb to Z 2, 2.5, 3 and 60
    assert (by_line[3].rapid_class, by_line[3].eligible) == ("retract", False)   # from X0 Z0
    assert (by_line[4].rapid_class, by_line[4].eligible) == ("traverse", True)
    assert "face clearance 2.000" in by_line[4].reason
    assert by_line[6].reason_code == "lathe_retract_not_allowed"                # the pull-off
    assert "near the part" in by_line[6].reason
    assert not by_line[10].eligible and not by_line[11].eligible               # reach X 30-32
    assert by_line[12].eligible and "radial clearance 38.000" in by_line[12].reason
    assert by_line[13].eligible and "radial clearance" in by_line[13].reason    # X falls, clear
    assert (by_line[14].rapid_class, by_line[14].reason_code) == ("approach", "lathe_approach_not_allowed")
    opted = classes(allow_retract=True)
    assert all(opted[n].eligible for n in (3, 6, 10, 11)) and not opted[14].eligible
    assert classes(allow_approach=True)[14].eligible
    # a given clearance is the face's Z
    assert not classes(clearance_mm=2.5)[4].eligible


@pytest.mark.skipif(not CORPUS.exists(), reason="needs ../shared/corpus")
@pytest.mark.parametrize("name", ["hand_haas_lathe_valve.nc", "linuxcnc_example_lathe_pawn.ngc",
                                  "hand_haas_lathe_weld_pin_g76.nc"])
def test_corpus_lathe_rapids_replanned_only_clear_of_every_feed(name):
    """Every rapid eligible on the lathe preset keeps its box outside the corner below the highest X
    and Z that any feed of the program reaches (the part lies there, whatever the stock was)."""
    dialect = "fanuc" if name.startswith("hand_haas") else None
    segs = list(gcode.interpret(CORPUS / name, **({"dialect": dialect} if dialect else {})))
    feeds = [s for s in segs if isinstance(s, (Feed, Arc))]
    x_top = max(highest_mm(s, 0) for s in feeds)
    z_top = max(highest_mm(s, 2) for s in feeds)
    planned = [p for p in replan(LATHE, segs, options=ReplanOptions(plan=False))
               if p.rapid_class not in (None, "single-axis")]
    assert planned, "the program has multi-axis rapids"
    for p in planned:
        x_lo = min(p.segment.start[0], p.segment.end[0])
        z_lo = min(p.segment.start[2], p.segment.end[2])
        if p.eligible:
            assert x_lo >= x_top - 1e-6 or z_lo >= z_top - 1e-6, p.reason
        else:
            assert p.reason_code in ("lathe_retract_not_allowed", "lathe_approach_not_allowed")
    # the roughing cycles' 45° pull-offs (X and Z up by the same small step) are never replanned
    pull_offs = [p for p in planned if math.isclose(p.segment.end[0] - p.segment.start[0],
                                                    p.segment.end[2] - p.segment.start[2], abs_tol=1e-6)
                 and 0 < p.segment.end[0] - p.segment.start[0] <= 2.0]
    assert pull_offs and not any(p.eligible for p in pull_offs)


def test_a_computed_zero_reads_as_zero_in_the_summary():
    from planner.errors import Reason
    line = describe_group(Reason.LATHE_RETRACT_NOT_ALLOWED, 2, (-3.552713678800501e-15, 17.8), (1.0, 19.0))
    assert "X 0-17.8 -> 1.0-19.0 mm" in line
