"""Programs that never end stop with a positioned error: the block bound, a loop that makes no
progress, a subprogram that calls itself for ever -- also under ``errors="collect"`` (which
must not loop on the error)."""

from __future__ import annotations

import textwrap

import pytest

from gcode import GCodeError, GCodeErrors, Settings, Source, interpret
from gcode.runaway import RunawayError


def run(text: str, dialect: str = "linuxcnc", name: str = "t.ngc", **kw) -> list:
    src = Source.from_text(textwrap.dedent(text).lstrip(), name=name)
    return list(interpret(src, dialect=dialect, **kw))


def error_of(text: str, **kw) -> GCodeError:
    for errors in ("raise", "collect"):
        with pytest.raises(GCodeError) as info:
            run(text, errors=errors, **kw)
        exc = info.value
        if isinstance(exc, GCodeErrors):
            assert len(exc.errors) == 1, [str(e) for e in exc.errors]
            exc = exc.errors[0]
        assert isinstance(exc, RunawayError)
    return exc


def test_the_issue_loop_stops_at_once_as_making_no_progress():
    exc = error_of("""
        #1=0
        o100 while [#1 LT 1]
        G0 X1
        o100 endwhile
        M2
        """)
    assert exc.line == 2 and "o100 while" in exc.message and "no progress" in exc.message
    assert "iteration 3" in exc.message


def test_a_loop_that_progresses_for_ever_hits_the_block_bound_naming_it():
    exc = error_of("""
        #1=0
        o7 while [#1 GE 0]
        #1=[#1+1]
        G1 X#1 F100
        o7 endwhile
        M2
        """, settings=Settings(max_blocks=1000))
    # 1 block before the loop, then 4 per pass (while, #1=, G1, endwhile): 249 passes make 997,
    # block 1001 is the endwhile of pass 250
    assert "more than 1000 blocks" in exc.message and "o7 while (line 2)" in exc.message
    assert "iteration 250 of" in exc.message and exc.line == 5


def test_the_bound_counts_straight_lines_of_the_hot_path_exactly():
    text = "G21 G90 F100\n" + "".join(f"G1 X{i}\n" for i in range(50)) + "M2\n"
    exc = error_of(text, settings=Settings(max_blocks=20))
    assert exc.line == 21 and "more than 20 blocks" in exc.message
    assert len([s for s in run(text, settings=Settings(max_blocks=52)) if s.kind == "feed"]) == 50
    with pytest.raises(RunawayError):
        run(text, settings=Settings(max_blocks=51))


def test_a_long_loop_with_progress_runs_to_its_end():
    segs = run("""
        #1=0
        o1 while [#1 LT 3000]
        #1=[#1+1]
        G0 X[#1 MOD 7]
        o1 endwhile
        M2
        """)
    assert sum(s.kind == "rapid" for s in segs) == 3000


def test_do_while_and_fanuc_while_without_progress():
    exc = error_of("""
        o2 do
        G0 X2
        o2 while [1]
        M2
        """)
    assert exc.line == 1 and "o2 do" in exc.message
    exc = error_of("""
        O1000
        WHILE [1 GT 0] DO1
        G0 X1
        END1
        M30
        """, dialect="fanuc", name="t.nc")
    assert exc.line == 2 and "DO1" in exc.message


def test_fanuc_goto_loops():
    exc = error_of("""
        O1000
        N10 G0 X1
        GOTO10
        M30
        """, dialect="fanuc", name="t.nc")
    assert exc.line == 3 and "GOTO N10" in exc.message and "no progress" in exc.message
    exc = error_of("""
        O1000
        #1=0
        N10 #1=#1+1
        GOTO10
        M30
        """, dialect="fanuc", name="t.nc", settings=Settings(max_blocks=500))
    assert "GOTO N10" in exc.message and "more than 500 blocks" in exc.message


def test_recursion_depth_limit_is_positioned_and_fatal():
    exc = error_of("""
        o<r> sub
        G0 X1
        o<r> call
        o<r> endsub
        o<r> call
        M2
        """, settings=Settings(call_depth_limit=10))
    assert exc.line == 3 and "nested deeper than 10" in exc.message
    exc = error_of("""
        O1000
        M98 P2000
        M30
        O2000
        G0 X1
        M98 P2000
        M99
        """, dialect="fanuc", name="t.nc")
    assert exc.line == 6 and "nested deeper than 64" in exc.message


def test_per_loop_limit_still_available():
    exc = error_of("G21\n#1=0\no10 while [1]\n#1=[#1+1]\no10 endwhile\nM2\n",
                   settings=Settings(loop_limit=500))
    assert exc.line == 3 and "500" in exc.message


# ----------------------------------------------------------------------------- command line
LOOP = "#1=0\no100 while [#1 LT 1]\nG0 X1\no100 endwhile\nM2\n"


def test_offcut_motion_stops_the_issue_loop(tmp_path, capsys):
    from energy.cli import main
    path = tmp_path / "loop.ngc"
    path.write_text(LOOP)
    assert main(["motion", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:2:" in err and "no progress" in err and "1 error" in err


@pytest.mark.parametrize("command", ["motion", "audit", "diff"])
def test_max_blocks_option(command, tmp_path, capsys):
    from energy.cli import main
    path = tmp_path / "p.ngc"
    path.write_text("G21 G90\n" + "".join(f"G0 X{i} Y{i}\n" for i in range(1, 30)) + "M2\n")
    args = [command, str(path)] + ([str(path), "--no-energy"] if command == "diff" else [])
    assert main(args + ["--max-blocks", "10"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:11:" in err and "more than 10 blocks" in err
    assert main(args + ["--max-blocks", "0"]) == 2
    assert "--max-blocks 0: must be at least 1" in capsys.readouterr().err
