"""What the planner hands on: a planned rapid, and every segment of a program with its trajectories.

``RapidPlan`` is one OT/OE set for one rapid (``planner.plan_rapid``). ``PlannedSegment`` is one
canonical segment of a program after classification and (for eligible rapids) replanning
(``planner.replan`` yields these in program order). Both carry per-axis
:class:`planner.trajectory.AxisTrajectory` objects sampled at the machine's ``sample_time_s``,
all axes of a segment on the same time grid.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from gcode.motion import Segment
from planner.trajectory import AxisTrajectory


@dataclass(slots=True)
class AxisSolution:
    """One axis's optimal move from rest to rest over ``distance_rad`` (motor shaft radians, signed)
    in ``n_steps`` planning steps; produced by the per-motor-kind solvers (DC: QP/OSQP, PMSM:
    NLP/IPOPT). ``copper_loss_j`` = ∫ R i² dt (DC) or (3/2) R ∫ (i_d² + i_q²) dt (PMSM)."""
    role: str                      # "OT" or "OE"
    n_steps: int
    trajectory: AxisTrajectory
    copper_loss_j: float
    solver: str = ""               # e.g. "osqp", "ot-fast", "ipopt"
    solve_time_s: float = 0.0


@dataclass(slots=True)
class RapidPlan:
    """An OT/OE set for one rapid.

    ``roles`` maps every axis of the machine to ``"OT"``, ``"OE"`` or ``"still"``. ``duration_s`` is
    the common final time (= n_steps · Ts of the OT axis). ``conventional_duration_s`` is how long
    the original G00 takes on the same machine; a plan is only ever used when
    ``duration_s <= conventional_duration_s``. ``max_path_deviation_mm`` is the largest distance of
    the replanned tool path from the straight line between the end points.
    """
    start_mm: "dict[str, float]"
    end_mm: "dict[str, float]"
    duration_s: float
    roles: "dict[str, str]"
    trajectories: "dict[str, AxisTrajectory]"
    copper_loss_j: "dict[str, float]"
    conventional_duration_s: float = 0.0
    max_path_deviation_mm: float = 0.0
    solve_time_s: float = 0.0
    checks: "list[str]" = field(default_factory=list)   # the safety checks that passed


@dataclass(slots=True)
class PlannedSegment:
    """One canonical segment of the program, as the machine moves it today and, for a replanned
    rapid, as offcut proposes.

    ``rapid_class`` is ``None`` for non-rapids, else ``"single-axis"``, ``"traverse"``,
    ``"retract"``, ``"approach"`` (or ``"fast-feed"`` for a G1 treated as a rapid by the opt-in
    threshold). ``eligible`` / ``reason`` say whether it may be replanned and why (or why not, in
    words a user can read; ``reason_code`` is the stable :class:`planner.errors.Reason` of a rapid that
keeps its G00, ``reason_values`` the numbers it was judged by). ``plan`` is the accepted :class:`RapidPlan` or ``None`` (not eligible, or
    the solve/checks failed: then ``reason`` says so). ``conventional`` holds the per-axis reference
    trajectories of the original program for this segment (empty dict for segments without motion
    and zero duration); ``duration_s`` the original's duration (dwell and tool-change time included).
    ``tool`` is the tool in the spindle when the segment runs.
    """
    index: int
    segment: Segment
    conventional: "Mapping[str, AxisTrajectory]"
    duration_s: float
    tool: "int | None" = None
    rapid_class: "str | None" = None
    eligible: bool = False
    reason: str = ""
    plan: "RapidPlan | None" = None
    reason_code: str = ""                      # planner.errors.Reason of a rapid kept as G00
    reason_values: "tuple[float | None, float | None]" = (None, None)   # (value, limit) of the code

    @property
    def line(self) -> int:
        return self.segment.line

    @property
    def replanned(self) -> "Mapping[str, AxisTrajectory]":
        """The trajectories of the replanned program for this segment (the plan's, or the
        conventional ones when it was not replanned)."""
        return self.plan.trajectories if self.plan is not None else self.conventional
