"""The 4th-axis preset (vmc-yaskawa-sgmsh-4axis, built on vmc-yaskawa-sgmsh with ``base =``):
A rapids are classified like linear ones; a machine without the axis names the presets that have
it (the corpus-free counterpart of tests/test_rotary_axes.py)."""

from __future__ import annotations

import pytest

from planner import load_machine
from planner.classify import classify_move
from planner.errors import MachineError
from planner.machine_file import presets_with_axis

PRESET = "vmc-yaskawa-sgmsh-4axis"


def test_the_4th_axis_preset_drives_a_with_the_x_motor_and_is_the_only_one_with_a():
    base = load_machine("vmc-yaskawa-sgmsh")
    four = load_machine(PRESET)
    a = four.axes["a"]
    assert a.mm_per_rev == 4.0                        # 360 deg / 90:1 worm, deg per motor rev
    assert a.motor == base.axes["x"].motor            # the same SGMSH-10A as X
    assert presets_with_axis("a") == [PRESET]         # the preset's A comes from its own file
    assert presets_with_axis("b") == []


def test_an_a_rapid_is_eligible_like_a_linear_one():
    got = classify_move((0, 0, 10, 0, 0, 0), (50, 0, 10, 90, 0, 0), 5.0)
    assert got.eligible and got.rapid_class == "traverse"


def test_a_machine_without_the_axis_names_the_presets_that_have_it(tmp_path):
    from energy.pipeline import audit
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G90 G0 Z10\nG0 X10 A45\nG1 X20 A90 F500\nM2\n")
    with pytest.raises(MachineError) as info:
        audit(str(prog), "thesis-dc")
    err = info.value
    assert (err.line, err.col) == (2, 8)              # the A word of `G0 X10 A45`
    assert "moves axis A" in str(err) and f"presets with an A axis: {PRESET}" in err.hint


def test_the_hint_says_a_y_axis_and_no_preset_has_a_b_axis(tmp_path):
    """The article goes with the letter as it is said: "a Y axis" (a lathe given a mill program),
    "a B axis"; "an A axis" above."""
    from energy.pipeline import audit
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G90 G0 Z10\nG0 X10 Y5\nM2\n")
    with pytest.raises(MachineError) as info:
        audit(str(prog), "lathe-yaskawa-sgmsh")
    assert "presets with a Y axis: " in info.value.hint
    prog.write_text("G21 G90 G0 Z10\nG0 X10 B5\nM2\n")
    with pytest.raises(MachineError) as info:
        audit(str(prog), "thesis-dc")
    assert "no preset has a B axis" in info.value.hint
