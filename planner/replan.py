"""``planner.replan``: a whole program, segment by segment — conventional profiles, classified rapids,
OT/OE plans for the eligible ones.

It streams: segments are read one at a time from any iterable (``gcode.interpret(path)``) and a
:class:`planner.plan.PlannedSegment` is yielded for each, in program order. The clearance height,
when neither the options nor the machine set it, comes from the program's own retract moves
(:mod:`planner.classify`): a list/tuple of segments gets a pre-pass for the program-wide value, an
iterator a running value (see :class:`planner.classify.ClearanceTracker`). Pass
``ReplanOptions(prepass=False)`` to stream a list too.

The original program's trajectories come from :func:`planner.controller.conventional_stream` (the
machine's ``[controller]``: exact stops, or LinuxCNC's lookahead blending). Only rapids that start
and end at rest there are replanned: an OT/OE set is a rest-to-rest move, and a G00 blended into a
neighbouring G00 keeps its blended profile (reason ``"blended with its neighbours"``). LinuxCNC stops
at every G0<->G1 transition, so that leaves the rapids between cuts replannable, and only chains of
consecutive G00s run blended.

A rapid whose plan fails (:class:`planner.errors.PlanRejected` from the safety checks, or any
solver error) keeps its conventional G00; ``reason_code`` says which refusal, ``reason`` why in words.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from gcode.motion import AXES, Arc, Feed, Rapid, ToolChange
from planner.classify import (HOME_ORIGINS, ClearanceTracker, LatheClearance, classify_lathe_move,
                              classify_move, is_lathe)
from planner.errors import PlanRejected, Reason
from planner.machine import Machine
from planner.plan import PlannedSegment


#: The rapid class of a G1 that ``ReplanOptions.fast_feed_mm_min`` treats as a rapid.
FAST_FEED = "fast-feed"
#: The rapid class of a feed that cuts air, planned as a rapid (``ReplanOptions.air_feeds``).
AIR_FEED = "air-feed"


@dataclass(frozen=True, slots=True)
class ReplanOptions:
    """How ``replan`` decides and what it computes.

    ``allow_retract`` / ``allow_approach``: also replan rapids where Z rises / falls while other axes
    move (off by default: their path matters near the part). ``fast_feed_mm_min``: treat G1 moves at
    or above this feed as rapids (``"fast-feed"``; ``None`` = off). ``clearance_mm``: the safe Z for
    traverses (``None`` = the machine's, else from the program). ``plan``: solve OT/OE for eligible
    rapids (``False`` = classify only, e.g. for a quick audit). ``prepass``: find the program-wide
    clearance first when the motion is a list. ``air_feeds``: motion indices of feed moves (G1/G2/G3)
    that a stock model found to cut air with their whole box of end points clear of the stock
    (``energy.stock``): they are planned like rapids (``"air-feed"``), whatever their height.
    """
    allow_retract: bool = False
    allow_approach: bool = False
    fast_feed_mm_min: "float | None" = None
    clearance_mm: "float | None" = None
    plan: bool = True
    prepass: bool = True
    air_feeds: frozenset = frozenset()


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


def _plan_into(machine: Machine, seg, out: PlannedSegment) -> None:
    """Plan an eligible move into ``out`` (the plan, or the refusal)."""
    plan, why = _plan(machine, seg)
    if plan is not None:
        out.plan = plan
        out.reason = f"{out.reason}; replanned"
    else:
        refuse(out, why)


def replan(machine: Machine, motion: Iterable, *, options: "ReplanOptions | None" = None
           ) -> Iterator[PlannedSegment]:
    """Yield a :class:`PlannedSegment` for every segment of ``motion`` (program order)."""
    # the controller's profiles are compiled kernels (numba): imported when a program is replanned,
    # so that importing the planner for a machine file does not load the compiler
    from planner.controller import conventional_stream
    opts = options or ReplanOptions()
    lathe = is_lathe(machine)
    tracker, fixed = _clearance(machine, motion, opts, lathe)
    tool = None
    home_z = None          # Z left by a G53/G28/G30 rapid, while no other move has changed Z
    observed = _observing(motion, tracker)
    # fast feeds classified by the running clearance: each as the program is read (the compiled
    # planner reads a run of feeds whole)
    batched = tracker is None or opts.fast_feed_mm_min is None
    for index, (seg, duration, conventional, at_rest_start, at_rest_end) in enumerate(
            conventional_stream(machine, observed, batched=batched)):
        if isinstance(seg, ToolChange):
            tool = seg.tool
        out = PlannedSegment(index=index, segment=seg, conventional=conventional, duration_s=duration,
                             tool=tool)
        is_fast_feed = (isinstance(seg, Feed) and opts.fast_feed_mm_min is not None
                        and seg.feed_mm_min >= opts.fast_feed_mm_min)
        is_air_feed = isinstance(seg, (Feed, Arc)) and index in opts.air_feeds
        if is_air_feed:
            out.rapid_class = AIR_FEED
            out.reason = "feed that cuts air, its box clear of the stock (--replan-air-cuts)"
            out.eligible = True
            if opts.plan:
                _plan_into(machine, seg, out)
            else:
                out.reason_code = str(Reason.NOT_PLANNED)
        elif isinstance(seg, Rapid) or is_fast_feed:
            clearance = tracker.clearance_mm if tracker is not None else fixed
            if lathe:
                c = classify_lathe_move(seg.start, seg.end, *clearance, allow_retract=opts.allow_retract,
                                        allow_approach=opts.allow_approach)
            else:
                c = classify_move(seg.start, seg.end, clearance, allow_retract=opts.allow_retract,
                                  allow_approach=opts.allow_approach, home_z_mm=home_z)
            out.rapid_class = FAST_FEED if is_fast_feed else c.rapid_class
            out.reason = (f"fast feed F{seg.feed_mm_min:g} >= {opts.fast_feed_mm_min:g} mm/min as a "
                          f"rapid: {c.reason}") if is_fast_feed else c.reason
            out.eligible = c.eligible
            if not c.eligible:
                out.reason_code = str(c.code)
                out.reason_values = (c.value, c.limit)
            elif not (at_rest_start and at_rest_end):
                out.eligible = False
                out.reason = (f"{out.reason}; blended with its neighbours (the controller does not "
                              f"stop at its ends), kept as the controller runs it")
                out.reason_code = str(Reason.BLENDED)
            elif not opts.plan:
                out.reason_code = str(Reason.NOT_PLANNED)
            else:
                _plan_into(machine, seg, out)
        home_z = _home_z_after(seg, home_z)
        yield out


def _clearance(machine: Machine, motion, opts: ReplanOptions, lathe: bool):
    """(running tracker or ``None``, fixed clearance or ``None``): the mill's safe Z, or the lathe's
    (X_c, Z_c) (:class:`planner.classify.LatheClearance`; a given clearance is the face's Z). A
    program given whole is read once first (the program-wide value); a stream gets a running one."""
    given = opts.clearance_mm if opts.clearance_mm is not None else machine.clearance_mm
    if given is not None and not lathe:
        return None, given
    tracker = (LatheClearance(opts.fast_feed_mm_min, face_mm=given) if lathe
               else ClearanceTracker(opts.fast_feed_mm_min))
    if opts.prepass and isinstance(motion, Sequence):
        for seg in motion:
            tracker.observe(seg)
        return None, tracker.clearance_mm
    return tracker, None


def _observing(motion: Iterable, tracker: "ClearanceTracker | None") -> Iterator:
    """``motion`` with every segment shown to the running clearance tracker as it is read (the
    controller looks ahead, so the tracker sees a few segments before they are classified)."""
    for seg in motion:
        if tracker is not None:
            tracker.observe(seg)
        yield seg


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
