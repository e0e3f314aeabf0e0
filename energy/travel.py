"""Moves beyond the machine's travel: a warning for the audit summary, or an error at once for a
position no machine of that travel could reach.

A machine file may give an axis's travel (``travel_mm = [low, high]``, the soft limits in the
coordinates the program's positions are in); a program that commands a position outside it would
stop on a real machine. Two cases:

* a position beyond the travel by less than the travel's own length (a work zero placed
  differently from what the machine file assumes, a program for a slightly larger machine): the
  audit runs it and names the lines in a warning;
* a position further out than that (``X10000000``, a typo): :class:`BeyondReach`, raised when the
  interpreter hands the move on, before it is profiled or simulated. Such a move cannot happen
  on the machine, so there is no energy to audit, and sampling it would take minutes and gigabytes
  (LinuxCNC too refuses a program that exceeds the machine's limits before it runs).
"""

from __future__ import annotations

from gcode.motion import AXES, ROTARY_AXES
from planner.errors import MachineError

MAX_LINES_SHOWN = 10


class BeyondReach(MachineError):
    """A programmed position further outside an axis's travel than the travel's length (``axis``:
    the axis; the audit turns it into a ``file:line:col`` error at the axis word)."""


def _unit(name: str) -> str:
    return "deg" if name in ROTARY_AXES else "mm"


class TravelCheck:
    """Observes the moves of a program and remembers, per axis, the positions beyond its travel;
    raises :class:`BeyondReach` for a position beyond any reach (module docstring)."""

    def __init__(self, machine):
        self._limits = {AXES.index(name): (name, axis.travel_mm)
                        for name, axis in machine.axes.items()
                        if axis.travel_mm is not None and name in AXES}
        self._beyond: dict[str, dict] = {}

    def observe(self, seg) -> None:
        if not self._limits or seg.kind not in ("rapid", "feed", "arc"):
            return
        end = seg.end
        for k, (name, (low, high)) in self._limits.items():
            v = end[k]
            if v < low - 1e-9 or v > high + 1e-9:
                span = high - low
                if v < low - span or v > high + span:
                    unit = _unit(name)
                    raise BeyondReach(
                        f"{name.upper()} = {v:.10g} {unit} is beyond any reach of the machine's "
                        f"travel {low:g}..{high:g} {unit} (more than the travel's length outside "
                        f"it: a typo?); positions from {low - span:g} to {high + span:g} {unit} are "
                        f"audited with a warning", axis=name)
                entry = self._beyond.setdefault(name, {"lines": [], "count": 0, "min": v, "max": v,
                                                      "travel": (low, high)})
                entry["count"] += 1
                entry["min"] = min(entry["min"], v)
                entry["max"] = max(entry["max"], v)
                if len(entry["lines"]) < MAX_LINES_SHOWN:
                    entry["lines"].append(seg.line)

    def warnings(self) -> "list[str]":
        out = []
        for name, e in self._beyond.items():
            low, high = e["travel"]
            lines = ", ".join(str(n) for n in e["lines"])
            more = f" and {e['count'] - len(e['lines'])} more" if e["count"] > len(e["lines"]) else ""
            unit = _unit(name)
            out.append(f"{name.upper()} goes beyond the machine's travel {low:g}..{high:g} {unit} "
                       f"(to {e['min']:g}..{e['max']:g} {unit}; a real machine stops there): "
                       f"line{'s' if e['count'] > 1 else ''} {lines}{more}")
        return out
