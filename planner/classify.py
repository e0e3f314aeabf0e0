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
"""

from __future__ import annotations

from dataclasses import dataclass

from gcode.motion import AXES, Arc, Feed, Rapid
from planner.errors import Reason

_EPS_MM = 1e-6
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
    """

    def __init__(self, fast_feed_mm_min: "float | None" = None) -> None:
        self.max_cut_z_mm = -float("inf")
        self._heights: set[float] = set()
        self.fast_feed_mm_min = fast_feed_mm_min     # G1 at/above it counts as a rapid, not a cut

    def observe(self, segment) -> None:
        fast = (self.fast_feed_mm_min is not None and isinstance(segment, Feed)
                and segment.feed_mm_min >= self.fast_feed_mm_min)
        if isinstance(segment, Rapid) or fast:
            if segment.end[_Z] > segment.start[_Z] + _EPS_MM:
                self._heights.add(round(segment.end[_Z], 6))
        elif isinstance(segment, (Feed, Arc)):
            start, end = segment.start, segment.end
            xy_moves = isinstance(segment, Arc) or any(abs(end[k] - start[k]) > _EPS_MM for k in (0, 1))
            if xy_moves:
                self.max_cut_z_mm = max(self.max_cut_z_mm, start[_Z], end[_Z])

    @property
    def clearance_mm(self) -> "float | None":
        ok = [h for h in self._heights if h >= self.max_cut_z_mm - _EPS_MM]
        return min(ok) if ok else None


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
    if z1 > z0:
        if allow_retract:
            return Classification("retract", True, f"retract Z {z0:.3f} -> {z1:.3f} with {others} "
                                                   f"moving (allowed by --allow-retract)")
        return Classification("retract", False, f"retract Z {z0:.3f} -> {z1:.3f} with {others} moving: "
                                                f"the path matters near the part (opt in with --allow-retract)",
                              Reason.RETRACT_NOT_ALLOWED, z0, z1)
    if allow_approach:
        return Classification("approach", True, f"approach Z {z0:.3f} -> {z1:.3f} with {others} "
                                                f"moving (allowed by --allow-approach)")
    return Classification("approach", False, f"approach Z {z0:.3f} -> {z1:.3f} with {others} moving: "
                                             f"the path matters near the part (opt in with --allow-approach)",
                          Reason.APPROACH_NOT_ALLOWED, z0, z1)
