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

from gcode.motion import Dwell, MoveRun, Spindle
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
           initial_level: "float | None" = None, runs: bool = False) -> None:
    """Append the moves of one canned-cycle block to ``out`` and update ``pos`` (machine mm).

    ``initial_level`` is the drilling-axis height before the first cycle block of the current run
    of cycle blocks (LinuxCNC 2.9's ``cycle_il``): in G98 each hole starts and ends there, even
    after a G99 hole in between; in G99 the start height is where the tool is. ``runs``: the
    moves of a cycle that makes moves only (G73 G81 G83 G85) as one ``MoveRun``."""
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

    last = tuple(pos)
    if runs and call.code in _MOVES_ONLY:
        run = MoveRun(last, [], [], line, "cycle", inverse_time)
        ends = run.ends
        feeds = run.feeds

        def traverse(pa: float, pb: float, pc: float) -> None:
            pos[a] = pa
            pos[b] = pb
            pos[c] = pc
            ends.append(tuple(pos))
            feeds.append(None)

        def feed(pa: float, pb: float, pc: float) -> None:
            pos[a] = pa
            pos[b] = pb
            pos[c] = pc
            ends.append(tuple(pos))
            feeds.append(feed_mm_min)

        out.append(run)
    else:
        def traverse(pa: float, pb: float, pc: float) -> None:
            nonlocal last
            pos[a] = pa
            pos[b] = pb
            pos[c] = pc
            end = tuple(pos)
            seg = new_rapid(last, end, line, "cycle")
            out.append(seg)
            last = end

        def feed(pa: float, pb: float, pc: float) -> None:
            nonlocal last
            pos[a] = pa
            pos[b] = pb
            pos[c] = pc
            end = tuple(pos)
            seg = new_feed(last, end, feed_mm_min, line, "cycle", inverse_time)
            out.append(seg)
            last = end

    if old_cc < r:
        traverse(pos[a], pos[b], r)
        old_cc = r
    clear_cc = r if retract_to_r else old_cc
    code = call.code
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
        traverse(aa, bb, old_cc)
        if old_cc != r:
            traverse(aa, bb, r)
        if code == 810:  # drill
            feed(aa, bb, cc)
            traverse(aa, bb, clear_cc)
        elif code == 820:  # drill with dwell
            feed(aa, bb, cc)
            out.append(Dwell(call.dwell_s, tuple(pos), line))
            traverse(aa, bb, clear_cc)
        elif code == 830:  # peck drill: full retract to R between pecks
            depth = r - call.q_mm
            while depth > cc:
                feed(aa, bb, depth)
                traverse(aa, bb, r)
                traverse(aa, bb, depth + PECK_CLEARANCE_MM)
                depth -= call.q_mm
            feed(aa, bb, cc)
            traverse(aa, bb, clear_cc)
        elif code == 730:  # chip-break peck: back off a little between pecks
            depth = r - call.q_mm
            while depth > cc:
                feed(aa, bb, depth)
                traverse(aa, bb, depth + PECK_CLEARANCE_MM)
                depth -= call.q_mm
            feed(aa, bb, cc)
            traverse(aa, bb, clear_cc)
        elif code == 840:  # right-hand tap: feed in, reverse the spindle, dwell, feed out
            if spindle[0] != "cw":
                raise CycleError("G84 needs the spindle turning clockwise (M3)")
            feed(aa, bb, cc)
            out.append(Spindle("ccw", spindle[1], line))
            out.append(Dwell(call.dwell_s, tuple(pos), line))
            feed(aa, bb, clear_cc)
            out.append(Spindle(spindle[0], spindle[1], line))
        elif code == 850:  # bore, feed out to R, rapid to the clearance height
            feed(aa, bb, cc)
            feed(aa, bb, r)
            traverse(aa, bb, clear_cc)
        elif code == 860:  # bore, spindle stop, rapid out
            if spindle[0] == "off":
                raise CycleError("G86 needs the spindle turning")
            feed(aa, bb, cc)
            out.append(Dwell(call.dwell_s, tuple(pos), line))
            out.append(Spindle("off", spindle[1], line))
            traverse(aa, bb, clear_cc)
            out.append(Spindle(spindle[0], spindle[1], line))
        elif code == 890:  # bore, dwell, feed out
            feed(aa, bb, cc)
            out.append(Dwell(call.dwell_s, tuple(pos), line))
            feed(aa, bb, clear_cc)
        else:  # pragma: no cover - guarded by the caller
            raise CycleError(f"canned cycle G{code / 10:g} is not supported")
        old_cc = clear_cc
    pos[c] = clear_cc


def _polar_of(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.degrees(math.atan2(y, x))
