"""grbl recognised without ``$`` lines, from signs named in the reason (never silently)."""

from __future__ import annotations

import pytest

from gcode import Source, dialects, interpret


@pytest.mark.parametrize("text,why", [
    ("(Exported by FreeCAD)\n(Post Processor: grbl_post)\nG17 G90\nG0 X1\nM2\n",
     "header comment names grbl: Post Processor: grbl_post"),
    ("; Generated for GRBL 1.1\nG21 G90\nG0 X1\n", "header comment names grbl: Generated for GRBL 1.1"),
    ("G21 G90\nM4 S0\nG1 X1 S500 F800\nG1 X2 S200\nG1 X3 S900\nM5\n",
     "laser power S words on G1/G2/G3 lines (grbl laser mode)"),
    ("$H\nG0 X1\n", "$ command lines"),
])
def test_grbl_signs(text, why):
    assert dialects.detect(text.encode()) == ("grbl", why)


@pytest.mark.parametrize("text", [
    "G21 G90\nM3 S12000\nG1 X1 F800\nG1 X2\nM2\n",            # spindle S once: not laser
    "(grblish part name)\nG0 X1\nM2\n",                        # not the word grbl
    "G21\n" + "G0 X1\n" * 50 + "(made for grbl)\nM2\n",         # past the header lines
])
def test_not_grbl(text):
    assert dialects.detect(text.encode())[0] == "linuxcnc"


def test_the_audit_names_the_dialect_and_why():
    src = Source.from_text("(Post Processor: grbl_post)\nG21 G90\nG1 X1 F100\nM2\n", name="t.nc")
    segs = list(interpret(src))
    assert segs[0].code == "dialect" and segs[0].detail.startswith("grbl (header comment")
    assert [s.kind for s in segs if s.kind in ("feed", "event")][1:] == ["feed"]


def test_auto_reads_a_program_without_signs_as_the_grbl_machine_it_runs_on(tmp_path):
    # a user with a grbl machine file expects its controller to decide when the program gives
    # no sign; a sign in the program still wins, and so does an explicit --dialect
    from energy.pipeline import audit
    from planner.machine_file import loads_machine
    grbl = loads_machine('base = "thesis-dc"\n[controller]\nkind = "grbl"\n', name="my_grbl")
    plain = tmp_path / "plain.nc"
    plain.write_text("G21 G90\nG0 X5 Y5\nG1 X10 F600\nM2\n")
    haas = tmp_path / "haas.nc"
    haas.write_text("%\nO1234\nG21 G90\nG0 X5 Y5\nG1 X10 F600\nM30\n%\n")
    summary = audit(str(plain), grbl).summary
    assert summary["dialect"] == "grbl"
    assert summary["dialect_reason"] == ("no Fanuc/Haas or grbl signs; the machine's controller "
                                         "is grbl")
    assert audit(str(haas), grbl).summary["dialect"] == "fanuc"
    assert audit(str(plain), grbl, dialect="linuxcnc").summary["dialect"] == "linuxcnc"
    assert audit(str(plain), "thesis-dc").summary["dialect"] == "linuxcnc"


def test_the_cli_says_the_machine_decides_and_motion_without_a_machine_reads_linuxcnc(tmp_path,
                                                                                      capsys):
    import json
    from energy.cli import main
    machine = tmp_path / "my_grbl.toml"
    machine.write_text('base = "thesis-dc"\n[controller]\nkind = "grbl"\n')
    plain = tmp_path / "plain.nc"
    plain.write_text("G21 G90\nG0 X5 Y5\nG1 X10 F600\nM2\n")
    assert main(["audit", str(plain), "--machine", str(machine), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dialect"] == "grbl"
    assert main(["motion", str(plain)]) == 0
    assert "dialect: linuxcnc (no Fanuc/Haas or grbl signs)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["audit", "--help"])
    assert 'read as the machine\'s controller\'s: grbl under [controller] kind = "grbl"' in \
        " ".join(capsys.readouterr().out.split())
