"""``offcut audit``: summary table, ``--json``, ``--csv``, ``--report``, errors and atomic outputs.

Most tests run the command on a hand-made AuditResult (tests/fake_audit.py) by replacing
``energy.pipeline.audit``, so they check the command itself; the last ones run the real pipeline on
a sample program when the planner's ``replan`` is built."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import pytest

import fake_audit
from conftest import FAST_FEEDS
from energy.accounts import segment_table
from energy.cli import main

ROOT = Path(__file__).resolve().parent.parent
SMALL_PROGRAM = """G21 G90 G17
(three traverses at the clearance height, a plunge and a cut)
T1 M6
S8000 M3
G0 Z5
G0 X20 Y10
G1 Z-1 F200
G1 X30 F600
G0 Z5
G0 X-10 Y-15
G0 X0 Y0
M5
M2
"""


@pytest.fixture
def program(tmp_path):
    p = tmp_path / "part.ngc"
    p.write_text("G0 X10 Y10 Z5\nG1 Z-1 F100\nG0 Z5\nM2\n")
    return p


@pytest.fixture
def fake(monkeypatch):
    """Replace the pipeline by the fake result; records the calls."""
    calls = []
    result = fake_audit.make_result(with_evil_text=False)

    def audit(path, machine, **kw):
        calls.append((path, machine, kw))
        if kw.get("progress"):
            kw["progress"](10, 10)
        return result
    monkeypatch.setattr("energy.pipeline.audit", audit)
    return result, calls


def test_json_summary(program, fake, capsys):
    result, calls = fake
    assert main(["audit", str(program), "--json"]) == 0
    out, err = capsys.readouterr()
    data = json.loads(out)
    for key in ("cycle_time_s", "axis_energy_j", "total_energy_j", "standby_energy_j"):
        assert data[key] == result.summary[key]
        assert set(data[key]) == {"original", "replanned"}
    for key in ("rapids", "replanned_rapids", "savings_pct"):
        assert data[key] == result.summary[key]
    assert out.count("\n") == 1                  # one JSON object, one line
    assert err == ""                             # no progress bar: stderr is not a terminal
    path, machine, kw = calls[0]
    assert machine.name == "thesis-dc"           # the default machine, really loaded
    assert kw["dialect"] == "auto" and kw["replan_options"] is None
    assert kw["keep_top"] == 0 and kw["axis_accounts"] is False   # arrays kept for --report only


def test_summary_table(program, fake, capsys):
    result, _ = fake
    assert main(["audit", str(program)]) == 0
    out = capsys.readouterr().out
    for label in ("Cycle time", "Axis energy", "Stand-by energy", "Total energy", "kWh per part",
                  "Savings:", "Rapids:"):
        assert label in out
    s = result.summary
    assert f"Rapids: {s['rapids']}, replanned: {s['replanned_rapids']}" in out
    flat = " ".join(out.split())
    for group in s["not_replanned_groups"]:
        n = group["count"]
        # the line leads with the count; the group text's own ", N rapids" is not repeated
        text = group["text"].replace(f", {n} rapid{'s' if n != 1 else ''}", "", 1)
        assert f"{n} x {text}" in flat and f"{n} x {group['text']}" not in flat


def test_csv_is_the_segment_table(program, fake, tmp_path, capsys):
    result, _ = fake
    out = tmp_path / "seg.csv"
    assert main(["audit", str(program), "--csv", str(out)]) == 0
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = segment_table(result.accounts)
    assert len(rows) == len(table) == 2 * len(result.segments)
    assert list(rows[0]) == list(table.columns)
    total = sum(float(r["input_energy_j"]) for r in rows if r["version"] == "original")
    assert math.isclose(total, result.summary["axis_energy_j"]["original"], rel_tol=1e-8)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_report_written(program, fake, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["audit", str(program), "--report", str(out)]) == 0
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert f"wrote report: {out}" in capsys.readouterr().out


def test_opt_ins_reach_the_planner(program, fake, capsys):
    pytest.importorskip("planner.replan")
    _, calls = fake
    assert main(["audit", str(program), "--json", "--allow-retract", "--fast-feed", "3000",
                 "--clearance", "5"]) == 0
    opts = calls[0][2]["replan_options"]
    assert opts.allow_retract and not opts.allow_approach
    assert opts.fast_feed_mm_min == 3000 and opts.clearance_mm == 5


@pytest.mark.parametrize("args, message", [
    (["--csv", "{tmp}/missing/x.csv"], "does not exist"),
    (["--report", "{tmp}"], "is a folder"),
    (["--csv", "{program}"], "would overwrite the input"),
    (["--csv", "{tmp}/a.out", "--report", "{tmp}/a.out"], "different files"),
    (["--fast-feed", "-5"], "--fast-feed"),
])
def test_bad_outputs_refused_before_the_run(program, fake, tmp_path, capsys, args, message):
    _, calls = fake
    argv = [a.format(tmp=tmp_path, program=program) for a in args]
    assert main(["audit", str(program), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert calls == []                   # nothing simulated
    assert program.read_text().startswith("G0")


def test_missing_file(tmp_path, capsys):
    assert main(["audit", str(tmp_path / "nope.ngc")]) == 2
    err = capsys.readouterr().err
    assert "nope.ngc" in err and "Traceback" not in err


def test_bad_machine(program, capsys):
    assert main(["audit", str(program), "--machine", "no-such-machine"]) == 2
    err = capsys.readouterr().err
    assert "no-such-machine" in err and "Traceback" not in err


def test_failed_run_leaves_no_files(program, tmp_path, monkeypatch, capsys):
    from gcode.errors import GCodeError

    def audit(path, machine, **kw):
        raise GCodeError("unknown G code G12.3", file=str(path), line=2, col=1,
                         source_line="G12.3")
    monkeypatch.setattr("energy.pipeline.audit", audit)
    before = sorted(os.listdir(tmp_path))
    assert main(["audit", str(program), "--csv", str(tmp_path / "o.csv"), "--report",
                 str(tmp_path / "o.html")]) == 2
    assert f"{program}:2:1: unknown G code G12.3" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == before


# ------------------------------------------------------------------------ the real pipeline

@pytest.fixture(scope="module")
def real_json(tmp_path_factory):
    pytest.importorskip("planner.replan")
    path = tmp_path_factory.mktemp("real") / "small.ngc"
    path.write_text(SMALL_PROGRAM)
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["audit", str(path), "--json"]) == 0
    return json.loads(buf.getvalue())


def test_real_summary_is_consistent(real_json):
    s = real_json
    for v in ("original", "replanned"):
        total = s["axis_energy_j"][v] + s["standby_energy_j"][v] + s["spindle_energy_j"][v]
        assert math.isclose(s["total_energy_j"][v], total, rel_tol=1e-9)
        assert math.isclose(s["total_kwh"][v], s["total_energy_j"][v] / 3.6e6, rel_tol=1e-9)
        assert s["cycle_time_s"][v] > 0
    o, r = s["total_energy_j"]["original"], s["total_energy_j"]["replanned"]
    assert math.isclose(s["savings_pct"], (o - r) / o * 100, rel_tol=1e-9, abs_tol=1e-12)
    assert s["rapids"] == 5 and s["replanned_rapids"] == 3     # the three traverses
    assert s["axis_energy_j"]["replanned"] < s["axis_energy_j"]["original"]
    assert sum(s["not_replanned"].values()) == s["rapids"] - s["replanned_rapids"]
    # a replanned rapid is slower than its G00 reference only when that reference cannot be
    # followed within the drive's limits (planner.rapid.check_plan); the cycle time may grow by
    # those few milliseconds, never by much
    assert s["cycle_time_s"]["replanned"] <= s["cycle_time_s"]["original"] * 1.01


def test_progress_bar_only_on_a_terminal(program, fake, monkeypatch, capsys):
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True
    tty = Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert main(["audit", str(program), "--json"]) == 0
    assert "100.0 %" in tty.getvalue() and tty.getvalue().endswith("\r\x1b[K")
    json.loads(capsys.readouterr().out)          # stdout stays pure JSON


def test_log_written(program, fake, tmp_path, capsys):
    pytest.importorskip("energy.mcap_log")
    from mcap.reader import make_reader
    result, _ = fake
    out = tmp_path / "a.mcap"
    assert main(["audit", str(program), "--json", "--log", str(out)]) == 0
    with out.open("rb") as fh:
        topics = {ch.topic: ch for ch in make_reader(fh).get_summary().channels.values()}
    assert "/summary" in topics
    with out.open("rb") as fh:
        msgs = [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages()
                if ch.topic == "/summary"]
    assert msgs and msgs[-1]["total_energy_j"] == result.summary["total_energy_j"]


@pytest.mark.parametrize("value, rates", [("full", (None, None)), ("50", (50.0, 1000.0)),
                                          ("5000", (5000.0, 5000.0))])
def test_log_rate_reaches_the_logger(program, fake, tmp_path, monkeypatch, capsys, value, rates):
    """--log-rate HZ: every channel but the replanned rapids (1 kHz, or HZ if higher); full: all."""
    import energy.mcap_log
    seen = []
    real = energy.mcap_log.McapLogger

    def logger(path, **kw):
        seen.append((kw["rate_hz"], kw["rapid_rate_hz"]))
        return real(path, **kw)
    monkeypatch.setattr(energy.mcap_log, "McapLogger", logger)
    assert main(["audit", str(program), "--log", str(tmp_path / "a.mcap"),
                 "--log-rate", value]) == 0
    assert seen == [rates]


@pytest.mark.parametrize("value", ["0", "-3", "fast", "inf"])
def test_bad_log_rate(program, fake, tmp_path, capsys, value):
    with pytest.raises(SystemExit) as exc:
        main(["audit", str(program), "--log", str(tmp_path / "a.mcap"), "--log-rate", value])
    assert exc.value.code == 2
    assert "--log-rate" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [program]


def test_failed_run_drops_the_log(program, tmp_path, monkeypatch, capsys):
    pytest.importorskip("energy.mcap_log")
    from gcode.errors import GCodeError

    def audit(path, machine, *, on_segment=None, **kw):
        raise GCodeError("bad", file=str(path), line=1)
    monkeypatch.setattr("energy.pipeline.audit", audit)
    assert main(["audit", str(program), "--log", str(tmp_path / "a.mcap")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["part.ngc"]


def test_program_without_motion(tmp_path, capsys):
    """A program that does nothing still gets a summary, a (header-only) CSV and a report."""
    pytest.importorskip("planner.replan")
    prog = tmp_path / "empty.ngc"
    prog.write_text("(nothing here)\nM2\n")
    assert main(["audit", str(prog), "--json", "--csv", str(tmp_path / "e.csv"), "--report",
                 str(tmp_path / "e.html")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["rapids"] == 0 and s["total_energy_j"] == {"original": 0.0, "replanned": 0.0}
    assert [w for w in s["warnings"] if w.startswith("the program has no moves")], s["warnings"]
    assert "No rapid was replanned" in (tmp_path / "e.html").read_text(encoding="utf-8")
    assert (tmp_path / "e.csv").read_text().startswith("segment,version")


LATHE = """%
O1000 (HAAS LATHE)
G20 G40 G99
T101
G50 S2000
G96 S900 M03
G00 X1.2 Z0.1
G71 P10 Q20 U0.02 W0.005 D0.05 F0.01
N10 G00 X0.5
G01 Z-0.5 F0.005
X0.8 Z-0.8
N20 X1.2
G70 P10 Q20
G00 X2.0 Z1.0
G97 S500
G68 (not applied)
G00 X0.8 Z-1.0
G75 X0.4 P0.05 F0.002
G00 X2.0 Z1.0
M30
%
"""


def test_what_was_not_simulated_is_named_with_its_share_of_the_lines(tmp_path, capsys):
    path = tmp_path / "lathe.nc"
    path.write_text(LATHE)
    report = tmp_path / "r.html"
    assert main(["audit", str(path), "--json", "--report", str(report)]) == 0
    s = json.loads(capsys.readouterr().out)
    codes = {r["code"]: r["lines"] for r in s["not_simulated"]}
    # the lathe cycles and G96 are simulated (tests/test_fanuc_lathe_cycles.py); G68 is not
    assert codes == {"G68": 1}
    text_lines = LATHE.split("\n")       # the file's lines, as an editor numbers them
    assert s["not_simulated_lines_pct"] == pytest.approx(100 / len(text_lines))
    assert "rotation G68" in s["warnings"][0]
    assert "Warning:" in report.read_text() and "G68" in report.read_text()
    assert main(["audit", str(path)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "Warning: not simulated (" in out and "G71" not in out


def test_lathe_roughing_time_is_in_the_audit(tmp_path, capsys):
    """The G71 roughing passes and the G75 pecks are moves of the audit: its cycle time is
    longer than the same program's without the cycle blocks by at least their feed time."""
    path = tmp_path / "lathe.nc"
    path.write_text(LATHE)
    assert main(["audit", str(path), "--json"]) == 0
    full = json.loads(capsys.readouterr().out)
    bare = tmp_path / "bare.nc"
    bare.write_text("\n".join(ln for ln in LATHE.split("\n") if not ln.startswith(("G71", "G75"))))
    assert main(["audit", str(bare), "--json"]) == 0
    less = json.loads(capsys.readouterr().out)
    # the G75: 0.4 in (radius 0.2) of pecks at 0.002 in/rev x 500 rpm = 1 in/min: >= 12 s
    assert full["cycle_time_s"]["original"] - less["cycle_time_s"]["original"] > 12.0


def test_a_milling_program_has_no_warning(capsys):
    from tests.conftest import SAMPLES as SAMPLES_DIR
    assert main(["audit", str(SAMPLES_DIR / "pocket_adaptive.ngc"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["not_simulated"] == [] and s["warnings"] == []


@pytest.mark.parametrize("text, line, word, words", [
    ("G21\nG0 X1 A5\nM2\n", 2, "A5", ("[axes.a]", "--machine", "offcut machines")),
    ("G21\nO<nowhere> call\nM2\n", 2, "O<nowhere>", ("unknown subroutine",)),
    ("G21\nN10 G0 X1\nN20 M98 P1234\nM30\n", 3, "M98",
     ("unknown program O1234", "--subroutine-path")),
])
def test_errors_carry_file_line_col_and_say_what_to_do(tmp_path, capsys, text, line, word, words):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    assert main(["audit", str(path)]) == 2
    err = capsys.readouterr().err
    col = text.split("\n")[line - 1].index(word) + 1
    assert err.startswith(f"{path}:{line}:{col}: "), err
    assert "Traceback" not in err and all(w in err for w in words), err



@pytest.mark.parametrize("dialect", ["linuxcnc", "grbl", "fanuc"])
@pytest.mark.parametrize("move", ["G1 X10 Y5", "G2 X10 Y0 I5 J0"])
def test_a_feed_before_any_f_word_says_to_add_one_in_every_dialect(tmp_path, capsys, dialect, move):
    # the linuxcnc hint once sent the user to --dialect grbl or fanuc, whose audits then stopped
    # at the same line with "feed move with feed 0 mm/min" and no word of why; grbl (error:22)
    # and Fanuc (alarm PS0011) refuse such a move as LinuxCNC does
    path = tmp_path / "p.ngc"
    path.write_text(f"G21 G90 G17\n{move}\nM30\n")
    assert main(["audit", str(path), "--dialect", dialect]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:2:1: "), err
    assert "F word" in err and "--dialect" not in err and "Traceback" not in err, err

COMP = """G21 G90 G17
T1 M6
S1000 M3
G0 X-20 Y-20 Z5
G1 Z-1 F300
G41 D1 G1 X0 Y0
G1 X50
G1 Y30
G1 X0
G1 Y0
G40 G1 X-20 Y-20
G0 Z20
M30
"""


def test_one_tool_table_gives_cutter_compensation_and_the_stock_its_diameter(tmp_path, capsys):
    """``--tool-table`` is one option: the interpreter offsets the G41 path by the table's radius
    (the entry move ends on the 5 mm normal to the first side, an arc rounds the entry corner)
    and the stock model cuts with the table's 10 mm cutter."""
    path, table = tmp_path / "comp.ngc", tmp_path / "tools.tbl"
    path.write_text(COMP)
    table.write_text("T1 P1 D10.0 Z0 ;10 mm end mill\n")
    assert main(["audit", str(path), "--tool-table", str(table), "--stock", "auto",
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["segment_counts"]["arc"] == 1              # the program itself has no arc
    assert "tool table T1" in s["stock"]["tools"]["T1"] and "10 mm" in s["stock"]["tools"]["T1"]
    assert main(["motion", str(path), "--tool-table", str(table)]) == 0
    out = capsys.readouterr().out
    assert "X45.0000 Y5.0000" in out and "not applied" not in out
    assert main(["audit", str(path), "--stock", "auto", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert "arc" not in s["segment_counts"] and "default" in s["stock"]["tools"]["T1"]



def test_a_fast_feed_saving_says_it_is_mostly_time(tmp_path, capsys):
    """``--fast-feed``: a G1 run as a rapid moves at the drives' limits, not at its F. The two
    XY G1s at F3000 are the only moves replanned (the Z ones are single-axis), so the program's
    own totals are theirs: the time they gain, the stand-by and spindle power over it (the spindle
    turns throughout), the axis energy. The savings line says so; without the flag, nothing."""
    path = tmp_path / "ff.ngc"
    path.write_text(FAST_FEEDS)
    assert main(["audit", str(path), "--fast-feed", "2000", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    ff, machine = s["fast_feed"], __import__("planner").load_machine("thesis-dc")
    dt = s["cycle_time_s"]["original"] - s["cycle_time_s"]["replanned"]
    assert ff["replanned"] == s["replanned_rapids"] == 2
    assert ff["time_saved_s"] == pytest.approx(dt, rel=1e-9) and dt > 1.0   # 50 mm at 50 mm/s
    assert ff["standby_spindle_saved_j"] == pytest.approx(
        (machine.standby_power_w + machine.spindle_power_w) * dt, rel=1e-9)
    # the moves after a replanned one start from slightly other drive states: the program's axis
    # energy differs from the two moves' own by that (3 mJ here)
    assert ff["axis_energy_saved_j"] == pytest.approx(
        s["axis_energy_j"]["original"] - s["axis_energy_j"]["replanned"], rel=1e-2)
    assert main(["audit", str(path), "--fast-feed", "2000"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "--fast-feed" in x)
    assert "2 G1 moves run as rapids" in line and "faster than programmed" in line
    assert "stand-by and spindle" in line
    assert main(["audit", str(path)]) == 0
    assert "--fast-feed" not in capsys.readouterr().out
    assert main(["audit", str(path), "--json"]) == 0
    assert "fast_feed" not in json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("argv, says", [
    (["--log-rate", "50"], "--log-rate sets the sample rate of the MCAP log: give --log OUT.mcap"),
    (["--top", "3"], "--top sets how many replanned rapids the HTML report plots: give --report"),
    (["--machine", "no-such-mill"], "offcut: no preset or file named 'no-such-mill'"),
])
def test_an_option_that_would_be_ignored_or_a_machine_that_is_not_there(program, fake, capsys,
                                                                         argv, says):
    # --log-rate without --log and --top without --report did nothing, silently; an unknown
    # machine's message lacked the "offcut:" of every other usage error
    assert main(["audit", str(program), *argv]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err, err
    assert fake[1] == []                                   # refused before any work


def test_optimize_log_rate_needs_log_too(program, tmp_path, capsys):
    assert main(["optimize", str(program), "-o", str(tmp_path / "out.ngc"),
                 "--log-rate", "full"]) == 2
    assert "--log-rate sets the sample rate of the MCAP log" in capsys.readouterr().err
    assert not (tmp_path / "out.ngc").exists()
