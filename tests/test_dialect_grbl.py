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
