"""Moves beyond the machine's travel: a warning for the audit summary.

A machine file may give an axis's travel (``travel_mm = [low, high]``, machine coordinates, the
soft limits); a program that commands a position outside it would stop on a real machine (or is a
typo, like ``X10000000``). The audit still runs it and says so, with the lines."""

from __future__ import annotations

from gcode.motion import AXES

MAX_LINES_SHOWN = 10


class TravelCheck:
    """Observes the moves of a program and remembers, per axis, the positions beyond its travel."""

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
            unit = "deg" if name in ("a", "b", "c") else "mm"
            out.append(f"{name.upper()} goes beyond the machine's travel {low:g}..{high:g} {unit} "
                       f"(to {e['min']:g}..{e['max']:g} {unit}; a real machine stops there): "
                       f"line{'s' if e['count'] > 1 else ''} {lines}{more}")
        return out
