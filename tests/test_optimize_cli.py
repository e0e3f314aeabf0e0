"""The `offcut optimize` and `offcut diff` commands: refusals, exit codes, output files."""

from __future__ import annotations

import json
import shutil

import pytest

from energy.cli import main
from tests.conftest import SAMPLES


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def sample(tmp_path):
    path = tmp_path / "pocket.ngc"
    shutil.copy(SAMPLES / "pocket_adaptive.ngc", path)
    return path


def test_output_equal_to_input_is_refused(sample, capsys):
    before = sample.read_bytes()
    code, out, err = run(["optimize", str(sample), "-o", str(sample)], capsys)
    assert code == 2 and "--in-place" in err and "Traceback" not in err
    assert sample.read_bytes() == before


def test_output_required(sample, capsys):
    code, _, err = run(["optimize", str(sample)], capsys)
    assert code == 2 and "-o OUT" in err


def test_missing_file_and_bad_tolerance(tmp_path, sample, capsys):
    code, _, err = run(["optimize", str(tmp_path / "nope.ngc"), "-o", str(tmp_path / "o")], capsys)
    assert code == 2 and "nope.ngc" in err
    code, _, err = run(["optimize", str(sample), "-o", str(tmp_path / "o.ngc"), "--mode",
                        "rewrite", "--tolerance", "0"], capsys)
    assert code == 2 and "--tolerance" in err
    assert not (tmp_path / "o.ngc").exists()
    code, _, err = run(["optimize", str(sample), "-o", str(tmp_path / "no" / "o.ngc")], capsys)
    assert code == 2 and "does not exist" in err


def test_diff_missing_file(tmp_path, sample, capsys):
    code, _, err = run(["diff", str(sample), str(tmp_path / "nope.ngc"), "--no-energy"], capsys)
    assert code == 2 and "nope.ngc" in err


def _ready():
    try:
        from gcode import interpret  # noqa: F401
        from planner.replan import replan  # noqa: F401
        from energy.pipeline import audit  # noqa: F401
    except Exception as exc:  # ImportError, or a half-landed package
        pytest.skip(f"pipeline not available yet ({exc!r:.80})")


def test_optimize_then_diff(sample, tmp_path, capsys):
    _ready()
    annotated = tmp_path / "annotated.ngc"
    code, out, err = run(["optimize", str(sample), "-o", str(annotated),
                          "--log", str(tmp_path / "run.mcap"), "--log-rate", "100"], capsys)
    assert code == 0, err
    assert "wrote" in out and annotated.exists() and (tmp_path / "run.mcap").exists()
    # annotate keeps the motion: diff says identical (exit 0)
    code, out, err = run(["diff", str(sample), str(annotated), "--no-energy"], capsys)
    assert code == 0, err
    assert "motion identical" in out
    rewritten = tmp_path / "rewritten.ngc"
    code, out, err = run(["optimize", str(sample), "-o", str(rewritten), "--mode", "rewrite"],
                         capsys)
    assert code == 0, err
    code, out, err = run(["diff", str(sample), str(rewritten), "--json"], capsys)
    doc = json.loads(out)
    replaced = "rewritten as G01" in rewritten.read_text() or doc["moves_changed"]["b"] > 0
    assert code == (1 if replaced else 0)
    assert {r["name"] for r in doc["side_by_side"]} >= {"cycle time", "total energy"}


def test_in_place(sample, capsys):
    _ready()
    before = sample.read_bytes()
    code, _, err = run(["optimize", str(sample), "--in-place", "-q"], capsys)
    assert code == 0, err
    after = sample.read_bytes()
    assert after != before and before.splitlines()[0] in after.splitlines()


def test_bad_program_exit_2_with_position_and_no_output(tmp_path, capsys):
    _ready()
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21 G90\nG0 X1 Y1\nG1 X2 Y Q\n")
    out = tmp_path / "out.ngc"
    log = tmp_path / "out.mcap"
    code, _, err = run(["optimize", str(bad), "-o", str(out), "--log", str(log)], capsys)
    assert code == 2 and "bad.ngc:3" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ngc"]   # nothing half-written


def test_rewrite_reports_the_written_programs_own_figures(tmp_path, capsys):
    """Beside the plan's figures, the rewrite prints what its own audit of the written file gives
    (here checked against a separate ``offcut audit`` of that file), and says so when it is worse."""
    _ready()
    src = tmp_path / "p.ngc"
    src.write_text("G21 G90 G17\nG0 Z10\nG0 X40 Y10\nG1 Z-1 F300\nG1 Z10\nG0 X0 Y0\nG1 Z-1\nM2\n")
    out_nc = tmp_path / "out.ngc"
    code, out, err = run(["optimize", str(src), "-o", str(out_nc), "--mode", "rewrite"], capsys)
    assert code == 0, err
    assert "rewritten as G01" in out
    plan_line = next(ln for ln in out.splitlines() if ln.strip().startswith("plan:"))
    written_line = next(ln for ln in out.splitlines() if ln.strip().startswith("written program:"))
    code, js, err = run(["audit", str(out_nc), "--json"], capsys)
    own = json.loads(js)
    assert f"-> {own['cycle_time_s']['original']:.2f} s" in written_line
    code, js, err = run(["audit", str(src), "--json"], capsys)
    before = json.loads(js)
    assert f"-> {before['cycle_time_s']['replanned']:.2f} s" in plan_line
    worse = (own["total_energy_j"]["original"] > before["total_energy_j"]["original"]
             or own["cycle_time_s"]["original"] > before["cycle_time_s"]["original"])
    assert ("WORSE than the original on this controller model" in out) == worse


def test_rewrite_keeps_a_feed_run_as_a_rapid_as_programmed_and_says_so(tmp_path, capsys):
    """``--fast-feed`` (and ``--replan-air-cuts``) G1s are planned as rapids, but their lines are
    G1s: a rewrite, which writes G0 lines only, leaves them as programmed. The note and the
    command's line say that, not "kept as G0: g1 rapid is not a plain G0" (a G1 line kept as G0)."""
    from tests.conftest import FAST_FEEDS
    program = tmp_path / "ff.ngc"
    program.write_text(FAST_FEEDS)
    out = tmp_path / "ff_rw.ngc"
    assert main(["optimize", str(program), "-o", str(out), "--mode", "rewrite",
                 "--fast-feed", "2000"]) == 0
    said = capsys.readouterr().out
    assert "not rewritten (reasons in the comments)" in said and "kept as G0" not in said
    written = out.read_text().splitlines()
    notes = [line for line in written if line.startswith("G1 X40 Y30 F3000")
             or line.startswith("G1 X0 Y0 F3000")]
    assert len(notes) == 2
    for line in notes:
        assert "kept as programmed: a feed run as a rapid" in line
        assert "kept as G0" not in line and "not a plain G0" not in line
