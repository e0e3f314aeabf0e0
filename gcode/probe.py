"""Straight probing G38.2-G38.5 as LinuxCNC's ``rs274`` runs it without a part.

Without a part model the probe never trips, so a probe move is a feed to its commanded end point
(rs274 prints ``STRAIGHT_PROBE`` to that point): its time is an **upper bound** of the real one,
which stops at contact. The motion marks it: a ``Feed`` whose ``origin`` is ``"g38.2"`` ..
``"g38.5"`` (:func:`is_probe`).

After the move rs274 puts the tool 0.254 mm (0.01 inch) back from the end point towards the start,
along the X/Y/Z direction of the move, and the next move starts there; offcut makes that a short
feed (origin ``"probe_retract"``, at the probe feed) so that the motion stays continuous.

The probe parameters read as rs274's do: #5061-#5069 are the end point in the program's frame
and units at the time of the probe (X Y Z A B C U V W), #5070 (probe tripped) is 0.

Refused, as by rs274: no axis word ("all axes missing with motion code"), zero feed (the units
per minute feed: an inverse-time F does not count), feed per revolution (G95), cutter radius
compensation on, a move of length zero.
"""

from __future__ import annotations

import math

from gcode.motion import Feed

#: G38.x codes (tenths) -> the ``origin`` of their feed.
PROBE_CODES = {382: "g38.2", 383: "g38.3", 384: "g38.4", 385: "g38.5"}
PROBE_ORIGINS = frozenset(PROBE_CODES.values())
#: rs274's back-off after a probe, mm (0.01 inch).
BACKOFF_MM = 0.254
#: The retract feed's origin.
RETRACT_ORIGIN = "probe_retract"


class ProbeError(ValueError):
    """A probe move rs274 refuses (the message says why)."""


def is_probe(seg) -> bool:
    """True for the feed of a G38.x probe move (time an upper bound: the probe never trips)."""
    return seg.kind == "feed" and seg.origin in PROBE_ORIGINS


def check(code: int, start, end, *, has_axes: bool, feed_mm_min: float, feed_mode: int,
          cutter_comp: int) -> None:
    """Raise :class:`ProbeError` for a probe rs274 refuses (``feed_mode`` 930/940/950 for
    G93/G94/G95, ``cutter_comp`` 400 for G40)."""
    name = "G" + PROBE_CODES[code][1:]
    if not has_axes:
        raise ProbeError(f"{name} needs an axis word (the point to probe towards)")
    if cutter_comp != 400:
        raise ProbeError(f"cannot probe ({name}) with cutter radius compensation on (G40 first)")
    if feed_mode == 950:
        raise ProbeError(f"cannot probe ({name}) in feed per revolution mode (G95)")
    if feed_mm_min <= 0.0:
        raise ProbeError(f"cannot probe ({name}) with zero feed rate (program F in G94 first)")
    if tuple(start) == tuple(end):
        raise ProbeError(f"{name}: the start point is the probe point (a move of length zero)")


def moves(code: int, start: tuple, end: tuple, feed_mm_min: float, line: int) -> list[Feed]:
    """The probe feed to ``end`` and the back-off feed (none for a move without X/Y/Z travel);
    the position after the probe is the last segment's end."""
    probe = Feed(start, end, feed_mm_min, line, PROBE_CODES[code])
    d = [start[i] - end[i] for i in range(3)]
    length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if length == 0.0:
        return [probe]
    back = list(end)
    for i in range(3):
        back[i] = end[i] + BACKOFF_MM * d[i] / length
    return [probe, Feed(end, tuple(back), feed_mm_min, line, RETRACT_ORIGIN)]


def parameters(end_program: tuple) -> dict[int, float]:
    """#5061-#5070 after a probe to ``end_program`` (X Y Z A B C in program units and frame;
    U V W, which offcut does not carry, read 0)."""
    params = {5061 + i: float(v) for i, v in enumerate(end_program[:6])}
    params.update({5067: 0.0, 5068: 0.0, 5069: 0.0, 5070: 0.0})
    return params
