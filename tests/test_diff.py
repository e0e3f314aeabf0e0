"""energy.diff: operations, alignment by tool/operation, and what counts as a difference."""

from __future__ import annotations

from gcode.motion import Arc, Dwell, Feed, Rapid, ToolChange
from energy.diff import (Operation, comment_lines, diff_operations, move_key, operations,
                         side_by_side, ProgramDiff, format_text, to_json)


def P(x, y, z):
    return (float(x), float(y), float(z), 0.0, 0.0, 0.0)


def program(shift_lines=0, change_hole=None):
    """A two-tool program as segments; ``shift_lines`` moves everything down (inserted lines)."""
    s = shift_lines
    segs = [ToolChange(tool=1, position=P(0, 0, 0), line=2 + s),
            Rapid(start=P(0, 0, 0), end=P(0, 0, 10), line=4 + s)]
    line = 5 + s
    for k, (x, y) in enumerate([(10, 0), (20, 0), (30, 0)]):
        if change_hole == k:
            x += 0.5
        segs += [Rapid(start=P(0, 0, 10), end=P(x, y, 10), line=line),
                 Feed(start=P(x, y, 10), end=P(x, y, -2), feed_mm_min=100, line=line + 1),
                 Rapid(start=P(x, y, -2), end=P(x, y, 10), line=line + 2)]
        line += 3
    segs += [ToolChange(tool=2, position=P(30, 0, 10), line=line + 1),
             Rapid(start=P(30, 0, 10), end=P(0, 0, 10), line=line + 2),
             Arc(start=P(0, 0, 10), end=P(0, 0, 10), center=P(5, 0, 10), plane="xy",
                 clockwise=True, turns=1, feed_mm_min=300, line=line + 3),
             Dwell(seconds=0.5, position=P(0, 0, 10), line=line + 4)]
    return segs


def test_move_key_normalises_float_noise_and_minus_zero():
    a = Rapid(start=P(0, 0, 0), end=(1.0000000001, -0.0, 2.54 * 10, 0, 0, 0), line=1)
    b = Rapid(start=P(9, 9, 9), end=(1.0, 0.0, 25.4, 0, 0, 0), line=99)
    assert move_key(a) == move_key(b)
    assert move_key(Feed(start=P(0, 0, 0), end=P(1, 0, 0), feed_mm_min=100, line=1)) != \
        move_key(Feed(start=P(0, 0, 0), end=P(1, 0, 0), feed_mm_min=101, line=1))


def test_operations_split_at_tool_changes_and_comments():
    segs = program()
    comments = ([1, 3, 20], ["header", "centre drill", "never reached"])
    ops = operations(segs, comments)
    assert [(o.name, o.tool, len(o.moves)) for o in ops] == \
        [("centre drill", 1, 11), ("T2", 2, 4)]


def test_inserted_lines_do_not_make_everything_differ():
    a = operations(program(), ([], []))
    b = operations(program(shift_lines=7), ([], []))
    assert diff_operations(a, b) == []


def test_one_changed_hole_is_one_difference_in_its_operation():
    a = operations(program(), ([], []))
    b = operations(program(shift_lines=3, change_hole=1), ([], []))
    diffs = diff_operations(a, b)
    assert len(diffs) == 1
    d = diffs[0]
    assert d.change == "replace" and d.op_a.tool == 1
    assert [m.line for m in d.a] == [8, 9, 10] and [m.line for m in d.b] == [11, 12, 13]


def test_removed_operation_is_a_delete():
    full = program()
    a = operations(full, ([], []))
    b = operations(full[:11], ([], []))
    diffs = diff_operations(a, b)
    assert [(d.change, d.op_a.name, len(d.a), len(d.b)) for d in diffs] == [("delete", "T2", 4, 0)]


def test_comment_lines():
    lines = [(1, "(Adaptive1)", b""), (2, "G0 X1 (c)", b""), (3, "  ; note", b""), (4, "", b"")]
    assert comment_lines(lines) == ([1, 3], ["Adaptive1", "note"])


def test_views():
    a = operations(program(), ([], []))
    b = operations(program(change_hole=0), ([], []))
    d = ProgramDiff(a="a.ngc", b="b.ngc", ops_a=a, ops_b=b, differences=diff_operations(a, b),
                    summary_a={"cycle_time_s": {"original": 10.0, "replanned": 9.0},
                               "total_energy_j": {"original": 100.0},
                               "energy_by_category_j": {"rapids": {"original": 20.0}},
                               "by_tool": {1: {"time_s": {"original": 4.0},
                                               "energy_j": {"original": 40.0}}}},
                    summary_b={"cycle_time_s": {"original": 11.0},
                               "total_energy_j": {"original": 90.0},
                               "energy_by_category_j": {"rapids": {"original": 25.0}},
                               "by_tool": {1: {"time_s": {"original": 5.0},
                                               "energy_j": {"original": 35.0}}}},
                    text_a=lambda n: f"A line {n}", text_b=lambda n: f"B line {n}")
    rows = {r["name"]: r for r in side_by_side(d)}
    assert rows["cycle time"]["diff"] == 1.0 and rows["cycle time"]["diff_pct"] == 10.0
    assert rows["rapids"]["diff"] == 5.0
    assert rows["T1 energy"]["diff"] == -5.0
    text = format_text(d)
    assert "motion differs" in text and "- A:5" in text and "+ B:5" in text
    doc = to_json(d)
    assert doc["identical"] is False and doc["differences"][0]["a"][0]["text"] == "A line 5"


# ---------------------------------------------------------------------------------------------
# whole programs through the interpreter (motion only: no simulation)
def _interpreter_ready():
    import pytest
    try:
        from gcode import interpret  # noqa: F401
    except Exception as exc:
        pytest.skip(f"interpreter not available ({exc!r:.60})")


def test_program_diff_inserted_lines_and_one_changed_hole(tmp_path):
    _interpreter_ready()
    from energy.diff import diff_programs
    from tests.conftest import SAMPLES
    src = (SAMPLES / "drill_pattern.ngc").read_text()
    a = tmp_path / "a.ngc"
    a.write_text(src)
    lines = src.splitlines()
    # insert comment and N-less blank lines near the top, move one hole of T2 by 0.2 mm
    at = lines.index("(T2 drill 8.5 mm, peck)")
    hole = lines.index("X-15. Y25.981", at)
    lines[hole] = "X-15.2 Y25.981"
    lines[3:3] = ["(revised by hand)", "", "G17"]
    b = tmp_path / "b.ngc"
    b.write_text("\n".join(lines) + "\n")
    same = diff_programs(a, a, energy=False)
    assert same.identical
    d = diff_programs(a, b, energy=False)
    assert not d.identical
    assert len(d.differences) == 1
    x = d.differences[0]
    assert x.op_a.tool == 2 and "T2 drill" in x.op_a.name
    assert all(m.line == hole + 1 for m in x.a)          # A's line numbers: the original hole
    assert all(m.line == hole + 4 for m in x.b)          # B's: three lines further down
    assert 0 < len(x.a) == len(x.b)     # that hole's peck-cycle moves (all on its line), nothing else


def test_program_diff_cli_exit_codes(tmp_path, capsys):
    _interpreter_ready()
    import json
    from energy.cli import main
    from tests.conftest import SAMPLES
    a = SAMPLES / "contour_leadin.ngc"
    b = tmp_path / "b.ngc"
    b.write_text(a.read_text().replace("G1 Z-6. F250.", "G1 Z-6.5 F250."))
    assert main(["diff", str(a), str(a), "--no-energy"]) == 0
    capsys.readouterr()
    assert main(["diff", str(a), str(b), "--no-energy", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["identical"] is False and doc["moves_changed"]["a"] >= 1
    bad = tmp_path / "bad.ngc"
    bad.write_text("G0 X1\nG1 X2 Y Q\n")
    assert main(["diff", str(a), str(bad), "--no-energy"]) == 2
    assert "bad.ngc:2" in capsys.readouterr().err


def test_comments_only_one_side_has_do_not_split_operations():
    from energy.diff import shared_comments
    a = ([3, 10], ["T1 drill", "T2 peck"])
    b = ([3, 7, 12, 14], ["T1 drill", "offcut: traverse OT x", "T2 peck", "my remark"])
    assert shared_comments(a, b) == (([3, 10], ["T1 drill", "T2 peck"]),
                                     ([3, 12], ["T1 drill", "T2 peck"]))
    segs = program()
    ops_a = operations(segs, ([1], ["T1 drill"]))
    ops_b = operations(program(shift_lines=1), ([1], ["T1 drill"]))
    assert diff_operations(ops_a, ops_b) == []


def test_machine_without_the_programs_axes_still_diffs_motion(tmp_path, capsys):
    """A 4-axis program on the 3-axis default machine: no energy, but the motion diff and its exit
    status stand."""
    _interpreter_ready()
    import json
    from energy.cli import main
    a = tmp_path / "a.ngc"
    a.write_text("G21 G90 G94\nG0 Z5\nG1 X10 A30 F300\nG0 X0 Y0\nM2\n")
    b = tmp_path / "b.ngc"
    b.write_text("G21 G90 G94\nG0 Z5\n(extra remark)\nG1 X10 A30 F300\nG0 X0 Y0\nM2\n")
    code = main(["diff", str(a), str(b), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["identical"] and doc["side_by_side"] == []
    assert doc["energy_error"] and "a" in doc["energy_error"]


def test_one_move_count_in_audit_diff_and_motion(tmp_path, capsys):
    """JSON, diff and motion count the same moves (rapids, feeds, arcs) of one program, and the
    audit names its other counts for what they count."""
    import json as _json

    from energy.cli import main
    from tests.conftest import SAMPLES
    program = SAMPLES / "pocket_adaptive.ngc"
    assert main(["motion", str(program), "--json"]) == 0
    kinds = [_json.loads(ln)["kind"] for ln in capsys.readouterr().out.splitlines()]
    moves = sum(k in ("rapid", "feed", "arc") for k in kinds)
    assert main(["audit", str(program), "--json"]) == 0
    s = _json.loads(capsys.readouterr().out)
    assert s["moves"] == s["segment_counts"]["moves"] == moves
    assert s["segments"] == len(kinds)
    main(["diff", str(program), str(program), "--json", "--no-energy"])
    d = _json.loads(capsys.readouterr().out)
    assert d["moves"] == {"a": moves, "b": moves}
    main(["diff", str(program), str(program), "--no-energy"])
    assert f"motion identical: {moves} moves (rapids, feeds, arcs)" in capsys.readouterr().out


def test_many_differences_are_counted_and_the_first_few_listed():
    """A rewrite changes every replanned rapid: the text report counts the places per kind of
    change and lists the first three (five moves each), ``places=None`` (``--all``) every one;
    a long operation name is cut at a word and marked, never mid-word."""
    name = "back to the start of the next pass, as adaptive clearing does it"
    long_a = [Operation(name=name, tool=1)]
    long_b = [Operation(name=name, tool=1)]
    from energy.diff import Move
    for k in range(8):        # 8 one-move places: a rapid (A) became 12 feeds (B)
        long_a[0].moves.append(Move(kind="rapid", line=2 * k + 1, key=("r", k), end=P(k, 0, 5)))
        long_a[0].moves.append(Move(kind="feed", line=2 * k + 2, key=("keep", k), end=P(k, 1, 5)))
        long_b[0].moves += [Move(kind="feed", line=100 * k + j, key=("f", k, j), end=P(k, j, 5))
                            for j in range(12)]
        long_b[0].moves.append(Move(kind="feed", line=100 * k + 50, key=("keep", k),
                                    end=P(k, 1, 5)))
    long_b[0].moves.append(Move(kind="feed", line=999, key=("extra",), end=P(9, 9, 5)))
    d = ProgramDiff(a="a.ngc", b="b.ngc", ops_a=long_a, ops_b=long_b,
                    differences=diff_operations(long_a, long_b),
                    text_a=lambda n: f"G0 X{n}", text_b=lambda n: f"G1 X{n} F1000")
    assert [x.change for x in d.differences] == ["replace"] * 8 + ["insert"]
    text = format_text(d)
    assert "motion differs: 9 places (8 replaced, 1 only in B);" in text
    assert text.count("  replaced in operation") == 3 and "only in B in operation" not in text
    assert text.count("    + B:") == 3 * 5 and text.count("    + ... 7 more") == 3
    assert "  ... 6 more places (5 replaced, 1 only in B): --all lists every one" in text
    assert "'back to the start of the next pass, as adaptive clearing…'" in text
    every = format_text(d, places=None, max_moves=100)
    assert every.count("  replaced in operation") == 8 and "  only in B in operation" in every
    assert every.count("    + B:") == 8 * 12 + 1 and "more places" not in every
    assert len(text.splitlines()) < 40 < len(every.splitlines())


def test_clip_cuts_at_a_word():
    from energy.terminal import clip
    assert clip("short name", 60) == "short name"
    assert clip("back to the start of the next pass", 20) == "back to the start…"
    assert clip("Adaptive-roughing-of-the-pocket", 10) == "Adaptive…"     # one word: cut it
    assert len(clip("a" * 100, 10)) == 10
