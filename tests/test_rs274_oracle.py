"""The interpreter against LinuxCNC's own (``rs274 -g``) on every corpus program it accepts.

Same sequence of rapids, feeds and arcs; end points and arc centres within one printed digit of
rs274's four decimals (1e-4 program units: 1e-4 mm for metric programs, 2.54e-4 mm for inch
ones), plane and signed turn count equal. Positions are compared in machine mm: ``tests.rs274``
undoes rs274's program-frame/program-units printing. Programs rs274 rejects (Fanuc/Haas codes,
FreeCAD's K0 arcs, no program end) must interpret without error under the dialect their origin
suggests, but for those every controller refuses too (:data:`NOT_G_CODE`).
"""

from __future__ import annotations

import pytest

from gcode import GCodeError, Settings, dialects, interpret
from tests.conftest import CORPUS, corpus_manifest
from tests.rs274 import compare, have_rs274, our_moves, rs274_moves

TOOLS = CORPUS / "rs274_tools.tbl"
needs_rs274 = pytest.mark.skipif(not have_rs274(), reason="LinuxCNC rs274 not installed")

ACCEPTED = [r["file"] for r in corpus_manifest() if r["rs274_ok"] == "yes"]
REJECTED = [r for r in corpus_manifest() if r["rs274_ok"] != "yes"]

def suggested_dialect(row: dict) -> str:
    """The dialect a program's origin (manifest generator/notes) suggests."""
    text = (row["file"] + " " + row["generator"] + " " + row["notes"]).lower()
    if "grbl" in text or "jscut" in text:
        return "grbl"
    return "fanuc"


def _params(names):
    return list(names) or \
        [pytest.param("(no corpus)", marks=pytest.mark.skip(reason="corpus absent"))]


@needs_rs274
@pytest.mark.parametrize("name", _params(ACCEPTED))
def test_same_moves_as_rs274(name, corpus):
    path = corpus / name
    theirs = rs274_moves(path, TOOLS)
    assert theirs, "rs274 printed no moves"
    ours = our_moves(interpret(path, dialect="linuxcnc", settings=Settings.with_tool_table(TOOLS)))
    problem = compare(theirs, ours, name=name)
    assert problem is None, problem


@needs_rs274
@pytest.mark.parametrize("name", _params(ACCEPTED))
def test_auto_dialect_agrees_too(name, corpus):
    """Whatever ``dialect="auto"`` picks for a program rs274 accepts, the moves are the same
    (some of them carry Fanuc signs, e.g. an O-number header)."""
    path = corpus / name
    if dialects.detect(path.read_bytes())[0] == "linuxcnc":
        pytest.skip("auto picks linuxcnc: covered by test_same_moves_as_rs274")
    ours = our_moves(interpret(path, settings=Settings.with_tool_table(TOOLS)))
    assert compare(rs274_moves(path, TOOLS), ours, name=name) is None


#: Rejected programs we reject too, on purpose, with a positioned error (not a crash): not
#: G-code, or a move no controller runs.
NOT_G_CODE = {
    "fusion360_grbl_sheeptile.nc":
        "a G1 before any F word (line 14, its first positioning move): rs274 refuses it, grbl 1.1 "
        "answers error:22 (feed rate not set), and so does offcut in every dialect",
    "hand_intelitek_drill5_macros.nc":
        "Intelitek-specific text: '#1=.' (a bare decimal point as a value) and an M22 logging "
        "line with '@D @TD' tokens after the comment; both are reported as syntax errors",
}


def _rejected_params():
    if not REJECTED:
        return [pytest.param(None, marks=pytest.mark.skip(reason="corpus absent"))]
    return [pytest.param(r, marks=pytest.mark.xfail(reason=NOT_G_CODE[r["file"]], strict=True,
                                                    raises=GCodeError))
            if r["file"] in NOT_G_CODE else r for r in REJECTED]


@pytest.mark.parametrize("row", _rejected_params(), ids=lambda r: r["file"] if r else "none")
def test_programs_rs274_rejects_interpret_under_their_dialect(row, corpus):
    path = corpus / row["file"]
    segments = list(interpret(path, dialect=suggested_dialect(row)))
    kinds = {s.kind for s in segments}
    assert {"rapid", "feed"} <= kinds
    assert segments[-1].kind == "program_end"
