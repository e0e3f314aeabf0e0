"""grbl 1.1's block rules under ``--dialect grbl`` (``gcode.grbl_rules``).

Each case is a block grbl 1.1's ``gc_execute_line`` (gnea/grbl, ``grbl/gcode.c``) refuses, with
the error number it reports (``grbl/report.h``), read off the source: the error names that code
and points at the word; the blocks grbl accepts read on. Both the hot path and the parser's path
are run (a rule must not depend on which path a line takes).
"""

from __future__ import annotations

import pytest

from gcode import GCodeError, Source, interpret
from gcode.interpreter import Interpreter
from gcode.motion import ProgramEnd
from tests.conftest import CORPUS, corpus_manifest


def _run(text: str, hot_path: bool = True):
    src = Source.from_text(text, name="t.nc")
    saved = Interpreter.hot_path
    Interpreter.hot_path = hot_path
    try:
        return list(interpret(src, dialect="grbl"))
    finally:
        Interpreter.hot_path = saved


@pytest.mark.parametrize("hot_path", [True, False])
@pytest.mark.parametrize("text,code,col", [
    # error:36, unused value words (STEP 3's last check)
    ("G21 G90\nG1 X1 F100 P2\n", 36, 12),           # P: only G4 / G10 use it
    ("G0 X0 Y0\nG2 X1 Y1 R1 I0 F100\n", 36, 13),     # radius format: I is left unused
    ("G0 X0\nG1 X1 L2 F100\n", 36, 7),               # L: only G10
    ("G0 X0\nG0 X1 R5\n", 36, 7),                    # R without an arc
    ("G0 X0\nG2 X1 Y0 I.5 F100\nI1 J1\n", 36, 1),     # arc words alone: no axis command
    ("G0 X0\nG4 P1 L1\n", 36, 7),
    # error:24, two axis commands (G0-G3, G10/28/30/92, G43.1/G49), with or without axis words
    ("G21\nG0 G49 X1\n", 24, 4),
    ("G21\nG1 G92 X0 F100\n", 24, 4),
    ("G21\nG28 G0\n", 24, 5),
    # error:21, one code per modal group (G80 is in the motion group; M7 M8 M9 are one group)
    ("G21\nG0 G80\n", 21, 4),
    ("G21\nM7 M8\n", 21, 4),
    ("G20 G21\n", 21, 5),
    # error:25 repeated word, error:28 missing value word
    ("G0 X1 X2\n", 25, 7),
    ("G0 X0\nG4\n", 28, 1),
    ("G0 X0\nG10 L20 X0\n", 28, 1),
    # arcs: error:26 no axis word, 32 none in the plane, 33 invalid target, 34 radius too small,
    # 35 no centre offset in the plane
    ("G0 X0\nG2 I5 J0 F100\n", 26, 1),
    ("G0 X0\nG2 Z1 I5 F100\n", 32, 1),
    ("G0 X0 Y0\nG2 X0 Y0 R2 F100\n", 33, 1),
    ("G0 X0 Y0\nG2 X10 Y0 I4 F100\n", 33, 1),
    ("G0 X0 Y0\nG2 X10 Y0 R2 F100\n", 34, 1),
    ("G0 X0 Y0\nG2 X10 Y0 K1 F100\n", 35, 1),
    # error:31 axis words with G80
    ("G0 X0\nG80 X1\n", 31, 1),
])
def test_grbl_refuses_what_grbl_refuses(text, code, col, hot_path):
    with pytest.raises(GCodeError) as exc:
        _run(text, hot_path)
    e = exc.value
    assert f"grbl error:{code}" in str(e)
    assert (e.line, e.col) == (text.count("\n") - (not text.endswith("\n")), col), str(e)


@pytest.mark.parametrize("text", [
    "G21 G90\nG0 X0 Y0\nG2 X10 Y0 I5 J0 K0 F100\nG3 X0 Y0 R5\nM2\n",   # K0 on a G17 arc: used
    "G0 X0\nG4 P0.5\nG10 L20 P1 X0 Y0\nG92 X1\nG92.1\nG28 G91 Z0\nM2\n",
    "G0 X0\nG18 G2 X10 Z0 I5 K0 F100\nG17\nM3 S1000\nM8\nM9\nM5\nM30\n",
    "N10 G0 X1 T2 S100 F100\nG1 X2\nG0 G53 Z0\nG43.1 Z1\nG49\nM2\n",
])
def test_grbl_accepts_what_grbl_accepts(text):
    for hot_path in (True, False):
        assert not [s for s in _run(text, hot_path) if getattr(s, "code", "") == "grbl"]


def test_codes_grbl_lacks_are_warned_once_and_read_on():
    """A canned cycle, G98, Q and M6 are grbl 1.1's error:20; grblHAL and other forks run them,
    so the program reads on (as LinuxCNC reads it) with one warning per code."""
    text = ("G21 G90\nG0 X0 Y0 Z5\nG98 G83 X1 Y1 Z-3 R1 Q1 F100\nX2\nG80\n"
            "G83 X3 Y1 Z-3 R1 Q1\nG80\nT2 M6\nM2\n")
    for hot_path in (True, False):
        segs = _run(text, hot_path)
        warned = [(s.detail.split(":")[0], s.line) for s in segs if getattr(s, "code", "") == "grbl"]
        assert warned == [("G98", 3), ("G83", 3), ("Q", 3), ("M6", 8)]
        assert "grbl error:20" in next(s.detail for s in segs if getattr(s, "code", "") == "grbl")
        assert sum(s.kind == "feed" for s in segs) >= 6      # the two cycles' holes were drilled


def test_other_dialects_keep_their_rules():
    src = Source.from_text("G0 X0\nG1 X1 F100 P2\nM2\n", name="t.nc")
    segs = list(interpret(src, dialect="fanuc"))          # Fanuc: P is accepted, as before
    assert not [s for s in segs if getattr(s, "code", "") == "grbl"]


def _grbl_corpus():
    rows = [r for r in corpus_manifest()
            if "grbl" in (r["file"] + r["generator"] + r["notes"]).lower()
            or "jscut" in r["file"].lower()]
    return [r["file"] for r in rows] or [
        pytest.param(None, marks=pytest.mark.skip(reason="corpus absent"))]


#: grbl programs of the corpus that grbl 1.1 itself refuses, and the line it stops at.
GRBL_REFUSES = {"fusion360_grbl_sheeptile.nc": 14}      # a G1 before any F word: error:22


@pytest.mark.parametrize("name", _grbl_corpus())
def test_grbl_corpus_reads(name):
    """Every grbl program of the corpus reads under grbl's rules; the codes grbl 1.1 lacks are
    warnings (the FreeCAD G83 drilling program, the Fusion program with M6). A program grbl
    refuses stops at that line with grbl's error number."""
    if name in GRBL_REFUSES:
        with pytest.raises(GCodeError) as err:
            list(interpret(CORPUS / name, dialect="grbl"))
        assert err.value.line == GRBL_REFUSES[name] and "error:22" in str(err.value)
        return
    segs = list(interpret(CORPUS / name, dialect="grbl"))
    assert isinstance(segs[-1], ProgramEnd)


def test_the_audit_says_where_grbl_would_stop():
    from energy.pipeline import audit
    src = Source.from_text("G21 G90\nG0 X0 Y0 Z5\nG98 G81 X10 Y5 Z-1 R1 F200\nG80\nG0 X0 Y0\nM2\n",
                           name="t.nc")
    warnings = audit(src, "thesis-dc", dialect="grbl").summary["warnings"]
    assert [w for w in warnings if w.startswith(
        "grbl 1.1 would stop this program at line 3 (grbl error:20): it has no G98 (line 3), "
        "G81 (line 3)")], warnings
