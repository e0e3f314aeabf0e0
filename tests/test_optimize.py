"""energy.optimize: annotate and rewrite, checked with LinuxCNC's rs274 as the independent reader.

The audit is replaced by a hand-made one (the segments of a small program written out by hand, with
curved OT/OE plans), so these tests pin the emitter logic; tests/test_optimize_pipeline.py runs the
real pipeline.
"""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from energy.optimize import chord_error, optimize, planned_points, rapid_note, simplify_path
from gcode.motion import Feed, Rapid
from planner.plan import PlannedSegment, RapidPlan
from planner.trajectory import AxisTrajectory
from tests.conftest import needs_rs274
from tests.rs274 import canonical_commands

TS = 1e-3
PROGRAM = """\
G21 G90 G94
G0 Z5
G1 X0 Y0 F500
N40 G0 X40 Y30 (to the pocket)
G1 Z-1 F200
X45
G0 Z5
G0 X0 Y0
X10 Y10
G1 X20 F300
M2
"""


def _traj(t, pos):
    speed = np.gradient(pos, t) if len(t) > 1 else np.zeros_like(t)
    z = np.zeros_like(t)
    return AxisTrajectory(t_s=t, theta_rad=pos, omega_rad_s=speed, alpha_rad_s2=z, current_a=z,
                          voltage_v=z, position_mm=pos, speed_mm_s=speed)


def curved_plan(start, end, duration):
    """OT on x (smoothstep), OE on y lagging (smoothstep of u²): a path that bows off the line."""
    n = int(round(duration / TS))
    t = np.arange(n + 1) * TS
    u = t / duration
    s_ot = 3 * u ** 2 - 2 * u ** 3
    w = u ** 2
    s_oe = 3 * w ** 2 - 2 * w ** 3
    trajs = {"x": _traj(t, start[0] + (end[0] - start[0]) * s_ot),
             "y": _traj(t, start[1] + (end[1] - start[1]) * s_oe),
             "z": _traj(t, np.full_like(t, start[2]))}
    return RapidPlan(start_mm={}, end_mm={}, duration_s=duration,
                     roles={"x": "OT", "y": "OE", "z": "still"}, trajectories=trajs,
                     copper_loss_j={}, conventional_duration_s=duration * 1.05)


def segments(offset=(0.0, 0.0, 0.0)):
    """The motion of PROGRAM (machine frame = program frame + offset), and the plans."""
    ox, oy, oz = offset

    def p(x, y, z):
        return (x + ox, y + oy, z + oz, 0.0, 0.0, 0.0)

    o = p(0, 0, 0)
    moves = [
        (Rapid(start=o, end=p(0, 0, 5), line=2), None, "single-axis: nothing to replan"),
        (Feed(start=p(0, 0, 5), end=p(0, 0, 5), feed_mm_min=500, line=3), None, ""),
        (Rapid(start=p(0, 0, 5), end=p(40, 30, 5), line=4), 0.4, ""),
        (Feed(start=p(40, 30, 5), end=p(40, 30, -1), feed_mm_min=200, line=5), None, ""),
        (Feed(start=p(40, 30, -1), end=p(45, 30, -1), feed_mm_min=200, line=6), None, ""),
        (Rapid(start=p(45, 30, -1), end=p(45, 30, 5), line=7), None, "single-axis: nothing"),
        (Rapid(start=p(45, 30, 5), end=p(0, 0, 5), line=8), 0.45, ""),
        (Rapid(start=p(0, 0, 5), end=p(10, 10, 5), line=9), None, "traverse too short"),
        (Feed(start=p(10, 10, 5), end=p(20, 10, 5), feed_mm_min=300, line=10), None, ""),
    ]
    out = []
    for index, (seg, duration, reason) in enumerate(moves):
        plan = curved_plan(seg.start, seg.end, duration) if duration else None
        rclass = None if seg.kind != "rapid" else ("traverse" if seg.start[2] == seg.end[2]
                                                   else "single-axis")
        out.append(PlannedSegment(index=index, segment=seg, conventional={}, duration_s=0.5,
                                  tool=None, rapid_class=rclass, eligible=plan is not None,
                                  reason=reason, plan=plan))
    return out


def fake_audit(planned):
    def audit(src, machine, *, dialect, replan_options, on_segment, progress):
        for ps in planned:
            for version, e in (("original", 10.0), ("replanned", 7.0 if ps.plan else 10.0)):
                d = ps.plan.duration_s if (ps.plan and version == "replanned") else 0.5
                t = np.array([0.0, d])
                sims = {a: SimpleNamespace(t_s=t, energy_j=np.array([0.0, e / 3]))
                        for a in "xyz"}
                on_segment(version, ps, 0.0, sims)
        summary = {"cycle_time_s": {"original": 4.5, "replanned": 4.4},
                   "axis_energy_j": {"original": 90.0, "replanned": 84.0},
                   "total_energy_j": {"original": 1000.0, "replanned": 990.0},
                   "savings_pct": 1.0, "rapids": 5, "replanned_rapids": 2,
                   "not_replanned": {"single-axis: nothing to replan": 2}}
        return SimpleNamespace(summary=summary, accounts=None, dialect="linuxcnc")
    return audit


MACHINE = SimpleNamespace(name="thesis-dc", description="three DC axes")


def canon(path) -> list[str]:
    return canonical_commands(path)


def moves(canonical: list[str]) -> list[tuple]:
    """(kind, end xyz, feed in effect) of every move; zero-length traverses dropped."""
    feed = None
    pos = (0.0, 0.0, 0.0)
    out = []
    for c in canonical:
        m = re.match(r"(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED|SET_FEED_RATE)\((.*)\)", c)
        if not m:
            continue
        args = [float(v) for v in m.group(2).split(",")]
        if m.group(1) == "SET_FEED_RATE":
            feed = args[0]
            continue
        end = tuple(args[:3]) if m.group(1) != "ARC_FEED" else (args[0], args[1], args[5])
        if m.group(1) == "STRAIGHT_TRAVERSE":
            if end != pos:
                out.append(("rapid", end, None))
        else:
            out.append(("feed", end, feed))
        pos = end
    return out


def test_simplify_path_meets_tolerance_independently():
    plan = curved_plan((0, 0, 5, 0, 0, 0), (40, 30, 5, 0, 0, 0), 0.4)
    t, pts = planned_points(plan, (0, 0, 5, 0, 0, 0), (40, 30, 5, 0, 0, 0))
    for tol in (0.5, 0.05, 0.01):
        keep = simplify_path(pts, tol)
        assert keep[0] == 0 and keep[-1] == len(pts) - 1
        assert chord_error(pts[:, :3], pts[keep][:, :3]) <= tol + 1e-12
    assert len(simplify_path(pts, 0.01)) > len(simplify_path(pts, 0.5)) > 2
    straight = np.linspace([0, 0, 0], [1, 2, 3], 50)
    assert list(simplify_path(straight, 1e-9)) == [0, 49]


def test_rapid_note_texts():
    planned = segments()
    from energy.optimize import RapidRecord
    rec = RapidRecord(index=2, line=4, origin="g0", rapid_class="traverse", eligible=True,
                      reason="", roles={"x": "OT", "y": "OE", "z": "still"}, replanned=True,
                      duration_s={"original": 0.42, "replanned": 0.4},
                      energy_j={"original": 10.0, "replanned": 7.0})
    # without the audit's total saving, the axes' energy alone
    assert rapid_note([rec]) == "offcut: traverse OT x OE y, 0.420 s -> 0.400 s, 10.00 J -> 7.00 J"
    # with it, the total first (what the plan was kept for), the axes beside it
    rec.total_saving_j = 4.5
    assert rapid_note([rec]) == ("offcut: traverse OT x OE y, 0.420 s -> 0.400 s, saves 4.50 J "
                                 "in total (axes 10.0 J -> 7.00 J, -30.0 %)")
    assert planned  # the fixture builds


def test_annotate_output(tmp_path):
    src = tmp_path / "part.ngc"
    src.write_bytes(PROGRAM.encode())
    out = tmp_path / "part.annotated.ngc"
    res = optimize(src, out, MACHINE, audit=fake_audit(segments()))
    text = out.read_text()
    lines = text.splitlines()
    assert lines[0].startswith("(offcut ") and "annotate" in lines[0]
    assert "machine thesis-dc" in lines[1]
    body = [ln for ln in lines if not ln.startswith("(offcut") and not ln.startswith("(machine")
            and not ln.startswith("(cycle") and not ln.startswith("(total")
            and not ln.startswith("(rapids")]
    # every input line is there, in order, at the start of a line
    for original, now in zip(PROGRAM.splitlines(), body):
        assert now.startswith(original)
    assert "N40 G0 X40 Y30 (to the pocket) (offcut: traverse OT x OE y" in text
    assert "G0 Z5 (offcut: single-axis: nothing to replan, 0.500 s, 10.00 J)" in text
    assert set(res.notes) == {2, 4, 7, 8, 9}


def test_output_equal_to_input_refused(tmp_path):
    src = tmp_path / "part.ngc"
    src.write_bytes(PROGRAM.encode())
    with pytest.raises(ValueError, match="in-place"):
        optimize(src, src, MACHINE, audit=fake_audit(segments()))
    optimize(src, src, MACHINE, audit=fake_audit(segments()), in_place=True)
    assert src.read_text().startswith("(offcut")


def test_failure_leaves_no_partial_file(tmp_path):
    src = tmp_path / "part.ngc"
    src.write_bytes(PROGRAM.encode())

    def broken(*a, **k):
        raise RuntimeError("solver failed")

    with pytest.raises(RuntimeError):
        optimize(src, tmp_path / "out.ngc", MACHINE, audit=broken)
    assert [p.name for p in tmp_path.iterdir()] == ["part.ngc"]


@needs_rs274()
def test_annotated_means_the_same_to_rs274(tmp_path):
    src = tmp_path / "part.ngc"
    src.write_bytes(PROGRAM.encode())
    out = tmp_path / "annotated.ngc"
    optimize(src, out, MACHINE, audit=fake_audit(segments()))
    assert canon(out) == canon(src)


@needs_rs274()
@pytest.mark.parametrize("tolerance", [0.01, 0.1])
def test_rewrite_against_rs274(tmp_path, tolerance):
    src = tmp_path / "part.ngc"
    src.write_bytes(PROGRAM.encode())
    out = tmp_path / "rewritten.ngc"
    planned = segments()
    res = optimize(src, out, MACHINE, mode="rewrite", tolerance_mm=tolerance,
                   audit=fake_audit(planned))
    assert set(res.rewritten) == {4, 8}
    before, after = moves(canon(src)), moves(canon(out))
    plans = {ps.line: ps for ps in planned if ps.plan is not None}
    rapid_lines = iter([2, 4, 7, 8, 9])
    j = 0
    for kind, end, feed in before:
        if kind == "rapid":
            line = next(rapid_lines)
            if line in res.rewritten:
                n = res.rewritten[line]
                pieces = after[j:j + n]
                j += n
                assert all(k == "feed" for k, _, _ in pieces)
                assert pieces[-1][1] == end                 # ends exactly where it did
                ps = plans[line]
                t, pts = planned_points(ps.plan, ps.segment.start, ps.segment.end)
                poly = np.array([ps.segment.start[:3]] + [p for _, p, _ in pieces])
                assert chord_error(pts[:, :3], poly) <= tolerance + 1e-4   # rs274 prints 4 dp
                # the feeds give the planned time (per piece, length / feed)
                lengths = np.linalg.norm(np.diff(poly, axis=0), axis=1)
                time_s = float(sum(L / (f / 60.0) for L, (_, _, f) in zip(lengths, pieces)))
                assert time_s == pytest.approx(ps.plan.duration_s, rel=0.02)
                continue
        assert after[j] == (kind, end, feed)              # everything else: identical, same feed
        j += 1
    assert j == len(after)
    text = out.read_text()
    assert "N40 G1 " in text and "(to the pocket)" in text
    # line 9 ("X10 Y10") relied on modal G0 after the replaced line 8: G0 restored, F500 back
    lines = text.splitlines()
    assert lines[lines.index("X10 Y10 (offcut: traverse too short, 0.500 s, 10.00 J)") - 1] \
        == "G0 F200"
    # after line 4 no later line relies on modal G0 (line 5 is G1): only F500 comes back
    assert lines[lines.index("G1 Z-1 F200") - 1] == "F500"


@needs_rs274()
def test_rewrite_with_work_offset_inch_and_incremental(tmp_path):
    """Same motion written in inch, with a G92 offset, and the second rapid in G91."""
    program = ("G20 G90 G94\nG92 X-1 Y-1\nG0 Z0.2\nG1 X0 Y0 F20\nG0 X1.5 Y1.2\nG1 Z-0.04 F8\n"
               "G91\nG0 X-1.5 Y-1.2\nG90\nG1 X0.5 F10\nM2\n")
    src = tmp_path / "inch.ngc"
    src.write_bytes(program.encode())
    inch = 25.4
    off = (1.0, 1.0)            # machine = program + 1 in (G92 X-1 at 0 makes the origin at 1 in)

    def p(x, y, z):
        return ((x + off[0]) * inch, (y + off[1]) * inch, z * inch, 0.0, 0.0, 0.0)

    raw = [(Rapid(start=(0,) * 6, end=(0, 0, 0.2 * inch, 0, 0, 0), line=3), None),
           (Feed(start=(0, 0, 0.2 * inch, 0, 0, 0), end=p(0, 0, 0.2), feed_mm_min=20 * inch,
                 line=4), None),
           (Rapid(start=p(0, 0, 0.2), end=p(1.5, 1.2, 0.2), line=5), 0.4),
           (Feed(start=p(1.5, 1.2, 0.2), end=p(1.5, 1.2, -0.04), feed_mm_min=8 * inch, line=6),
            None),
           (Rapid(start=p(1.5, 1.2, -0.04), end=p(0, 0, -0.04), line=8), 0.4),
           (Feed(start=p(0, 0, -0.04), end=p(0.5, 0, -0.04), feed_mm_min=10 * inch, line=10),
            None)]
    planned = [PlannedSegment(index=i, segment=s, conventional={}, duration_s=0.5,
                              rapid_class="traverse" if s.kind == "rapid" else None,
                              eligible=bool(d), plan=curved_plan(s.start, s.end, d) if d else None)
               for i, (s, d) in enumerate(raw)]
    out = tmp_path / "inch.rewritten.ngc"
    res = optimize(src, out, MACHINE, mode="rewrite", audit=fake_audit(planned))
    assert set(res.rewritten) == {5, 8}, res.not_rewritten
    before, after = moves(canon(src)), moves(canon(out))
    # non-rapid moves identical, in order, with the same feeds
    originals = [m for m in before if m[0] == "feed"]
    n5, n7 = res.rewritten[5], res.rewritten[8]
    inserted_5 = after[2:2 + n5]
    assert inserted_5[-1][1] == before[2][1]
    rest = after[2 + n5:]
    assert rest[0] == before[3]
    inserted_7 = rest[1:1 + n7]
    assert inserted_7[-1][1] == before[4][1]               # G91 increments add up exactly
    assert rest[1 + n7:] == before[5:]
    assert [m for m in after if m not in inserted_5 + inserted_7] == \
        [m for m in before if m[0] == "feed" or m not in (before[2], before[4])]
    assert originals == [m for m in before if m[0] == "feed"]
    for pieces, ps in ((inserted_5, planned[2]), (inserted_7, planned[4])):
        t, pts = planned_points(ps.plan, ps.segment.start, ps.segment.end)
        # rs274 prints positions in the program frame (offsets applied inside canon), in inch
        frame = np.array([off[0], off[1], 0.0])
        poly = np.array([np.array(ps.segment.start[:3]) / inch - frame] +
                        [p for _, p, _ in pieces])
        assert chord_error(pts[:, :3] / inch - frame, poly) * inch <= 0.01 + 1e-4 * inch / 2


def test_rewrite_refusals_are_explained(tmp_path):
    program = "G21 G90\nG0 Z5\nG1 X0 Y0 F500\nG0 X40 Y30 M0\nM2\n"
    src = tmp_path / "p.ngc"
    src.write_bytes(program.encode())
    planned = [ps for ps in segments() if ps.line in (2, 3, 4)]
    res = optimize(src, tmp_path / "o.ngc", MACHINE, mode="rewrite", audit=fake_audit(planned))
    assert res.rewritten == {}
    assert res.not_rewritten == {4: "line has words that must stay with the rapid"}
    assert "kept as G0: line has words that must stay with the rapid" in (tmp_path / "o.ngc").read_text()


@needs_rs274()
def test_rewrite_moves_words_that_act_first_to_their_own_line(tmp_path):
    """`G0 G90 X40 Y30 S5000 M3 F800`: spindle and F act before the motion, so they go on a line
    before the G01 moves; everything rs274 does apart from the moves is unchanged, and the F800
    the line set is the one restored."""
    program = PROGRAM.replace("N40 G0 X40 Y30 (to the pocket)",
                              "N40 G0 G90 X40 Y30 S5000 M3 F800 (to the pocket)")
    program = program.replace("G1 Z-1 F200\n", "G1 Z-1\n")
    src = tmp_path / "part.ngc"
    src.write_bytes(program.encode())
    out = tmp_path / "rewritten.ngc"
    res = optimize(src, out, MACHINE, mode="rewrite", audit=fake_audit(segments()))
    assert 4 in res.rewritten, res.not_rewritten
    lines = out.read_text().splitlines()
    at = next(k for k, ln in enumerate(lines) if ln.startswith("N40"))
    assert lines[at] == "N40 G90 S5000 M3 F800" and lines[at + 1].startswith("G1 X")
    g1 = 0
    while lines[at + 1 + g1].startswith("G1 X"):
        g1 += 1
    assert g1 == res.rewritten[4] and f"replaced by {g1} G01 moves" in lines[at - 1]
    assert lines[lines.index("G1 Z-1") - 1] == "F800"

    def others(path):
        return [c for c in canon(path) if not c.startswith(("STRAIGHT_", "ARC_FEED",
                                                            "SET_FEED_RATE"))]
    assert others(out) == others(src)
    feeds_in = [m for m in moves(canon(src)) if m[0] == "feed"]
    feeds_out = moves(canon(out))
    assert all(m in feeds_out for m in feeds_in)
    assert ("feed", (40.0, 30.0, -1.0), 800.0) in feeds_in       # G1 Z-1 runs at the F800


@needs_rs274()
def test_rewrite_blends_corners_when_the_program_sets_a_path_mode(tmp_path):
    """With `G64 P0.05` in the program, the G01 moves are blended within half the tolerance
    (`G64 P0.005`, the chord error takes the other half) and the program's G64 P0.05 comes back
    after them; a program that never sets a path mode gets no G64 (its mode is the machine's)."""
    program = PROGRAM.replace("G21 G90 G94", "G21 G90 G94 G64 P0.05")
    src = tmp_path / "part.ngc"
    src.write_bytes(program.encode())
    out = tmp_path / "rewritten.ngc"
    res = optimize(src, out, MACHINE, mode="rewrite", tolerance_mm=0.01,
                   audit=fake_audit(segments()))
    assert set(res.rewritten) == {4, 8}
    lines = out.read_text().splitlines()
    at = lines.index("N40 G64 P0.005")
    assert lines[at + 1].startswith("G1 X") and "(to the pocket)" in lines[at + 1]
    assert lines[lines.index("G1 Z-1 F200") - 1] == "F500 G64 P0.05"
    modes = [float(c.rstrip(")").split(",")[-1]) for c in canon(out)
             if c.startswith("SET_MOTION_CONTROL_MODE")]
    assert 0.005 in modes and modes[-1] == 0.05           # blended inside, the program's after
    assert moves(canon(out))[-1] == moves(canon(src))[-1]
    plain = tmp_path / "plain.ngc"
    src.write_bytes(PROGRAM.encode())
    optimize(src, plain, MACHINE, mode="rewrite", audit=fake_audit(segments()))
    assert not [ln for ln in plain.read_text().splitlines()
                if "G64" in ln and not ln.startswith("(")]
