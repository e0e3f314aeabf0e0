"""Canned drilling cycles (G73 G81 G82 G83 G84 G85 G86 G89) expanded into rapids, feeds and dwells
exactly the way LinuxCNC 2.9 does it (``interp_cycles.cc``), in any plane. G84 gives LinuxCNC's moves (feed in, spindle reversed, dwell P, feed out); the
spindle synchronisation of a real tapping cycle is not modelled.

Coordinates are machine mm. ``a``/``b`` are the plane's two axes and ``c`` its normal (the drilling
axis): Z for G17, Y for G18, X for G19. The sequence per hole (``CYCLE_MACRO``): traverse in the
plane at the current clearance height, traverse down to R if not there, the cycle's own moves, and
the retract to the clearance height (R in G99, the height where the cycle started in G98).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import repeat
from math import copysign

from gcode.motion import AxisMoves, Dwell, MoveRun, Spindle, walk_legs
from gcode.segment_build import new_feed, new_rapid

#: LinuxCNC's G83_RAPID_DELTA (0.010 inch): how far above the last depth a peck rapid stops (G83)
#: and how far a G73 peck backs off.
PECK_CLEARANCE_MM = 0.010 * 25.4


#: The cycles that make rapids and feeds only (``expand``'s ``runs``)
_MOVES_ONLY = (730, 810, 830, 850)


class CycleError(ValueError):
    """A canned cycle that cannot run (no Z, R below Z, Q <= 0 ...)."""


@dataclass(slots=True)
class CycleCall:
    """One canned-cycle block, already converted to mm (not yet offset).

    ``z`` and ``r`` are the programmed values (absolute program coordinates in G90, increments in
    G91); ``xy`` the in-plane words (``None`` where not written); ``polar`` the ``@``/``^`` words."""
    code: int
    a_word: "float | None"
    b_word: "float | None"
    z: float
    r: float
    repeats: int
    q_mm: float
    dwell_s: float
    polar_radius: "float | None" = None
    polar_angle_deg: "float | None" = None


def expand(call: CycleCall, pos: list, off: tuple, plane_axes: tuple[int, int, int],
           absolute: bool, retract_to_r: bool, feed_mm_min: float, spindle: "tuple[str, float]",
           line: int, out: list, inverse_time: bool = False,
           initial_level: "float | None" = None, runs: bool = False) -> tuple:
    """Append the moves of one canned-cycle block to ``out``, update ``pos`` (machine mm) and
    return it as a tuple (the last move's end).

    ``initial_level`` is the drilling-axis height before the first cycle block of the current run
    of cycle blocks (LinuxCNC 2.9's ``cycle_il``): in G98 each hole starts and ends there, even
    after a G99 hole in between; in G99 the start height is where the tool is. ``runs``: the
    moves of a cycle that makes moves only (G73 G81 G83 G85) as one ``MoveRun``. Every cycle's
    holes are the same moves along the drilling axis (:func:`_hole_moves`) and events
    (:data:`_HOLE_EVENTS`); only their positions differ."""
    a, b, c = plane_axes
    old_cc = pos[c] if retract_to_r or initial_level is None else initial_level
    polar = call.polar_radius is not None or call.polar_angle_deg is not None
    if absolute:
        a_inc = b_inc = 0.0
        r = call.r + off[c]
        cc = call.z + off[c]
        aa = call.a_word + off[a] if call.a_word is not None else pos[a]
        bb = call.b_word + off[b] if call.b_word is not None else pos[b]
        if polar:
            pr, pa = _polar_of(pos[a] - off[a], pos[b] - off[b])
            rad = call.polar_radius if call.polar_radius is not None else pr
            ang = call.polar_angle_deg if call.polar_angle_deg is not None else pa
            aa = rad * math.cos(math.radians(ang)) + off[a]
            bb = rad * math.sin(math.radians(ang)) + off[b]
    else:
        a_inc = call.a_word or 0.0
        b_inc = call.b_word or 0.0
        r = call.r + old_cc
        cc = r + call.z
        aa, bb = pos[a], pos[b]
    if r < cc:
        raise CycleError("R clearance plane is below the bottom of the canned cycle "
                         f"(R={r - off[c]:.4f} mm, bottom {cc - off[c]:.4f} mm)")
    if call.repeats < 1:
        raise CycleError(f"canned cycle repeat count L must be at least 1 (L{call.repeats})")
    if call.code in (730, 830) and call.q_mm <= 0.0:
        raise CycleError("canned cycle Q (peck depth) must be positive")

    code = call.code
    if code == 840 and spindle[0] != "cw":
        raise CycleError("G84 needs the spindle turning clockwise (M3)")
    if code == 860 and spindle[0] == "off":
        raise CycleError("G86 needs the spindle turning")
    if code not in _HOLE_EVENTS:  # pragma: no cover - guarded by the caller
        raise CycleError(f"canned cycle G{code / 10:g} is not supported")
    start = tuple(pos)
    # The moves come in legs: a rapid to a base pose, then moves along the drilling axis c (a
    # first rapid down to R, then one leg per hole).
    bases: list = []
    legs: list = []
    if old_cc < r:
        pos[c] = r
        bases.append(tuple(pos))
        legs.append(AxisMoves(r, (), ()))
        old_cc = r
    clear_cc = r if retract_to_r else old_cc
    for _ in range(call.repeats):
        if polar and not absolute:
            pr, pa = _polar_of(aa - off[a], bb - off[b])
            pr += call.polar_radius or 0.0
            pa += call.polar_angle_deg or 0.0
            aa = pr * math.cos(math.radians(pa)) + off[a]
            bb = pr * math.sin(math.radians(pa)) + off[b]
        else:
            aa += a_inc
            bb += b_inc
        pos[a] = aa
        pos[b] = bb
        pos[c] = old_cc
        bases.append(tuple(pos))
        legs.append(_hole_leg(code, old_cc, r, cc, clear_cc, call.q_mm, feed_mm_min))
        old_cc = clear_cc
    pos[c] = clear_cc
    end = tuple(pos)
    if runs and code in _MOVES_ONLY:
        out.append(MoveRun(start, end, c, bases, legs, line, "cycle", inverse_time))
        return end
    # the segments, with a hole's events after its feed to the bottom and after its last move
    after_bottom, after_last = _HOLE_EVENTS[code]
    walk_legs(start, bases, legs, c, line, "cycle", inverse_time, new_rapid, new_feed, out,
              _events_at(after_bottom, call.dwell_s, spindle, line, out),
              _events_at(after_last, call.dwell_s, spindle, line, out))
    return end


#: Hole legs by shape (``_hole_leg``), at most this many before the dict starts again
HOLE_LEGS_LIMIT = 4096
_HOLE_LEGS: dict = {}


def _hole_leg(code: int, old_cc: float, r: float, cc: float, clear_cc: float, q_mm: float,
              feed_mm_min: float) -> AxisMoves:
    """The moves of one hole along the drilling axis, from the clearance height ``old_cc``
    (down to R first if not there, then :func:`_hole_moves`): one object per shape, so that the
    holes of a pattern share it (a writer keeps a template per object)."""
    key = (code, old_cc, r, cc, clear_cc, q_mm, feed_mm_min)
    if 0.0 in key:                             # (-0.0 == 0.0: the zeros' signs join the key)
        key += tuple(map(copysign, repeat(1.0), key))
    leg = _HOLE_LEGS.get(key)
    if leg is None:
        levels, feeds = _hole_moves(code, r, cc, clear_cc, q_mm, feed_mm_min)
        if old_cc != r:
            levels = (r,) + levels
            feeds = (None,) + feeds
        leg = AxisMoves(old_cc, levels, feeds)
        if len(_HOLE_LEGS) >= HOLE_LEGS_LIMIT:
            _HOLE_LEGS.clear()
        _HOLE_LEGS[key] = leg
    return leg


#: The events of a hole of each cycle (after its feed to the bottom, after its last move):
#: "dwell" (P seconds), "reverse" (the spindle counter-clockwise), "stop" (spindle off),
#: "restore" (the spindle as it was).
_HOLE_EVENTS = {810: ((), ()), 730: ((), ()), 830: ((), ()), 850: ((), ()),
                820: (("dwell",), ()), 840: (("reverse", "dwell"), ("restore",)),
                860: (("dwell", "stop"), ("restore",)), 890: (("dwell",), ())}


def _events_at(names: tuple, dwell_s: float, spindle: "tuple[str, float]", line: int, out: list):
    """``after(at)`` appending the hole events ``names`` at ``at`` to ``out`` (None: none)."""
    if not names:
        return None
    return lambda at: _events(names, dwell_s, spindle, at, line, out)


def _events(names: tuple, dwell_s: float, spindle: "tuple[str, float]", at: tuple, line: int,
            out: list) -> None:
    for name in names:
        if name == "dwell":
            out.append(Dwell(dwell_s, at, line))
        elif name == "reverse":
            out.append(Spindle("ccw", spindle[1], line))
        elif name == "stop":
            out.append(Spindle("off", spindle[1], line))
        else:
            out.append(Spindle(spindle[0], spindle[1], line))


def _hole_moves(code: int, r: float, cc: float, clear_cc: float, q_mm: float,
                feed_mm_min: float) -> tuple[tuple, tuple]:
    """The moves of one hole from R along the drilling axis: their levels (mm) and feeds
    (mm/min; None for a rapid), LinuxCNC's per cycle. The first move is the feed to the bottom
    ``cc``, or to the first peck."""
    if code == 830 or code == 730:         # peck drill: full retract to R / chip-break back-off
        levels = []
        depth = r - q_mm
        while depth > cc:
            if code == 830:
                levels += (depth, r, depth + PECK_CLEARANCE_MM)
            else:
                levels += (depth, depth + PECK_CLEARANCE_MM)
            depth -= q_mm
        levels += (cc, clear_cc)
        kinds = (feed_mm_min, None, None) if code == 830 else (feed_mm_min, None)
        feeds = kinds * ((len(levels) - 2) // len(kinds)) + (feed_mm_min, None)
        return tuple(levels), feeds
    if code == 850:                        # bore, feed out to R, rapid to the clearance height
        return (cc, r, clear_cc), (feed_mm_min, feed_mm_min, None)
    if code == 840 or code == 890:         # tap / bore with dwell: feed in, feed out
        return (cc, clear_cc), (feed_mm_min, feed_mm_min)
    return (cc, clear_cc), (feed_mm_min, None)     # drill (G81, G82), bore (G86): rapid out


def _polar_of(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.degrees(math.atan2(y, x))
