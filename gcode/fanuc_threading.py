"""The Fanuc/Haas G76 threading cycle, pass by pass, as pure functions of its words.

Two forms (Fanuc 0i/30i "multiple repetitive cycle" manuals; Haas lathe manual):

* Fanuc two-block: ``G76 P(m)(r)(a) Q(dmin) R(d)`` sets the finishing passes ``m``, the chamfer
  ``r`` (tenths of a lead; not simulated), the tool angle ``a`` (deg), the minimum cut ``dmin`` and
  the finishing allowance ``d``; then ``G76 X(U) Z(W) R(i) P(k) Q(dd) F(L)`` cuts: root
  diameter X at the end Z, taper ``i`` (radius, start minus end), thread height ``k`` and first
  cut depth ``dd`` (both radius), lead ``L``.
* Haas one-block: ``G76 X Z K D F [A] [I]``: height ``K``, first cut depth ``D``, tool angle ``A``,
  taper ``I`` (radius), lead ``F``; the minimum cut and the finishing allowance are 0 and there is
  one finishing pass (Haas settings 99 and 86 at zero).

Passes (both forms): the n-th cut is ``dd * sqrt(n)`` deep (constant chip area), at least ``dmin``
deeper than the one before, while shallower than ``k - d``; then one pass at ``k - d`` (if
``d > 0``) and ``m`` passes at the full height ``k``. Each pass starts from the cycle's start point
A: rapid to the pass's Z (shifted along the thread by ``depth * tan(a/2)``, flank infeed; no move
for a = 0), rapid in to the depth, thread to the end Z (the end shifted alike), rapid out to A's X, rapid back to A.
Coordinates are program-frame mm, X as a radius; the thread feeds advance one lead per revolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class FanucThreadingError(ValueError):
    """G76 words a Fanuc/Haas control refuses."""


@dataclass(slots=True)
class ThreadSetup:
    """The first block of the two-block form (kept modal, as the control keeps it)."""
    finish_passes: int = 1
    tool_angle_deg: float = 0.0
    min_cut_mm: float = 0.0
    finish_allowance_mm: float = 0.0


def depths(height: float, first: float, setup: ThreadSetup) -> list[float]:
    """The depth (from the thread crest, radius mm) of every pass, in order."""
    if height <= 0:
        raise FanucThreadingError("G76: the thread height must be greater than 0")
    if first <= 0:
        raise FanucThreadingError("G76: the first cut depth must be greater than 0")
    if setup.finish_passes < 1:
        raise FanucThreadingError("G76: at least one finishing pass")
    rough_to = height - setup.finish_allowance_mm
    if rough_to <= 0:
        raise FanucThreadingError("G76: the finishing allowance is not less than the thread "
                                  "height")
    out: list[float] = []
    n = 1
    while True:
        d = first * math.sqrt(n)
        if out and d - out[-1] < setup.min_cut_mm:
            d = out[-1] + setup.min_cut_mm
        if d >= rough_to - 1e-12:
            break
        out.append(d)
        n += 1
    if setup.finish_allowance_mm > 0:
        out.append(rough_to)
    out.extend([height] * setup.finish_passes)
    return out


def passes(start_x: float, start_z: float, end_x: float, end_z: float, height: float,
           first: float, taper: float, setup: ThreadSetup) -> list[tuple[str, float, float]]:
    """The moves ``(kind, x, z)`` (``kind`` ``"rapid"`` or ``"thread"``) of one cutting block
    from the start point A ``(start_x, start_z)`` to a root radius ``end_x`` at ``end_z``."""
    if end_z == start_z:
        raise FanucThreadingError("G76: the end Z is the start Z (no thread length)")
    inward = -1.0 if end_x < start_x else 1.0          # -1: outside thread, towards the axis
    crest = end_x - inward * height
    along = -1.0 if end_z < start_z else 1.0
    slope = math.tan(math.radians(setup.tool_angle_deg) / 2)
    moves: list[tuple[str, float, float]] = []
    for d in depths(height, first, setup):
        shift = along * d * slope
        x = crest + inward * d
        if shift:
            moves.append(("rapid", start_x, start_z + shift))
        moves += [("rapid", x + taper, start_z + shift), ("thread", x, end_z + shift),
                  ("rapid", start_x, end_z + shift), ("rapid", start_x, start_z)]
    return moves


def setup_from_words(p: "float | None", q_mm: "float | None", r_mm: "float | None",
                     old: ThreadSetup) -> ThreadSetup:
    """The first block ``G76 P(m)(r)(a) Q(dmin) R(d)``: words not given keep ``old``'s values;
    ``q_mm`` already converted from least increments."""
    setup = ThreadSetup(old.finish_passes, old.tool_angle_deg, old.min_cut_mm,
                        old.finish_allowance_mm)
    if p is not None:
        code = round(p)
        if code < 0 or abs(p - code) > 1e-6 or code > 999999:
            raise FanucThreadingError(f"G76 P{p:g}: expected six digits mmrraa (finishing "
                                      "passes, chamfer, tool angle)")
        setup.finish_passes = code // 10000
        setup.tool_angle_deg = float(code % 100)
        if setup.tool_angle_deg not in (0.0, 29.0, 30.0, 55.0, 60.0, 80.0):
            raise FanucThreadingError(f"G76 P{p:g}: tool angle {code % 100} is not one of 80, "
                                      "60, 55, 30, 29, 0")
    if q_mm is not None:
        if q_mm < 0:
            raise FanucThreadingError("G76 Q (minimum cut) cannot be negative")
        setup.min_cut_mm = q_mm
    if r_mm is not None:
        if r_mm < 0:
            raise FanucThreadingError("G76 R (finishing allowance) cannot be negative")
        setup.finish_allowance_mm = r_mm
    return setup
