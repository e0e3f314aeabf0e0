"""Building the commonest segments fast.

``Rapid``/``Feed``/``Arc`` are frozen slotted dataclasses; their generated ``__init__`` sets every
field through ``object.__setattr__``, which costs about three times more than a plain attribute
store. The interpreter makes millions of them (a canned-cycle line makes several), so it builds
them here: each class has a *twin*, a plain class with exactly the same ``__slots__``; a twin
instance gets its fields by ordinary stores and then becomes a real instance of the frozen class by
``__class__`` assignment (CPython allows it only between classes of identical layout, and checks
that). The result is indistinguishable from a normally built segment: same type, fields, equality,
hash, repr, and frozen from then on. ``tests/test_interpreter.py`` checks that.

The twins are public so that hot loops can inline the stores (``seg = RapidTwin(); seg.start =
..; seg.__class__ = Rapid``).
"""

from __future__ import annotations

from gcode.motion import Arc, Feed, Rapid


def _twin(cls):
    twin = type(f"{cls.__name__}Twin", (), {"__slots__": cls.__slots__})
    probe = twin()
    probe.__class__ = cls          # raises TypeError at import if the layouts ever differ
    return twin


RapidTwin = _twin(Rapid)
FeedTwin = _twin(Feed)
ArcTwin = _twin(Arc)


def new_rapid(start: tuple, end: tuple, line: int, origin: str = "g0") -> Rapid:
    """The same as ``Rapid(start, end, line, origin)``."""
    seg = RapidTwin()
    seg.start = start
    seg.end = end
    seg.line = line
    seg.origin = origin
    seg.kind = "rapid"
    seg.__class__ = Rapid
    return seg


def new_feed(start: tuple, end: tuple, feed_mm_min: float, line: int, origin: str = "g1",
             inverse_time: bool = False) -> Feed:
    """The same as ``Feed(start, end, feed_mm_min, line, origin, inverse_time)``."""
    seg = FeedTwin()
    seg.start = start
    seg.end = end
    seg.feed_mm_min = feed_mm_min
    seg.line = line
    seg.origin = origin
    seg.inverse_time = inverse_time
    seg.kind = "feed"
    seg.__class__ = Feed
    return seg


def new_arc(start: tuple, end: tuple, center: tuple, plane: str, clockwise: bool, turns: int,
            feed_mm_min: float, line: int, inverse_time: bool = False) -> Arc:
    """The same as ``Arc(start, end, center, plane, clockwise, turns, feed_mm_min, line,
    inverse_time)``."""
    seg = ArcTwin()
    seg.start = start
    seg.end = end
    seg.center = center
    seg.plane = plane
    seg.clockwise = clockwise
    seg.turns = turns
    seg.feed_mm_min = feed_mm_min
    seg.line = line
    seg.inverse_time = inverse_time
    seg.kind = "arc"
    seg.__class__ = Arc
    return seg
