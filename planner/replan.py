"""``planner.replan``: a whole program, segment by segment — conventional profiles, classified rapids,
OT/OE plans for the eligible ones.

It streams: segments are read one at a time from any iterable (``gcode.interpret(path)``) and a
:class:`planner.plan.PlannedSegment` is yielded for each, in program order. The clearance height,
when neither the options nor the machine set it, comes from the program's own retract moves
(:mod:`planner.classify`): a list/tuple of segments gets a pre-pass for the program-wide value, an
iterator a running value (see :class:`planner.classify.ClearanceTracker`). Pass
``ReplanOptions(prepass=False)`` to stream a list too.

A rapid whose plan fails (:class:`planner.errors.PlanRejected` from the safety checks, or any
solver error) keeps its conventional G00; ``reason_code`` says which refusal, ``reason`` why in words.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from gcode.motion import AXES, Arc, Feed, Rapid, ToolChange
from planner.classify import HOME_ORIGINS, ClearanceTracker, classify_move, program_clearance_mm
from planner.conventional import segment_trajectories
from planner.errors import PlanRejected, Reason
from planner.machine import Machine
from planner.plan import PlannedSegment


@dataclass(frozen=True, slots=True)
class ReplanOptions:
    """How ``replan`` decides and what it computes.

    ``allow_retract`` / ``allow_approach``: also replan rapids where Z rises / falls while other axes
    move (off by default: their path matters near the part). ``fast_feed_mm_min``: treat G1 moves at
    or above this feed as rapids (``"fast-feed"``; ``None`` = off). ``clearance_mm``: the safe Z for
    traverses (``None`` = the machine's, else from the program). ``plan``: solve OT/OE for eligible
    rapids (``False`` = classify only, e.g. for a quick audit). ``prepass``: find the program-wide
    clearance first when the motion is a list.
    """
    allow_retract: bool = False
    allow_approach: bool = False
    fast_feed_mm_min: "float | None" = None
    clearance_mm: "float | None" = None
    plan: bool = True
    prepass: bool = True


def _pose_mm(machine: Machine, pose) -> "dict[str, float]":
    return {name: float(pose[AXES.index(name)]) for name in machine.axes}


def _plan(machine: Machine, seg) -> "tuple[object | None, PlanRejected | None]":
    """(plan, None) for one eligible move, or (None, why it was refused)."""
    from planner.rapid import plan_rapid   # the solvers load only when needed
    try:
        return plan_rapid(machine, _pose_mm(machine, seg.start), _pose_mm(machine, seg.end)), None
    except PlanRejected as exc:
        return None, exc
    except Exception as exc:        # a solver failure must never stop the program's audit
        return None, PlanRejected(f"solver failed ({type(exc).__name__}: {exc})", Reason.SOLVE_FAILED)


def refuse(out: PlannedSegment, why: PlanRejected) -> None:
    """Keep ``out``'s G00 for ``why``: no plan, the code, its numbers and the detail in the reason."""
    out.plan = None
    out.reason_code = str(why.code)
    out.reason_values = (why.value, why.limit)
    base = out.reason.removesuffix("; replanned")
    out.reason = f"{base}; kept the original: {why.reason}"


def replan(machine: Machine, motion: Iterable, *, options: "ReplanOptions | None" = None
           ) -> Iterator[PlannedSegment]:
    """Yield a :class:`PlannedSegment` for every segment of ``motion`` (program order)."""
    opts = options or ReplanOptions()
    fixed = opts.clearance_mm if opts.clearance_mm is not None else machine.clearance_mm
    tracker = None
    if fixed is None:
        tracker = ClearanceTracker(opts.fast_feed_mm_min)
        if opts.prepass and isinstance(motion, Sequence):
            fixed = program_clearance_mm(motion, opts.fast_feed_mm_min)
            tracker = None
    tool = None
    home_z = None          # Z left by a G53/G28/G30 rapid, while no other move has changed Z
    for index, seg in enumerate(motion):
        if tracker is not None:
            tracker.observe(seg)
        if isinstance(seg, ToolChange):
            tool = seg.tool
        duration, conventional = segment_trajectories(machine, seg)
        out = PlannedSegment(index=index, segment=seg, conventional=conventional, duration_s=duration,
                             tool=tool)
        is_fast_feed = (isinstance(seg, Feed) and opts.fast_feed_mm_min is not None
                        and seg.feed_mm_min >= opts.fast_feed_mm_min)
        if isinstance(seg, Rapid) or is_fast_feed:
            clearance = tracker.clearance_mm if tracker is not None else fixed
            c = classify_move(seg.start, seg.end, clearance, allow_retract=opts.allow_retract,
                              allow_approach=opts.allow_approach, home_z_mm=home_z)
            out.rapid_class = "fast-feed" if is_fast_feed else c.rapid_class
            out.reason = (f"fast feed F{seg.feed_mm_min:g} >= {opts.fast_feed_mm_min:g} mm/min as a "
                          f"rapid: {c.reason}") if is_fast_feed else c.reason
            out.eligible = c.eligible
            if not c.eligible:
                out.reason_code = str(c.code)
                out.reason_values = (c.value, c.limit)
            elif not opts.plan:
                out.reason_code = str(Reason.NOT_PLANNED)
            else:
                plan, why = _plan(machine, seg)
                if plan is not None:
                    out.plan = plan
                    out.reason = f"{out.reason}; replanned"
                else:
                    refuse(out, why)
        home_z = _home_z_after(seg, home_z)
        yield out


def _home_z_after(seg, home_z: "float | None") -> "float | None":
    """The machine-home Z after ``seg`` (see :func:`planner.classify.classify_move`): set by a
    G53/G28/G30 rapid, kept by rapids that leave Z alone, cleared by anything that cuts or moves Z."""
    if isinstance(seg, Rapid):
        if seg.origin in HOME_ORIGINS:
            return seg.end[2]
        return home_z if abs(seg.end[2] - seg.start[2]) <= 1e-9 else None
    if isinstance(seg, (Feed, Arc)):
        return None
    return home_z
