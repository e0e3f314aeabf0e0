"""``offcut motion``: text and JSON output, dialect choice, tool table, errors with exit 2."""

from __future__ import annotations

import json

import pytest

from energy.cli import main


def write(tmp_path, text: str, name: str = "p.ngc"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_text_output_and_exit_0(tmp_path, capsys):
    path = write(tmp_path, "G20 G90\nG0 X1 Y2\nG1 Z-0.1 F10\nG2 X2 Y2 I0.5 J0\nM2\n")
    assert main(["motion", str(path)]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert "dialect: linuxcnc" in err
    assert lines[0].split()[:2] == ["2", "rapid"] and "X25.4000 Y50.8000" in lines[0]
    assert any("arc" in line and "cw xy" in line for line in lines)
    assert lines[-1].split()[1:] == ["program_end", "M2"]


def test_json_output_fields(tmp_path, capsys):
    path = write(tmp_path, "G21\nG0 X1\nG1 X2 F100\nG3 X4 Y0 R1\nM30\n")
    assert main(["motion", "--json", str(path)]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    kinds = [r["kind"] for r in rows]
    assert kinds[0] == "event" and rows[0]["code"] == "dialect"
    feed = next(r for r in rows if r["kind"] == "feed")
    assert feed["line"] == 3 and feed["feed_mm_min"] == 100.0
    assert feed["start"]["x"] == 1.0 and feed["end"] == {"x": 2.0, "y": 0.0, "z": 0.0,
                                                         "a": 0.0, "b": 0.0, "c": 0.0}
    arc = next(r for r in rows if r["kind"] == "arc")
    assert arc["center"]["x"] == pytest.approx(3.0) and arc["plane"] == "xy"
    assert arc["clockwise"] is False and arc["turns"] == 1
    assert rows[-1]["kind"] == "program_end"


def test_every_error_is_listed_with_a_caret_and_exit_2(tmp_path, capsys):
    path = write(tmp_path, "G21\nG0 X1 Y\nG0 X2\nG1 G0 X3\nG2 X9 I1 F10\nM2\n", "bad.ngc")
    assert main(["motion", str(path)]) == 2
    out, err = capsys.readouterr()
    assert f"{path}:2:" in err and f"{path}:4:" in err and f"{path}:5" in err
    assert "^" in err and "Traceback" not in err
    assert "3 errors" in err
    assert "X2.0000" in out           # the good lines are still shown


@pytest.mark.parametrize("dialect", ["linuxcnc", "grbl", "fanuc"])
@pytest.mark.parametrize("move", ["G1 X10 Y5", "G2 X10 Y0 I5 J0"])
def test_a_feed_before_any_f_word_is_a_positioned_error_in_every_dialect(tmp_path, capsys,
                                                                         dialect, move):
    """As ``audit`` stops there: LinuxCNC's rs274 refuses it ("Cannot do g1 with zero feed
    rate"), grbl answers error:22 (feed rate not set), Fanuc alarm PS0011. ``motion`` once read
    it as a F0 move under grbl and fanuc."""
    from rs274 import refuses
    text = f"G21 G90 G17\nG0 X1\n{move}\nM30\n"
    assert refuses(text, tmp_path)
    path = write(tmp_path, text)
    for extra in ([], ["--json"]):
        assert main(["motion", str(path), "--dialect", dialect, *extra]) == 2
        out, err = capsys.readouterr()
        assert f"\n{path}:3:1: " in err, err            # after the "dialect: ..." line
        assert "F word" in err and "Traceback" not in err and "1 error" in err, err
        assert ("grbl error:22" in err) == (dialect == "grbl"), err
        assert "X1.0000" in out or '"x": 1.0' in out          # the rapid before it is shown
        assert "F0" not in out and '"feed_mm_min": 0.0' not in out


def test_dialect_option_and_haas_codes(tmp_path, capsys):
    path = write(tmp_path, "G21\nG0 X1\nM31\nM30\n", "haas.nc")
    assert main(["motion", "--dialect", "linuxcnc", str(path)]) == 2
    assert "unknown M code M31" in capsys.readouterr().err
    assert main(["motion", str(path)]) == 0          # auto: Haas M31 -> fanuc
    out, err = capsys.readouterr()
    assert "M31" in out and "dialect: fanuc" in err


def test_tool_table_option(tmp_path, capsys):
    tbl = write(tmp_path, "T1 P1 Z10.0 ;\n", "t.tbl")
    path = write(tmp_path, "G21\nT1 M6\nG43 H1\nG0 Z0\nM2\n")
    assert main(["motion", "--json", "--tool-table", str(tbl), str(path)]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    rapid = next(r for r in rows if r["kind"] == "rapid")
    assert rapid["end"]["z"] == 10.0


def test_missing_file_is_a_readable_error(tmp_path, capsys):
    assert main(["motion", str(tmp_path / "nope.ngc")]) == 2
    assert "nope.ngc" in capsys.readouterr().err


def test_corpus_program_runs(corpus, capsys):
    assert main(["motion", "--json", str(corpus / "pcb2gcode_drill_g81_inch.ngc")]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert sum(r["kind"] == "rapid" for r in rows) == 110      # manifest: rs274_traverses


def test_templated_lines_equal_the_general_formatters(corpus):
    """``text_line`` / ``JsonLines`` (the fast output path) write exactly what
    ``format_segment`` / ``json.dumps(segment_dict)`` write, on every corpus program (read as
    ``offcut motion`` reads it: drilling holes as ``MoveRun``) and on edge values (-0.0, tiny and
    huge floats, NaN/inf feeds, rotary axes, other origins, runs)."""
    import math

    from gcode import interpret
    from gcode.motion import Arc, AxisMoves, Feed, FeedRate, MoveRun, Rapid, segment_dict
    from energy.cli.motion import JsonLines, _json_ready, format_segment, text_line

    def definition(seg) -> str:
        if seg.__class__ is MoveRun:                # (a run: the lines of its segments)
            return "\n".join(map(definition, seg.segments()))
        return json.dumps(_json_ready(segment_dict(seg)))

    def check(segments):
        fast = JsonLines()
        for seg in segments:
            assert text_line(seg) == format_segment(seg)
            assert fast(seg) == definition(seg)
            # (FloatTexts finds a cached text by equal value: segments must hold floats, not ints)
            for name in ("start", "end", "center", "position"):
                assert all(v.__class__ is float for v in getattr(seg, name, ()))

    from gcode import GCodeError
    for path in sorted(corpus.glob("*")):
        # (the programs of a few thousand lines: the big ones add time, not shapes)
        if path.suffix.lower() in (".nc", ".ngc", ".tap", ".gcode", ".txt") \
                and path.stat().st_size < 150_000:
            try:
                check(interpret(path, move_runs=True))     # (as offcut motion reads)
            except GCodeError:                         # (checked up to the error)
                pass
    p = (1.0, -0.0, 1e-7, 0.0, 0.0, 0.0)
    q = (1e20, 2.5, -3.25, 90.0, -0.0, 1e-300)
    check([Rapid(p, q, 3), Rapid(q, p, 4, "cycle"), Feed(p, q, 100.0, 5),
           Feed(q, p, math.nan, 6, "g38.2"), Feed(p, q, math.inf, 7, "g76", True),
           Arc(p, q, q, "zx", True, 2, 50.0, 8), Arc(q, p, p, "xy", False, 1, 12.5, 9, True),
           FeedRate(0.1, 10), FeedRate(math.nan, 11)])

    def run(start, axis, legs, line, origin="cycle", inverse=False) -> MoveRun:
        seg = MoveRun(start, start, axis, [base for base, _ in legs],
                      [leg if isinstance(leg, AxisMoves) else AxisMoves(base[axis], *leg)
                       for base, leg in legs], line, origin, inverse)
        seg.end = seg.segments()[-1].end
        return seg

    # runs: after the pose before them or not, every axis, rotary axes, -0.0 and 0.0 at the
    # same place (a leg's template is kept by leg object: equal values, other objects), NaN
    # and infinite values, other origins, inverse time, a leg of one rapid (down to R)
    b = (1.5, 2.5, 5.0, 0.0, 0.0, 0.0)
    check([run(p, 2, [(p, ((), ())), ((1.0, 2.0, 3.0, 0.0, 0.0, 0.0),
                                      ((2.0, -0.0, 3.0), (150.0, 150.0, None)))], 12),
           run(q, 0, [(q, ((1.0, 2.0), (20.0, None)))], 13, "cycle", True),
           run(p, 1, [((0.0, -0.0, 1.0, 0.0, 0.0, 0.0), ((-0.0, 0.0), (math.nan, 1e-5)))], 14,
               "g%d"),
           run((1.0, 2.0, 3.0, 0.0, 0.0, 0.0), 2, [((1.0, 2.0, 4.0, 0.0, 0.0, 0.0),
                                                     ((1.0,), (math.inf,)))], 15),
           run(b, 2, [(b, ((0.0, 5.0), (90.0, None))), (b, ((-0.0, 5.0), (90.0, None))),
                      (b, ((0.0, 5.0), (90.0, None))), (b, ((0.0, 5.0), (0.0, None))),
                      ((1.5, 2.5, -0.0, 0.0, 0.0, 0.0), ((0.0, 5.0), (-0.0, None)))], 16),
           run(q, 2, [(q, ((1.0, 2.0), (20.0, None))), (p, ((1.0, 2.0), (20.0, None))),
                      (q, ((1.0, 2.0), (20.0, None)))], 17, "g%d")])
    x, y = 1.5, 2.5                                   # shared x, y objects, as a hole's
    hole = [(x, y, z, 0.0, 0.0, 0.0) for z in (5.0, 2.0, -1.0, 2.0, 0.25, -2.0, 5.0)]
    shared = AxisMoves(5.0, (2.0, -1.0, 2.0, 0.25, -2.0, 5.0),
                       (None, 90.0, None, None, 90.0, None))      # (a template made once)
    check([Rapid(p, hole[0], 18), run(hole[0], 2, [(hole[0], shared)], 19),
           run(hole[-1], 2, [(hole[0], shared), ((1.0, 2.0, 5.0, 0.0, 0.0, 0.0), shared)], 20),
           Feed(hole[-1], q, 60.0, 21)])
    # a float subclass whose repr is not json's (numpy's): JsonLines writes it as json does
    np = pytest.importorskip("numpy")
    odd = (np.float64(1.5), 2.0, -0.0, 0.0, 0.0, 0.0)
    fast = JsonLines()
    for seg in (Rapid(p, odd, 22), Feed(odd, q, 10.0, 23), Arc(q, p, odd, "xy", True, 1, 5.0, 24)):
        assert fast(seg) == definition(seg)


def test_a_closed_pipe_ends_quietly_and_python_m_works(tmp_path):
    """``offcut motion FILE | head`` (here: ``python -m energy.cli``, read one line, close)."""
    import subprocess
    import sys
    path = tmp_path / "long.ngc"
    path.write_text("G21 G90\n" + "".join(f"G1 X{k % 50} Y{k % 7} F600\n" for k in range(20000)))
    proc = subprocess.Popen([sys.executable, "-m", "energy.cli", "motion", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert first.strip()
    assert "Broken pipe" not in err and "Traceback" not in err, err
    assert proc.returncode == 141


def test_fast_formatters_on_random_floats_never_drift():
    """``text_line`` and ``JsonLines`` (templates, cached float texts) against the definitions
    (``format_segment``, ``json.dumps(segment_dict)``) on random values: both zeros (a cached
    0.0 must not answer for -0.0, nor the reverse), tiny and huge magnitudes, integers, values
    on ``%.4f`` rounding ties, inch programs' values (x 25.4), NaN and infinities, each value
    seen again later (cache hits), rotary axes now and then; and a cache that starts again."""
    import math
    import random

    import energy.cli.motion as motion
    from gcode.motion import Arc, Feed, FeedRate, Rapid, segment_dict

    rng = random.Random(12)

    def value() -> float:
        kind = rng.randrange(9)
        if kind == 0:
            return rng.choice((0.0, -0.0))
        if kind == 1:
            return rng.choice((1, -1)) * 10.0 ** rng.uniform(-320, -4)
        if kind == 2:
            return rng.choice((1, -1)) * 10.0 ** rng.uniform(4, 308)
        if kind == 3:
            return float(rng.randint(-10 ** 6, 10 ** 6))
        if kind == 4:                            # ties of %.4f: k + 0.5 ten-thousandths, exact
            return rng.randint(-10 ** 6, 10 ** 6) / 2.0 ** rng.randint(1, 12)
        if kind == 5:
            return round(rng.uniform(-50, 50), rng.randint(0, 4)) * 25.4
        if kind == 6:
            return rng.choice((math.nan, math.inf, -math.inf, 1e-7, -1e-7, 5e-5, -5e-5))
        return round(rng.uniform(-500, 500), rng.randint(0, 6))

    seen: list[float] = []

    def number() -> float:
        v = rng.choice(seen) if seen and rng.random() < 0.5 else value()
        seen.append(v)
        return v

    def pose() -> tuple:
        p = [number(), number(), number(), 0.0, 0.0, 0.0]
        if rng.random() < 0.2:
            p[3 + rng.randrange(3)] = number()
        return tuple(p)

    def check(limit: int) -> None:
        saved = motion.FLOAT_TEXTS_LIMIT
        motion.FLOAT_TEXTS_LIMIT = limit
        try:
            fast = motion.JsonLines()
            end = pose()
            for line in range(1, 4000):
                start, end = (end if rng.random() < 0.9 else pose()), pose()
                feed = number()
                seg = rng.choice((
                    Rapid(start, end, line, rng.choice(("g0", "g0", "cycle", "g53"))),
                    Feed(start, end, feed, line, rng.choice(("g1", "g1", "cycle")),
                         rng.random() < 0.1),
                    Arc(start, end, pose(), rng.choice(("xy", "zx", "yz")), rng.random() < 0.5,
                        rng.choice((1, 1, 1, 2)), feed, line, rng.random() < 0.1),
                    FeedRate(feed, line)))
                assert motion.text_line(seg) == motion.format_segment(seg), seg
                assert fast(seg) == json.dumps(motion._json_ready(segment_dict(seg))), seg
        finally:
            motion.FLOAT_TEXTS_LIMIT = saved

    check(motion.FLOAT_TEXTS_LIMIT)
    check(50)                                    # cleared again and again
