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
