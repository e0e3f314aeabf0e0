"""Building the two commonest segments fast.

``Rapid``/``Feed`` are frozen slotted dataclasses; their generated ``__init__`` sets every field
through ``object.__setattr__``, which costs about three times more than setting the slots
directly. The interpreter's hot path makes one or more per CAM line, so it uses these builders.
``tests/test_interpreter.py`` checks that they give segments equal to the normally built ones.
"""

from __future__ import annotations

from gcode.motion import Feed, Rapid


def _slot_setters(cls, names):
    return tuple(getattr(cls, n).__set__ for n in names)


#: the slot setters of Rapid (start, end, line, origin, kind) and Feed (start, end, feed_mm_min,
#: line, origin, inverse_time, kind), for loops that build segments inline
RAPID_SETTERS = _RAPID_SET = _slot_setters(Rapid, ("start", "end", "line", "origin", "kind"))
FEED_SETTERS = _FEED_SET = _slot_setters(Feed, ("start", "end", "feed_mm_min", "line", "origin",
                                                "inverse_time", "kind"))
_new = object.__new__


def new_rapid(start: tuple, end: tuple, line: int, origin: str = "g0") -> Rapid:
    """The same as ``Rapid(start, end, line, origin)``."""
    seg = _new(Rapid)
    s_start, s_end, s_line, s_origin, s_kind = _RAPID_SET
    s_start(seg, start)
    s_end(seg, end)
    s_line(seg, line)
    s_origin(seg, origin)
    s_kind(seg, "rapid")
    return seg


def new_feed(start: tuple, end: tuple, feed_mm_min: float, line: int, origin: str = "g1",
             inverse_time: bool = False) -> Feed:
    """The same as ``Feed(start, end, feed_mm_min, line, origin, inverse_time)``."""
    seg = _new(Feed)
    s_start, s_end, s_feed, s_line, s_origin, s_inv, s_kind = _FEED_SET
    s_start(seg, start)
    s_end(seg, end)
    s_feed(seg, feed_mm_min)
    s_line(seg, line)
    s_origin(seg, origin)
    s_inv(seg, inverse_time)
    s_kind(seg, "feed")
    return seg
