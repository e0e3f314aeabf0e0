"""Canonical motion: what a program makes the machine do (the contract between ``gcode`` and the rest).

The interpreter turns blocks into a stream of these segments, in program order. Positions are in
machine coordinates (work offsets, G92, tool length offsets applied), linear axes in **mm**, rotary
axes (A, B, C) in **degrees**; inch programs are converted once by the interpreter, so nothing
downstream ever sees an inch. A pose is a 6-tuple ``(x, y, z, a, b, c)``; :data:`AXES` names the
positions. Every segment carries ``line``, the 1-based source line of the block that made it
(for a canned cycle or a subroutine body, the line whose execution produced it).

LinuxCNC's ``rs274 -g`` prints the same kind of list (STRAIGHT_TRAVERSE, STRAIGHT_FEED, ARC_FEED,
DWELL, ...), which is what the tests compare against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Union

AXES: tuple[str, ...] = ("x", "y", "z", "a", "b", "c")
LINEAR_AXES: tuple[str, ...] = ("x", "y", "z")
ROTARY_AXES: tuple[str, ...] = ("a", "b", "c")   # positions in degrees
Pose = tuple[float, float, float, float, float, float]
ORIGIN: Pose = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def pose_dict(pose: Pose) -> dict[str, float]:
    """``{"x": .., "y": .., ...}`` for a pose (mm / deg)."""
    return dict(zip(AXES, pose))


@dataclass(slots=True, frozen=True)
class Rapid:
    """G00 (also the traverse moves of canned cycles, G28/G30, G53 G0). ``origin`` says why:
    ``"g0"``, ``"g53"`` (G0 in machine coordinates), ``"cycle"`` (canned cycle), ``"g28"``/``"g30"``
    (via the intermediate point to a stored position)."""
    start: Pose
    end: Pose
    line: int
    origin: str = "g0"
    kind: str = field(default="rapid", init=False)


@dataclass(slots=True, frozen=True)
class Feed:
    """G01 at ``feed_mm_min`` (mm/min along the path; for inverse-time G93 programs the
    interpreter converts to an equivalent mm/min and sets ``inverse_time``)."""
    start: Pose
    end: Pose
    feed_mm_min: float
    line: int
    origin: str = "g1"
    inverse_time: bool = False
    kind: str = field(default="feed", init=False)


@dataclass(slots=True, frozen=True)
class Arc:
    """G02/G03: a circular or helical move in ``plane`` (``"xy"`` G17, ``"zx"`` G18, ``"yz"`` G19).

    ``center`` is a full pose whose two in-plane coordinates are the arc centre (the others equal
    ``start``'s). ``clockwise`` is seen looking down the plane's normal (LinuxCNC convention: G2 in
    G18 is clockwise looking from +Y). ``turns`` >= 1 is the number of full/partial turns (LinuxCNC
    ``P``; 1 = the usual less-than-one-turn arc or exactly one full circle when start == end).
    Travel along the plane normal (and rotary axes) between start and end is linear in the angle
    (a helix)."""
    start: Pose
    end: Pose
    center: Pose
    plane: str
    clockwise: bool
    turns: int
    feed_mm_min: float
    line: int
    inverse_time: bool = False
    kind: str = field(default="arc", init=False)

    @property
    def radius_mm(self) -> float:
        i, j = PLANE_AXES[self.plane]
        return math.hypot(self.start[i] - self.center[i], self.start[j] - self.center[j])

    @property
    def sweep_rad(self) -> float:
        """Signed angle swept, positive counter-clockwise in the plane (so negative for G2)."""
        i, j = PLANE_AXES[self.plane]
        a0 = math.atan2(self.start[j] - self.center[j], self.start[i] - self.center[i])
        a1 = math.atan2(self.end[j] - self.center[j], self.end[i] - self.center[i])
        if self.clockwise:
            d = (a0 - a1) % (2 * math.pi)
            if d <= 1e-12:
                d = 2 * math.pi
            return -(d + 2 * math.pi * (self.turns - 1))
        d = (a1 - a0) % (2 * math.pi)
        if d <= 1e-12:
            d = 2 * math.pi
        return d + 2 * math.pi * (self.turns - 1)


#: Indices into a pose of the two in-plane axes (first, second), so that counter-clockwise goes from
#: first to second, and the index of the normal axis.
PLANE_AXES: dict[str, tuple[int, int]] = {"xy": (0, 1), "zx": (2, 0), "yz": (1, 2)}
PLANE_NORMAL: dict[str, int] = {"xy": 2, "zx": 1, "yz": 0}


@dataclass(slots=True, frozen=True)
class Dwell:
    """G04: stand still for ``seconds`` (already converted from the dialect's P/X units)."""
    seconds: float
    position: Pose
    line: int
    kind: str = field(default="dwell", init=False)


@dataclass(slots=True, frozen=True)
class ToolChange:
    """M06 (tool ``tool``; ``None`` if no T was selected)."""
    tool: "int | None"
    position: Pose
    line: int
    kind: str = field(default="tool_change", init=False)


@dataclass(slots=True, frozen=True)
class Spindle:
    """Spindle state after M3/M4/M5 or an S word while turning: ``direction`` is ``"cw"``, ``"ccw"``
    or ``"off"``, ``speed_rpm`` the programmed S."""
    direction: str
    speed_rpm: float
    line: int
    kind: str = field(default="spindle", init=False)


@dataclass(slots=True, frozen=True)
class Coolant:
    """Coolant state after M7/M8/M9: mist and flood on/off."""
    mist: bool
    flood: bool
    line: int
    kind: str = field(default="coolant", init=False)


@dataclass(slots=True, frozen=True)
class FeedRate:
    """F changed (mm/min). Emitted when the value changes, before the motion that uses it."""
    feed_mm_min: float
    line: int
    kind: str = field(default="feed_rate", init=False)


#: The code of the event for a change of the offsets in effect (a G54-G59.3 system change, G92 and
#: its kin, G52, G43/G49, G10 L2/L20 on the active system): where rs274 calls SET_G5X_OFFSET,
#: SET_G92_OFFSET, SET_XY_ROTATION or USE_TOOL_LENGTH_OFFSET, which LinuxCNC's task runs only
#: once the motion before them has finished.
OFFSET_EVENT = "offset"


@dataclass(slots=True, frozen=True)
class Event:
    """Anything without motion that a later stage may want to see: optional/program stops (``M0``,
    ``M1``), machine-specific M codes (Haas ``M29 M31 M33``...), path-control mode changes
    (``G61``, ``G64 P.. Q..`` with P and Q in mm), messages, offset changes (code
    :data:`OFFSET_EVENT`). ``code`` is the normalised word (``"M31"``, ``"G64"``), ``detail`` free
    text (the message, the P/Q values)."""
    code: str
    detail: str
    line: int
    kind: str = field(default="event", init=False)


@dataclass(slots=True, frozen=True)
class ProgramEnd:
    """M2 / M30 / the end of the file (``code`` ``"M2"``, ``"M30"``, ``"EOF"``, ``"%"``)."""
    code: str
    position: Pose
    line: int
    kind: str = field(default="program_end", init=False)


@dataclass(slots=True, frozen=True, eq=False)
class AxisMoves:
    """The moves of one leg of a :class:`MoveRun` along its axis: from ``start`` (mm, the
    base's value) to each of ``levels`` (mm), a feed at ``feeds[i]`` mm/min or a rapid where
    that is None. Compared and hashed by identity: the interpreter gives the holes of one shape
    the same object, and a writer keeps a template per object."""
    start: float
    levels: tuple
    feeds: tuple


@dataclass(slots=True)
class MoveRun:
    """The rapids and feeds of one canned-cycle block as columns (its holes' moves), in place of
    their :class:`Rapid` / :class:`Feed` segments: only in the stream of ``interpret(...,
    move_runs=True)``, for a consumer that formats many moves at once (``offcut motion``).

    The moves come in legs: a rapid to ``bases[k]`` (from ``start`` for the first leg, else
    from the end of the leg before), then the moves ``legs[k]`` (:class:`AxisMoves`) along the
    axis ``axis`` (an index into a pose: the drilling axis); the other axes stay at the base's.
    ``end`` is the last move's end. Every move has the block's ``line``, ``origin`` and
    ``inverse_time``. :meth:`segments` gives the segments the stream has without runs."""
    start: Pose
    end: Pose
    axis: int
    bases: list
    legs: list
    line: int
    origin: str
    inverse_time: bool = False
    kind: str = field(default="move_run", init=False)

    def segments(self, rapid=Rapid, feed=Feed) -> list:
        """The moves as :class:`Rapid` / :class:`Feed` segments (:func:`walk_legs`)."""
        out: list = []
        walk_legs(self.start, self.bases, self.legs, self.axis, self.line, self.origin,
                  self.inverse_time, rapid, feed, out)
        return out


def walk_legs(start: Pose, bases: list, legs: list, axis: int, line: int, origin: str,
              inverse_time: bool, rapid, feed, out: list, after_bottom=None,
              after_last=None) -> None:
    """Append the moves of a :class:`MoveRun`'s legs to ``out``: the one walk of them, for
    :meth:`MoveRun.segments` and the interpreter's plain stream (``gcode.cycles.expand``).
    ``rapid(start, end, line, origin)`` and ``feed(start, end, feed_mm_min, line, origin,
    inverse_time)`` make the segments (the interpreter passes its fast builders,
    ``gcode.segment_build``); ``after_bottom(end)`` / ``after_last(end)``, when given, are called
    after a hole's first feed (to the bottom, where a cycle dwells) and after its last move (a
    leg with moves: a hole)."""
    append = out.append
    last = start
    for base, leg in zip(bases, legs):
        append(rapid(last, base, line, origin))
        last = base
        if not leg.levels:
            continue
        pose = list(base)
        bottom = after_bottom
        for level, rate in zip(leg.levels, leg.feeds):
            pose[axis] = level
            end = tuple(pose)
            if rate is None:
                append(rapid(last, end, line, origin))
            else:
                append(feed(last, end, rate, line, origin, inverse_time))
                if bottom is not None:
                    bottom(end)
                    bottom = None
            last = end
        if after_last is not None:
            after_last(last)


Segment = Union[Rapid, Feed, Arc, Dwell, ToolChange, Spindle, Coolant, FeedRate, Event, ProgramEnd]
MOVES = (Rapid, Feed, Arc)
Motion = Iterator[Segment]


def segment_dict(seg: Segment) -> dict:
    """A JSON-ready dict of a segment: ``kind``, ``line``, poses as ``{"x": .., ...}`` in mm/deg,
    feeds in mm/min (the ``offcut motion --json`` format)."""
    out: dict = {"kind": seg.kind, "line": seg.line}
    for name in seg.__slots__:
        if name in ("kind", "line"):
            continue
        value = getattr(seg, name)
        if isinstance(value, tuple) and len(value) == len(AXES):
            value = pose_dict(value)
        out[name] = value
    return out
