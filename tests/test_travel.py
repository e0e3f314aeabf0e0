"""Moves beyond the machine's travel are named in the audit's warnings."""

from __future__ import annotations

import dataclasses

from energy.pipeline import audit
from gcode import Source
from planner import load_machine


def with_travel(machine, **travel):
    axes = {n: (dataclasses.replace(a, travel_mm=travel[n]) if n in travel else a)
            for n, a in machine.axes.items()}
    return dataclasses.replace(machine, axes=axes)


PROGRAM = "G21 G90\nG0 Z5\nG0 X50 Y20\nG1 X120 F600\nG0 X-5\nG0 X10\nM2\n"


def test_moves_beyond_the_travel_are_warned_with_their_lines():
    machine = with_travel(load_machine("thesis-dc"), x=(0.0, 100.0))
    res = audit(Source.from_text(PROGRAM, "t.ngc"), machine)
    travel = [w for w in res.summary["warnings"] if "travel" in w]
    assert len(travel) == 1
    assert travel[0].startswith("X goes beyond the machine's travel 0..100 mm")
    assert "to -5..120 mm" in travel[0] and "lines 4, 5" in travel[0]


def test_no_warning_within_the_travel_or_without_one():
    machine = with_travel(load_machine("thesis-dc"), x=(-10.0, 200.0))
    assert not [w for w in audit(Source.from_text(PROGRAM, "t.ngc"), machine).summary["warnings"]
                if "travel" in w]
    assert not [w for w in audit(Source.from_text(PROGRAM, "t.ngc"), "thesis-dc").summary["warnings"]
                if "travel" in w]
