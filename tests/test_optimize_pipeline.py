"""offcut optimize with the real pipeline (interpreter, planner, simulation) on the samples and a few
small corpus programs: annotate keeps the motion, rewrite keeps every other move and ends every
replaced rapid where it ended."""

from __future__ import annotations

import math

import pytest

from tests.conftest import CORPUS, FAST_FEEDS, SAMPLES, needs_rs274

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


def _ready():
    try:
        from gcode import interpret  # noqa: F401
        from planner.replan import replan  # noqa: F401
        from energy.pipeline import audit  # noqa: F401
    except Exception as exc:  # ImportError, or a half-landed package
        pytest.skip(f"pipeline not available yet ({exc!r:.80})")


def motion(path):
    from gcode import interpret
    out = []
    for seg in interpret(path):
        if seg.kind in ("feed_rate", "event", "program_end"):
            continue
        if seg.kind == "rapid" and seg.start == seg.end:
            continue              # zero-length traverses (a bare "G0" restore line makes one)
        out.append(seg)
    return out


def same(a, b, tol=1e-9) -> bool:
    """Equal segments apart from the line number."""
    from gcode.motion import segment_dict
    da, db = segment_dict(a), segment_dict(b)
    da.pop("line"), db.pop("line")
    if da.keys() != db.keys():
        return False
    for k in da:
        va, vb = da[k], db[k]
        if isinstance(va, dict):
            if any(abs(va[x] - vb[x]) > tol for x in va):
                return False
        elif isinstance(va, float):
            if abs(va - vb) > tol * max(1.0, abs(va)):
                return False
        elif va != vb:
            return False
    return True


PROGRAMS = [SAMPLES / "drill_pattern.ngc", SAMPLES / "pocket_adaptive.ngc",
            SAMPLES / "contour_leadin.ngc", SAMPLES / "inch_plate.ngc"]


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_annotate_keeps_the_motion(path, tmp_path):
    _ready()
    from energy.optimize import optimize
    out = tmp_path / path.name
    res = optimize(path, out, "thesis-dc")
    a, b = motion(path), motion(out)
    assert len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    raw_in = path.read_bytes().splitlines(keepends=True)
    raw_out = out.read_bytes().splitlines(keepends=True)
    kept = iter(raw_out)
    for line in raw_in:              # every input line, byte for byte (a note may follow it)
        assert any(o == line or o.startswith(line.rstrip(b"\r\n") + b" ") for o in kept), line
    assert sum(r.replanned for r in res.rapids) == res.audit.summary["replanned_rapids"]


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_rewrite_keeps_other_moves_and_rapid_end_points(path, tmp_path):
    _ready()
    from energy.optimize import optimize
    out = tmp_path / path.name
    res = optimize(path, out, "thesis-dc", mode="rewrite")
    a, b = motion(path), motion(out)
    j = 0
    replaced = 0
    for seg in a:
        if seg.kind == "rapid" and seg.line in res.rewritten:
            n = res.rewritten[seg.line]
            pieces = b[j:j + n]
            j += n
            replaced += 1
            assert all(p.kind == "feed" for p in pieces)
            assert all(abs(u - v) < 1e-9 for u, v in zip(pieces[0].start, seg.start))
            assert all(abs(u - v) < 1e-9 for u, v in zip(pieces[-1].end, seg.end))
            # never outside the box of the end points (the planner's promise, kept when written)
            for p in pieces:
                for k in range(3):
                    lo, hi = sorted((seg.start[k], seg.end[k]))
                    assert lo - 0.011 <= p.end[k] <= hi + 0.011
            continue
        assert same(seg, b[j]), (seg, b[j])
        j += 1
    assert j == len(b)
    assert replaced == len(res.rewritten)


@needs_rs274()
@pytest.mark.parametrize("name", ["linuxcnc_example_hole_circle.ngc",
                                  "pcb2gcode_drill_g81_inch.ngc",
                                  "hand_haas_training_smiley_g91.nc"])
def test_annotated_corpus_program_same_for_rs274(name, tmp_path, corpus):
    _ready()
    from energy.optimize import optimize
    from tests.test_emit import _canon
    out = tmp_path / ("annotated" + (corpus / name).suffix)
    optimize(corpus / name, out, "thesis-dc")
    assert _canon(out) == _canon(corpus / name)



def test_a_kept_plan_is_annotated_with_its_total_saving_the_axes_beside_it(tmp_path):
    """The two XY G1s at F3000 run as rapids (--fast-feed) use more axis energy than their feeds
    and far less time: each is kept for its total saving (axes + stand-by + spindle), and its
    note says that total first, the axes beside it, as the audit's CSV gives them (summed here
    per line from its rows, the machine's powers over the time); the header's share is the
    summary's savings_pct."""
    _ready()
    import csv
    import re
    from energy.cli import main
    from energy.optimize import optimize
    from planner import load_machine
    from planner.replan import ReplanOptions
    path, out, table = tmp_path / "ff.ngc", tmp_path / "out.ngc", tmp_path / "ff.csv"
    path.write_text(FAST_FEEDS)
    machine = load_machine("thesis-dc")
    res = optimize(path, out, machine, replan_options=ReplanOptions(fast_feed_mm_min=2000))
    assert main(["audit", str(path), "--fast-feed", "2000", "--csv", str(table)]) == 0
    by_line: dict = {}
    with open(table, newline="") as fh:
        for row in csv.DictReader(fh):
            sign = 1.0 if row["version"] == "original" else -1.0
            power = machine.standby_power_w + (machine.spindle_power_w
                                               if row["spindle_on"] == "True" else 0.0)
            e = by_line.setdefault(int(row["line"]), {"total": 0.0, "original": 0.0,
                                                      "replanned": 0.0, "time": {}})
            e[row["version"]] += float(row["input_energy_j"])
            e["total"] += sign * float(row["input_energy_j"])
            # stand-by and spindle over the segment's time (one per segment and version)
            e["time"][(row["segment"], row["version"])] = sign * power * float(row["duration_s"])
    text = out.read_text().splitlines()
    notes = {n: line for n, line in enumerate(text[5:], 1)}       # after the 5 header lines
    for n in (4, 8):
        m = re.search(r"saves ([\d.]+) J in total \[axes ([\d.]+) J -> ([\d.]+) J, \+([\d.]+) %\]",
                      notes[n])
        assert m, notes[n]
        e = by_line[n]
        total = e["total"] + sum(e["time"].values())
        assert float(m.group(1)) == pytest.approx(total, rel=5e-3)       # 3 significant figures
        assert float(m.group(2)) == pytest.approx(e["original"], rel=5e-3)
        assert float(m.group(3)) == pytest.approx(e["replanned"], rel=5e-3)
        assert e["replanned"] > e["original"] and total > 0            # axes up, total down
    s = res.audit.summary
    assert f"= {s['savings_pct']:.2f} % in total [axes " in text[3], text[3]


KEPT = """G21 G90 G17
G0 Z10
G0 X30 Y20
G1 Z-1 F200
G1 X40 F300
G0 Z2
G0 X0 Y40
G0 Z10
M2
"""


def test_a_kept_rapids_note_says_what_the_summary_says():
    """One source of reason texts: the note of a rapid kept as G0 reads as the summary's group
    for its reason (``not_replanned_groups``, the count left out) — before, the annotation had
    the classifier's own wording ("single-axis [Z]: nothing to replan, ...")."""
    _ready()
    from gcode.source import Source
    from energy.optimize import optimize
    from planner.replan import ReplanOptions
    res = optimize(Source.from_text(KEPT, name="kept.ngc"), None, "thesis-dc",
                   replan_options=ReplanOptions(clearance_mm=5.0))
    groups = {g["code"]: g for g in res.audit.summary["not_replanned_groups"]}
    assert set(groups) == {"below_clearance", "single_axis"}
    below = res.notes[7]
    assert below.startswith("offcut: traverse below clearance: Z = 2.0 mm < 5.0 mm clearance")
    for line, code in ((2, "single_axis"), (6, "single_axis"), (7, "below_clearance")):
        g = groups[code]
        text = g["text"].replace(f", {g['count']} rapids", "").replace(f", {g['count']} rapid", "")
        assert res.notes[line].startswith(f"offcut: {text}, "), (res.notes[line], text)
