"""The 4th-axis preset: vmc-yaskawa-sgmsh plus a rotary A table; A rapids are classified like
linear ones; a machine without the axis names the presets that have it."""

from __future__ import annotations

import pytest

from planner import load_machine
from planner.classify import classify_move
from planner.errors import MachineError
from planner.machine_file import presets_with_axis


def test_the_4th_axis_preset_is_the_3_axis_mill_plus_a():
    base = load_machine("vmc-yaskawa-sgmsh")
    four = load_machine("vmc-yaskawa-sgmsh-4th")
    assert list(four.axes) == ["x", "y", "z", "a"]
    for name in "xyz":
        assert four.axes[name] == base.axes[name]
    a = four.axes["a"]
    assert a.mm_per_rev == 4.0                        # 360 deg / 90:1 worm, deg per motor rev
    assert a.motor == base.axes["x"].motor            # the same SGMSH-10A as X
    assert presets_with_axis("a") == ["vmc-yaskawa-sgmsh-4th"]
    assert presets_with_axis("b") == []


def test_an_a_rapid_is_eligible_like_a_linear_one():
    got = classify_move((0, 0, 10, 0, 0, 0), (50, 0, 10, 90, 0, 0), 5.0)
    assert got.eligible and got.rapid_class == "traverse"


def test_a_machine_without_the_axis_names_the_presets_that_have_it(tmp_path):
    from energy.pipeline import audit
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G90 G0 Z10\nG0 X10 A45\nG1 X20 A90 F500\nM2\n")
    with pytest.raises(MachineError, match="presets with axis a: vmc-yaskawa-sgmsh-4th"):
        audit(str(prog), "thesis-dc")
