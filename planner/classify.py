"""Rapid classification: which moves may be replanned, and why (or why not), in words a user reads.

Classes (``PlannedSegment.rapid_class``):

- ``single-axis``: one axis moves (or none): it already is time-optimal, nothing to replan;
- ``traverse``: several axes move, Z constant (the "move to the next hole" case);
- ``retract``: Z rises while other axes move;
- ``approach``: Z falls while other axes move;
- ``fast-feed``: a G1 at or above ``ReplanOptions.fast_feed_mm_min`` treated as a rapid (some posts
  write rapids that way); it then follows the eligibility rule of its shape (traverse/retract/approach).

Default eligibility: only moves that cannot touch the part — traverses at or above the clearance
height. Retracts and approaches with other axes moving are eligible only with ``allow_retract`` /
``allow_approach`` (``--allow-retract`` / ``--allow-approach``). A move that is not eligible carries its
:class:`planner.errors.Reason` code beside the readable reason.

The clearance height is ``options.clearance_mm``, else ``machine.clearance_mm``, else found from the
program's own retract moves (:class:`ClearanceTracker`): the lowest Z that a Z-raising rapid climbs to
while staying at or above every Z at which the program has fed with X/Y moving (cut) — so a
little lift inside a pocket is not mistaken for a safe height.

On a lathe (a machine with X and Z and no Y: :func:`is_lathe`) the tool axis is X, the radius: the
part lies below a radius (the turned diameters) and behind a face (the Z of the facing cuts), and the
tool is clear of it at or above the radial clearance X_c or at or beyond the face clearance Z_c
(:class:`LatheClearance`, each found from the program much as the mill's Z is; ``clearance_mm``
gives Z_c). A replanned rapid stays in the box of its end points (plan_rapid checks that every axis moves
monotonically), and the region the part may occupy, X < X_c and Z < Z_c, is a corner: the box misses
it exactly when its lowest corner (min X, min Z) is clear (:func:`classify_lathe_move`). A lathe rapid
that is not clear is a retract when X rises, an approach when X falls, opted in as on a mill.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

from gcode.motion import AXES, PLANE_AXES, Arc, Feed, Rapid
from planner.errors import Reason

_EPS_MM = 1e-6
_X = AXES.index("x")
_Y = AXES.index("y")
_Z = AXES.index("z")


@dataclass(frozen=True, slots=True)
class Classification:
    rapid_class: str          # single-axis / traverse / retract / approach (shape of the move)
    eligible: bool
    reason: str
    code: "Reason | None" = None   # why it is not eligible (None when it is)
    value: "float | None" = None   # the numbers it was judged by (planner.errors.describe_group)
    limit: "float | None" = None


class ClearanceTracker:
    """The program's clearance height from its own moves, updated segment by segment.

    ``observe(segment)`` every segment in order; ``clearance_mm`` is ``None`` until the program has
    made a Z-raising rapid above everything it has cut. Fed the whole program first (a pre-pass,
    :func:`program_clearance_mm`) it gives the program-wide value. While streaming it is a running
    value: it falls as lower retract heights appear, and a cut above a known height removes that
    height from then on; a traverse is judged by what the program has shown up to it.

    ``axis`` is the height (Z on a mill; X or Z on a lathe) and ``across`` the axes whose motion
    makes a feed a cut at that height (X/Y on a mill: a plunge cuts below where it starts; ``None``:
    every feed, where a feed may start in the air, e.g. a turning pass beyond the face)."""

    def __init__(self, fast_feed_mm_min: "float | None" = None, *, axis: int = _Z,
                 across: "tuple[int, ...] | None" = (_X, _Y)) -> None:
        self.max_cut_z_mm = -float("inf")     # the highest cut along ``axis`` (Z on a mill)
        self._heights: set[float] = set()
        self.fast_feed_mm_min = fast_feed_mm_min     # G1 at/above it counts as a rapid, not a cut
        self.axis = axis
        self.across = across

    def observe(self, segment) -> None:
        fast = (self.fast_feed_mm_min is not None and isinstance(segment, Feed)
                and segment.feed_mm_min >= self.fast_feed_mm_min)
        h = self.axis
        if isinstance(segment, Rapid) or fast:
            if segment.end[h] > segment.start[h] + _EPS_MM:
                self._heights.add(round(segment.end[h], 6))
        elif isinstance(segment, (Feed, Arc)):
            start, end = segment.start, segment.end
            cuts = (self.across is None or isinstance(segment, Arc)
                    or any(abs(end[k] - start[k]) > _EPS_MM for k in self.across))
            if cuts:
                self.max_cut_z_mm = max(self.max_cut_z_mm, highest_mm(segment, h))

    @property
    def clearance_mm(self) -> "float | None":
        ok = [h for h in self._heights if h >= self.max_cut_z_mm - _EPS_MM]
        return min(ok) if ok else None


def highest_mm(segment, axis: int) -> float:
    """The highest coordinate ``axis`` reaches along a feed or arc: an arc in a plane holding
    ``axis`` bulges past its end points where its sweep crosses the +axis direction."""
    top = max(segment.start[axis], segment.end[axis])
    if not isinstance(segment, Arc) or axis not in PLANE_AXES[segment.plane]:
        return top
    i, j = PLANE_AXES[segment.plane]
    c = segment.center
    a0 = math.atan2(segment.start[j] - c[j], segment.start[i] - c[i])
    peak = 0.0 if axis == i else math.pi / 2          # the +axis direction, counter-clockwise from i
    sweep = segment.sweep_rad
    past = (peak - a0) % (2 * math.pi) if sweep > 0 else (a0 - peak) % (2 * math.pi)
    if abs(sweep) >= 2 * math.pi or past <= abs(sweep):
        return max(top, c[axis] + segment.radius_mm)
    return top


class LatheClearance:
    """A lathe program's two clearances, X_c (radial) and Z_c (face), from its own moves: the
    lowest X that an X-raising rapid climbs to at or above every X any feed reaches, and the same
    for Z. Every feed counts, its start too: a turning pass that starts beyond the face, or a facing
    cut that starts outside the bar, raises the clearance — conservative, where counting only
    turning (or facing) cuts would take the 45° pull-offs of a roughing cycle, each a rapid that
    raises X and Z a little, for clearance heights. ``observe`` every segment in order, as
    :class:`ClearanceTracker`."""

    def __init__(self, fast_feed_mm_min: "float | None" = None, *, face_mm: "float | None" = None) -> None:
        self.radial = ClearanceTracker(fast_feed_mm_min, axis=_X, across=None)
        self.face = ClearanceTracker(fast_feed_mm_min, axis=_Z, across=None)
        self.face_mm = face_mm         # a given Z_c (--clearance, the machine file) wins

    def observe(self, segment) -> None:
        self.radial.observe(segment)
        self.face.observe(segment)

    @property
    def clearance_mm(self) -> "tuple[float | None, float | None]":
        """(X_c, Z_c), each ``None`` while the program has not shown it."""
        face = self.face_mm if self.face_mm is not None else self.face.clearance_mm
        return self.radial.clearance_mm, face


def is_lathe(machine) -> bool:
    """A turning machine: X and Z drives and no Y (its rapids are judged by
    :func:`classify_lathe_move`)."""
    return "x" in machine.axes and "z" in machine.axes and "y" not in machine.axes


def program_clearance_mm(segments, fast_feed_mm_min: "float | None" = None) -> "float | None":
    """The clearance height of a whole program (one pass over its segments)."""
    tracker = ClearanceTracker(fast_feed_mm_min)
    for seg in segments:
        tracker.observe(seg)
    return tracker.clearance_mm


def _moving(start, end) -> "list[str]":
    return [AXES[k] for k in range(len(AXES)) if abs(end[k] - start[k]) > _EPS_MM]


#: Rapids that go to a machine position (G53 in machine coordinates, G28/G30 reference points):
#: the Z they leave the tool at is the machine's home height, above any part.
HOME_ORIGINS = ("g53", "g28", "g30")


def classify_move(start, end, clearance_mm: "float | None", *, allow_retract: bool = False,
                  allow_approach: bool = False, home_z_mm: "float | None" = None) -> Classification:
    """Classify a rapid-like move between two poses (mm/deg 6-tuples). ``home_z_mm``: the Z a
    G53/G28/G30 rapid left the tool at, while nothing has moved Z since (a traverse there is safe
    whatever the offsets make of it in program coordinates)."""
    moving = _moving(start, end)
    if not moving:
        return Classification("single-axis", False, "zero-length: nothing to replan", Reason.ZERO_LENGTH)
    if len(moving) == 1:
        return Classification("single-axis", False,
                              f"single-axis ({moving[0].upper()}): nothing to replan, already time-optimal",
                              Reason.SINGLE_AXIS)
    others = " ".join(a.upper() for a in moving if a != "z")
    z0, z1 = start[_Z], end[_Z]
    if "z" not in moving:
        if home_z_mm is not None and abs(z0 - home_z_mm) <= _EPS_MM:
            return Classification("traverse", True, f"traverse at the machine-home Z={z0:.3f} that "
                                                    f"a G53/G28/G30 move went to")
        if clearance_mm is None:
            return Classification("traverse", False,
                                  f"traverse at Z={z0:.3f}: no clearance height known (no rapid retract "
                                  f"above the cutting moves so far); set --clearance to allow it",
                                  Reason.NO_CLEARANCE, z0)
        if z0 >= clearance_mm - _EPS_MM:
            return Classification("traverse", True,
                                  f"traverse at Z={z0:.3f} >= clearance {clearance_mm:.3f} mm")
        return Classification("traverse", False,
                              f"traverse below clearance Z={z0:.3f} < {clearance_mm:.3f} mm",
                              Reason.BELOW_CLEARANCE, z0, clearance_mm)
    why = "the path matters near the part"
    if z1 > z0:
        return _opt_in("retract", allow_retract, f"retract Z {z0:.3f} -> {z1:.3f} with {others} moving",
                       why, Reason.RETRACT_NOT_ALLOWED, z0, z1)
    return _opt_in("approach", allow_approach, f"approach Z {z0:.3f} -> {z1:.3f} with {others} moving",
                   why, Reason.APPROACH_NOT_ALLOWED, z0, z1)


def _opt_in(kind: str, allowed: bool, detail: str, why_not: str, code: Reason, value: float,
            limit: float) -> Classification:
    """A retract or an approach (``kind``): eligible only when opted in with its flag."""
    flag = f"--allow-{kind}"
    if allowed:
        return Classification(kind, True, f"{detail} (allowed by {flag})")
    return Classification(kind, False, f"{detail}: {why_not} (opt in with {flag})", code, value, limit)


def classify_lathe_move(start, end, clearance_x_mm: "float | None", clearance_z_mm: "float | None", *,
                        allow_retract: bool = False, allow_approach: bool = False) -> Classification:
    """Classify a rapid on a lathe (X the radius, see the module's docstring): eligible when the box
    of its end points is clear of the part, at or above X_c or at or beyond Z_c; otherwise a retract
    (X rises) or an approach (X falls), eligible only when opted in."""
    moving = _moving(start, end)
    if len(moving) <= 1:
        return classify_move(start, end, None)
    x_lo, z_lo = min(start[_X], end[_X]), min(start[_Z], end[_Z])
    x0, x1 = start[_X], end[_X]
    if clearance_x_mm is not None and x_lo >= clearance_x_mm - _EPS_MM:
        return Classification("traverse", True, f"clear of the part: X >= {x_lo:.3f} >= radial "
                                                f"clearance {clearance_x_mm:.3f} mm")
    if clearance_z_mm is not None and z_lo >= clearance_z_mm - _EPS_MM:
        return Classification("traverse", True, f"clear of the part: Z >= {z_lo:.3f} >= face "
                                                f"clearance {clearance_z_mm:.3f} mm")
    known = ", ".join(f"{name} {v:.3f} mm" for name, v in (("radial", clearance_x_mm),
                                                           ("face", clearance_z_mm)) if v is not None)
    near = (f"near the part, it reaches X {x_lo:.3f}, Z {z_lo:.3f} "
            f"({'clearance ' + known if known else 'no clearance known'})")
    if x1 > x0:
        return _opt_in("retract", allow_retract, f"lathe retract X {x0:.3f} -> {x1:.3f}", near,
                       Reason.LATHE_RETRACT_NOT_ALLOWED, x0, x1)
    return _opt_in("approach", allow_approach, f"lathe approach X {x0:.3f} -> {x1:.3f}", near,
                   Reason.LATHE_APPROACH_NOT_ALLOWED, x0, x1)
