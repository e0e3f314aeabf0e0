"""How the controller runs the original program: a stream of per-segment reference trajectories.

:func:`conventional_stream` turns the canonical motion into ``(segment, duration_s, {axis:
AxisTrajectory}, starts_at_rest, ends_at_rest)`` in program order, one item per segment, the shapes
of :func:`planner.conventional.segment_trajectories` (all axes of a segment on one grid of
``machine.sample_time_s``; a segment's first sample is the previous one's last). What happens
between blocks is the machine's ``[controller]``:

* ``kind = "exact-stop"``: every block ends at rest (:mod:`planner.conventional`).
* ``kind = "linuxcnc"``: LinuxCNC 2.9's trajectory planner as its sources (``src/emc/tp/tp.c``,
  ``blendmath.c``) and the measurements of ``../shared/tools/linuxcnc-tp`` describe it:

  - every junction between two moves of one kind (``tpSetupTangent``): the kink of turning from
    one tangent to the other within one 1 ms servo cycle at the slower move's speed, as a share of
    the axes' accelerations (doubled next to an arc, :func:`_kink_scale`); below
    ``ARC_BLEND_TANGENT_KINK_RATIO`` (0.1) the junction is tangent and passed at speed, in G61 as
    in G64, both moves giving up that share of their acceleration (a spline's biarcs, a line into
    a tangent arc, collinear lines). G61.1 (exact stop) stops at every junction; G61 (exact path)
    stops at every other one, both moves at 0.9 of their acceleration.
  - G64 (the start-up mode; ``P`` path tolerance, ``[controller] blend_tolerance_mm`` when the
    program sets none; ``P0`` or no P: the tolerance is a quarter of the shorter move): two moves
    meeting at a corner in one plane (line-line, line-arc, arc-line, arc-arc) are joined by a
    circular blend arc tangent to both (``blendComputeParameters``, and for arcs
    :mod:`planner.blend_arc`): it may use up to half of a line and a third of an arc's sweep, stays
    within the tolerance of the corner, and is as large as the speed it allows needs (``v =
    √(a_n·R)``, the normal acceleration ``a_n = √(1 − 0.5²)·a`` and half of ``a`` left
    tangential); it aims at the faster of the two moves' speeds (a plunge's blend runs into the cut
    at the cut's feed); a line left shorter than 4 cycles at the arc's speed runs as part of it
    (``blendCheckConsume``). Where no arc fits (a helix, too short a move, a rotary axis)
    ``tpChooseBestBlend`` takes the better of a parabolic blend and a slow pass at the speed that
    keeps the kink within the ratio (an arc whose turn reverses, in its plane, into the next
    move). A parabolic blend runs as ``tpDoParabolicBlending`` runs it: both moves at half
    acceleration, the first to rest at its end, the second from rest once the first slows below
    its blend speed (``tpComputeBlendVelocity``), from the start of the servo cycle in which
    LinuxCNC finds that (``tcIsBlending``); the two overlap and the machine is where both moves'
    progress takes it (:func:`_evaluate`), so the path cuts the corner. Where that overlap would
    take an axis past its speed limit (a nearly tangent corner: LinuxCNC runs over it there) the
    second move starts later (:func:`_overlap_speed_cap`).
  - every piece takes at least one servo cycle (``tcClampVelocityByLength``; 1.02 cycles after a
    tangent junction): chains of micrometre moves run at length per cycle.
  - exact stops (speed 0): G61.1 and G61's corners, canned cycles (rs274 runs a cycle block's
    moves in exact path, after its rise to R), every G0<->G1/G2/G3 transition, reversals (within
    2° of 180°), and where the motion queue ends (dwell, tool change, M-codes, spindle, coolant,
    offset changes, program end); a G64 move that ends so has nothing to blend into and keeps
    half acceleration for its whole profile, and the queue's last move is never finalized (an
    arc keeps half of its acceleration tangential; the move before it ends no faster than it
    could stop from in half of it).
  - G64 Q (naive CAM detector; Q is P when the block has no Q): consecutive G1 lines whose
    intermediate points stay within Q of the line from the first start to the last end run as one
    line.
  - speed along each move ``≤ min(F or rapid, [controller] max_linear_velocity_mm_s, the axes'
    limits projected onto the direction)``, acceleration ``≤ min(axis_i / |u_i|)`` (LinuxCNC 2.9
    does not apply ``[TRAJ]`` MAX_LINEAR_ACCELERATION; offcut does when the machine file sets it);
    arcs: LinuxCNC's split of ``a`` between the turn and the path (:func:`circle_split`). G0 is a coordinated straight line when
    ``g00_mode = "linear"`` and blends with neighbouring G0s like feeds; with ``"independent"`` it
    is the per-axis rest-to-rest trapezoid of :func:`planner.conventional.rapid_trajectories`.
  - lookahead: the speed at the end of a move is what lets the machine stop within the next
    ``lookahead_segments`` moves (LinuxCNC plans backwards over its queue); the profile of each
    move is a trapezoid from its entry to its exit speed (trapezoidal, no jerk limit, as LinuxCNC
    2.9; the continuous-time profile, not its 1 ms cycle).

* ``kind = "grbl"``: grbl 1.1's planner (``planner.c``): the path goes through every vertex, each
  junction at ``v = √(a_j·δ·sin(θ/2)/(1 − sin(θ/2)))`` (``a_j`` the axes' acceleration along the
  junction direction, ``δ`` = ``junction_deviation_mm``), 0 at reversals; G0 blends with G1; arcs
  are 0.1 mm chords at the plane's full acceleration; stops only where the queue ends.

  Memory is flat in the program's length: moves are planned in windows of
  ``2 · lookahead_segments`` and segments are emitted once their exit speed is final. It is flat
  in a segment's duration too: the path is evaluated at most ``planner.trajectory.PIECE_STEPS``
  samples at a time, and a longer segment comes out as
  :class:`planner.trajectory.WindowedTrajectory` objects evaluated from its planned pieces a
  window at a time when the simulator asks (:meth:`_Lookahead._windowed`, the same samples bit
  for bit).

  Runs of G1s in G64 without Q (and the feed words, comments between them) are planned by one
  compiled call per run (:func:`planner.controller_kernels.plan_lines`): the Python planner's
  arithmetic in its order, the same plan bit for bit (``tests/test_controller_batch.py`` holds the
  two against each other). A rule of the corner or of the speed passes changed here for lines
  must be changed there too.
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from gcode.motion import AXES, OFFSET_EVENT, Arc, Dwell, Event, Feed, FeedRate, Rapid, ToolChange
from planner import controller_kernels as ck
from planner.blend_arc import Circle, Line, corner_blend
from planner.conventional import (ArcGeometry, arc_geometry, axes_of, machine_axis_limits,
                                  no_feed_error, path_limits, segment_trajectories)
from planner.controller_kernels import ARC, BLEND, LINE, build_segments, sample_pieces
from planner.errors import MachineError
from planner.machine import Machine
from planner import trajectory
from planner.trajectory import (BlockTrajectories, TrajectoryBlock, WindowedTrajectory,
                                 WindowSource)

_EPS = 1e-9
_REST_MM_S = 1e-4              # slower than this at a segment's end counts as a stop
#: LinuxCNC's blend constants (blendmath.h, tp.h): tangential share of the acceleration on arcs
#: and blend arcs, the normal share, the tangent kink ratio (``ARC_BLEND_TANGENT_KINK_RATIO``: the
#: share of the acceleration a junction treated as tangent may take), the smallest blend angle.
TANGENTIAL_RATIO = 0.5
NORMAL_RATIO = math.sqrt(1.0 - TANGENTIAL_RATIO ** 2)
KINK_RATIO = 0.1
MIN_ARC_ANGLE_RAD = 1e-3
SERVO_PERIOD_S = 1e-3
#: the fewest servo cycles a piece after a tangent junction takes (tp.h TP_MIN_SEGMENT_CYCLES)
MIN_SEGMENT_CYCLES = 1.02
#: a line left shorter than this many cycles at its blend arc's speed is merged into the arc
#: (``ARC_BLEND_GAP_CYCLES``, default 4)
ARC_BLEND_GAP_CYCLES = 4
GREEDINESS = 0.5
TOLERANCE_RATIO = 0.25

def _cos(u: np.ndarray, w: np.ndarray) -> float:
    """``u·w`` of two unit vectors, clipped to [-1, 1] (numpy's scalar clip costs microseconds)."""
    return min(max(float(u @ w), -1.0), 1.0)


def _norm(v: np.ndarray) -> float:
    """``numpy.linalg.norm`` of a vector, without its generality."""
    return math.sqrt(float(v @ v))


# --- geometry of one primitive ---------------------------------------------------------------------

@dataclass(slots=True)
class _Prim:
    """One piece of the planned path: a line, a programmed arc or a blend arc; ``s`` from 0 to
    ``length``. ``owners``: ``[(segment number, s_end)]`` in order, the part of the piece each
    program segment owns. ``vmax``/``accel``: path speed cap and tangential acceleration."""
    kind: str                      # "line", "arc", "blend"
    length: float
    vmax: float
    accel: float
    owners: list
    p0: np.ndarray = None          # line: start (6); blend: centre (3 used)
    u: np.ndarray = None           # line: unit direction (6)
    arc: object = None             # programmed arc: planner.conventional.ArcGeometry
    e1: np.ndarray = None          # blend arc: unit from centre to start (6)
    e2: np.ndarray = None          # blend arc: unit tangent at start (6)
    radius: float = 0.0
    v_end: float = 0.0             # exit speed (fixed once planned)
    v_start: float = 0.0
    stop_after: bool = False       # a stop junction at the end
    kink: float = 0.0              # share of the acceleration given up for kinks at its ends
    a_max: float = 0.0             # the move's acceleration limit (LinuxCNC's ``maxaccel``)
    tangent_in: bool = False       # joined tangentially to the piece before it
    finalized: bool = False        # its length is final and its speed clamped to it
    lead_mm: float = 0.0           # a blend arc: the line remainder it took in (blendCheckConsume)
    halved: bool = False           # acceleration halved for a parabolic blend
    parabolic: bool = False        # blends parabolically into the next piece: ends at rest, the
    blend_vel: float = 0.0         # next starting from rest as it slows below ``blend_vel``
    overlap: float = 0.0           # planned: how long it runs together with the next piece (s)
    split: tuple = None            # a programmed arc's limits (:func:`_arc_limits`)
    planned: bool = False          # its profile is final
    junction_vmax: float = 0.0     # cap on the exit speed from the junction
    t0: float = 0.0                # planned: start time, phase durations, peak speed
    ta: float = 0.0
    tc: float = 0.0
    td: float = 0.0
    vpk: float = 0.0

    def arc_radius(self) -> float:
        return self.arc.radius_mm if self.kind == "arc" else self.radius

    def start_tangent(self) -> np.ndarray:
        if self.kind == "line":
            return self.u
        if self.kind == "blend":
            return self.e2
        return self.arc.tangent(0.0)

    def end_tangent(self) -> np.ndarray:
        if self.kind == "line":
            return self.u
        if self.kind == "blend":
            phi = self.length / self.radius
            return -math.sin(phi) * self.e1 + math.cos(phi) * self.e2
        return self.arc.tangent(self.length)

    def end_point(self) -> np.ndarray:
        return self.eval(np.array([self.length]))[0][:, 0]

    def eval(self, s: np.ndarray) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
        """Position (6, n), first and second derivatives with respect to s at path lengths ``s``."""
        if self.kind == "line":
            pos = self.p0[:, None] + self.u[:, None] * s
            d1 = np.broadcast_to(self.u[:, None], pos.shape)
            return pos, d1, np.zeros_like(pos)
        if self.kind == "blend":
            phi = s / self.radius
            c, sn = np.cos(phi), np.sin(phi)
            pos = self.p0[:, None] + self.radius * (self.e1[:, None] * c + self.e2[:, None] * sn)
            d1 = -self.e1[:, None] * sn + self.e2[:, None] * c
            d2 = -(self.e1[:, None] * c + self.e2[:, None] * sn) / self.radius
            return pos, d1, d2
        return self.arc.eval(s)


# --- limits ---------------------------------------------------------------------------------------

_TABLES: "dict[int, tuple]" = {}


def _axis_table(machine: Machine) -> "tuple":
    """``machine_axis_limits`` of every axis of :data:`AXES` (``None`` where the machine has no
    such axis), computed once per machine: every move looks them up."""
    hit = _TABLES.get(id(machine))
    if hit is not None and hit[0] is machine:
        return hit[1]
    if len(_TABLES) > 16:
        _TABLES.clear()
    table = tuple(machine_axis_limits(machine, machine.axes[name]) if name in machine.axes else None
                  for name in AXES)
    _TABLES[id(machine)] = (machine, table)
    return table


def _line_limits(machine: Machine, u: np.ndarray, feed_mm_s: float, what: str
                 ) -> "tuple[float, float]":
    v, a = path_limits(machine, feed_mm_s)
    table = _axis_table(machine)
    for k, uk in enumerate(u.tolist()):
        if abs(uk) <= 1e-12:
            continue
        lim = table[k]
        if lim is None:
            raise MachineError(f"{what} moves axis {AXES[k]}, which this machine does not have "
                               f"(axes: {', '.join(machine.axes)})", source=machine.source or machine.name)
        v = min(v, lim.speed_mm_s / abs(uk))
        a = min(a, lim.accel_mm_s2 / abs(uk))
    return v, a


def _plane_accel(machine: Machine, names) -> float:
    a = math.inf
    table = _axis_table(machine)
    for name in names:
        lim = table[AXES.index(name)]
        if lim is not None:
            a = min(a, lim.accel_mm_s2)
    return a


def circle_split(a_mm_s2: float, v_max_mm_s: float, radius_mm: float) -> "tuple[float, float]":
    """LinuxCNC's split of an arc's acceleration ``a`` (``pmCircleActualMaxVel``): the turn gets
    what the arc's maximum speed ``v_max`` needs, ``v²/r``, up to ``√(1 − 0.5²)·a``, and the rest
    goes along the path, ``√(a² − (v²/r)²)``; above that the speed is capped at ``√(a_n·r)`` and
    half of ``a`` goes along the path. Returns ``(speed cap, tangential acceleration)``. The split
    is decided by the arc's maximum speed, not by its feed."""
    a_n_max = NORMAL_RATIO * a_mm_s2
    a_n = v_max_mm_s * v_max_mm_s / max(radius_mm, 1e-300)
    if a_n > a_n_max:
        return math.sqrt(a_n_max * radius_mm), TANGENTIAL_RATIO * a_mm_s2
    return v_max_mm_s, math.sqrt(max(a_mm_s2 * a_mm_s2 - a_n * a_n, 0.0))


def _arc_prim(machine: Machine, seg: Arc, index: int, grbl: bool = False) -> "_Prim | None":
    """The arc's piece: LinuxCNC's limits (:func:`circle_split`), or grbl's (:func:`_grbl_arc`)."""
    geom = arc_geometry(seg)
    if geom is None:
        return None
    axes_of(machine, dict(zip(AXES, seg.start)), dict(zip(AXES, seg.end)),
             f"the arc at line {seg.line}")
    i, j, length = geom.i, geom.j, geom.length_mm
    v_max, a_path = path_limits(machine, math.inf)
    a_plane = min(a_path, _plane_accel(machine, (AXES[i], AXES[j])))
    for name in (AXES[i], AXES[j]):
        axis = machine.axes.get(name)
        if axis is not None:
            v_max = min(v_max, machine_axis_limits(machine, axis).speed_mm_s)
    if not math.isfinite(a_plane):
        a_plane = 1e9
    a_lin = math.inf                  # the off-plane axes' own caps (a helix's Z)
    for k in range(len(AXES)):
        if k in (i, j) or abs(geom.lin[k]) <= 1e-12:
            continue
        lim = machine_axis_limits(machine, machine.axes[AXES[k]])
        share = abs(geom.lin[k])
        v_max = min(v_max, lim.speed_mm_s / share)
        a_lin = min(a_lin, lim.accel_mm_s2 / share)
    feed = seg.feed_mm_min / 60.0
    split = None
    if grbl or geom.planar_mm <= _EPS:
        v, a_t = min(v_max, feed), a_plane if grbl else TANGENTIAL_RATIO * a_plane
    else:
        split = (a_plane, v_max, geom.radius_mm, feed, a_lin)
        v, a_t = _arc_limits(split, 1.0)
    return _Prim("arc", length, v, min(a_t, a_lin), [(index, length)], arc=geom, split=split,
                 a_max=min(a_plane, a_lin))


def _arc_limits(split: tuple, scale: float) -> "tuple[float, float]":
    """An arc's speed cap and tangential acceleration with ``scale`` of its acceleration
    (LinuxCNC halves it for an arc that ends in, or starts from, a parabolic blend)."""
    a_plane, v_max, radius, feed, a_lin = split
    v_cap, a_t = circle_split(scale * a_plane, v_max, radius)
    return min(v_cap, feed), min(a_t, scale * a_lin)


def _line_prim(machine: Machine, start, end, feed_mm_s: float, index: int, what: str
               ) -> "_Prim | None":
    p0 = np.asarray(start, dtype=float)
    delta = np.asarray(end, dtype=float) - p0
    length = _norm(delta)
    if length <= _EPS:
        return None
    u = delta / length
    v, a = _line_limits(machine, u, feed_mm_s, what)
    if not math.isfinite(a):
        a = 1e9
    return _Prim("line", length, v, a, [(index, length)], p0=p0, u=u, a_max=a)


def _clamp_by_length(p: _Prim, cycles: float) -> None:
    """``tcClampVelocityByLength``: LinuxCNC's planner visits every piece in at least one servo
    cycle, so a piece's speed is at most its length per ``cycles`` cycles (what slows chains of
    micrometre moves); an arc's split of its acceleration is redone on the lower speed."""
    cap = (p.length + p.lead_mm) / (cycles * SERVO_PERIOD_S)
    if cap >= p.vmax or p.length <= _EPS:          # (a piece trimmed away takes no time)
        return
    if p.split is None:
        p.vmax = cap
        return
    a_plane, v_max, radius, feed, a_lin = p.split
    p.split = (a_plane, min(v_max, cap), radius, feed, a_lin)
    p.vmax, a_t = _arc_limits(p.split, 0.5 if p.halved else 1.0)
    p.accel = a_t * (1.0 - p.kink)


# --- corners ----------------------------------------------------------------------------------------

def _kink_scale(machine: Machine, prev: _Prim, cur: _Prim, t1: np.ndarray, t2: np.ndarray
                ) -> float:
    """``tpSetupTangent``'s measure of the kink from ``prev``'s end tangent to ``cur``'s start
    tangent: the acceleration that turning from one to the other within one servo period takes at
    the slower of the two moves' speeds (plus ``cur``'s own acceleration, for a split cycle), as a
    share of each of X/Y/Z's acceleration limits, the largest of the three, doubled when one of the
    moves is an arc (half of its acceleration stays tangential). LinuxCNC treats the junction as
    tangent below :data:`KINK_RATIO`. ``t1``, ``t2``: ``prev``'s end and ``cur``'s start tangents."""
    a_inst = min(prev.vmax, cur.vmax) / SERVO_PERIOD_S + cur.a_max
    table = _axis_table(machine)
    scale = 0.0
    for k, d in enumerate((t2[:3] - t1[:3]).tolist()):
        lim = table[k]
        if d != 0.0 and lim is not None and lim.accel_mm_s2 > 0:
            scale = max(scale, abs(a_inst * d) / lim.accel_mm_s2)
    if prev.kind == "arc" or cur.kind == "arc":
        scale /= TANGENTIAL_RATIO
    return scale


def _line_line_blend(prev: _Prim, cur: _Prim, tol_prev: float, tol_cur: float,
                     prev_nominal: float, cur_nominal: float, a_plane: float,
                     v_goal: float) -> "_Prim | None":
    """The blend arc between two lines (``blendInit3FromLineLine`` + ``blendComputeParameters``):
    trims ``prev``'s end and ``cur``'s start and returns the arc, or ``None`` if none fits."""
    u1, u2 = prev.u, cur.u
    dot = _cos(u1, u2)
    theta = math.acos(-dot) / 2.0
    phi = math.pi - 2.0 * theta
    if theta < MIN_ARC_ANGLE_RAD or phi < MIN_ARC_ANGLE_RAD:
        return None
    t1 = tol_prev if tol_prev > 0 else prev_nominal * TOLERANCE_RATIO
    t2 = tol_cur if tol_cur > 0 else cur_nominal * TOLERANCE_RATIO
    tolerance = min(t1, t2, prev_nominal * TOLERANCE_RATIO, cur_nominal * TOLERANCE_RATIO)
    a_n = NORMAL_RATIO * a_plane
    h_tol = tolerance / (1.0 - math.sin(theta))
    d_tol = math.cos(theta) * h_tol
    L1 = min(prev.length, prev_nominal * GREEDINESS)
    L2 = cur.length * GREEDINESS
    d_geom = min(L1, L2, d_tol)
    R_geom = math.tan(theta) * d_geom
    v_plan = min(math.sqrt(a_n * R_geom), v_goal)
    a_par = 0.5 * a_plane
    v_tri = math.sqrt(2.0 * a_par * d_geom)
    t_blend = min(v_tri, v_plan) / a_par
    R_blend = min(t_blend * v_plan / phi, R_geom)
    R = max(v_plan * v_plan / a_n, R_blend)
    d = R / math.tan(theta)
    if R < 1e-9 or R * phi < 1e-6 or d > prev.length + 1e-12 or d > cur.length + 1e-12:
        return None
    corner = prev.p0 + prev.u * prev.length
    normal = u2 - u1
    normal /= _norm(normal)
    center = corner + normal * (R / math.sin(theta))
    arc_start = corner - u1 * d
    e1 = arc_start - center
    e1 /= _norm(e1)
    # trim: prev ends d before the corner, cur starts d after it
    prev.length -= d
    prev.owners = [(n, min(s, prev.length)) for n, s in prev.owners]
    cur.p0 = corner + u2 * d
    cur.length -= d
    cur.owners = [(n, max(s - d, 0.0)) for n, s in cur.owners]
    s_arc = R * phi
    blend = _Prim("blend", s_arc, v_plan if v_plan > 0 else 0.0,
                  TANGENTIAL_RATIO * a_plane, [], p0=center, e1=e1, e2=u1.copy(), radius=R)
    return blend


def _arc_side(p: _Prim, at_end: bool, i: int, j: int, nominal: float) -> "Line | Circle":
    """One side of an arc corner as :func:`planner.blend_arc.corner_blend` takes it."""
    if p.kind == "line":
        return Line(p.length, nominal)
    g = p.arc
    s = p.length if at_end else 0.0
    return Circle(np.array([g.center[i], g.center[j]]), g.r0_mm + g.dr_ds * s,
                  p.length * abs(g.dphi_ds))


def _arc_from(g: ArcGeometry, s0: float) -> ArcGeometry:
    """The part of arc ``g`` from path length ``s0`` on."""
    start = g.eval(np.array([s0]))[0][:, 0]
    rest = g.length_mm - s0
    return dataclasses.replace(g, start=start, r0_mm=g.r0_mm + g.dr_ds * s0,
                               a0_rad=g.a0_rad + g.dphi_ds * s0, length_mm=rest,
                               planar_mm=g.planar_mm * rest / g.length_mm)


def _arc_blend(machine: Machine, prev: _Prim, cur: _Prim, tol_prev: float, tol_cur: float,
               prev_nominal: float, cur_nominal: float, v_goal: float) -> "_Prim | None":
    """The blend arc at a corner with an arc (line-arc, arc-line, arc-arc in the arc's plane,
    :func:`planner.blend_arc.corner_blend`): trims ``prev``'s end and ``cur``'s start and returns
    the arc, or ``None`` if LinuxCNC would not draw one."""
    g = prev.arc if prev.kind == "arc" else cur.arc
    i, j = g.i, g.j
    t1, t2 = prev.end_tangent(), cur.start_tangent()
    corner = prev.end_point()
    P = np.array([corner[i], corner[j]])
    t1p, t2p = np.array([t1[i], t1[j]]), np.array([t2[i], t2[j]])
    t1p /= np.linalg.norm(t1p)
    t2p /= np.linalg.norm(t2p)
    t1_ = tol_prev if tol_prev > 0 else prev_nominal * TOLERANCE_RATIO
    t2_ = tol_cur if tol_cur > 0 else cur_nominal * TOLERANCE_RATIO
    tolerance = min(t1_, t2_, prev_nominal * TOLERANCE_RATIO, cur_nominal * TOLERANCE_RATIO)
    a_plane = _inscribed(machine, t1, t2)
    first = _arc_side(prev, True, i, j, prev_nominal)
    second = _arc_side(cur, False, i, j, cur_nominal)
    found = corner_blend(P, t1p, t2p, first, second, tolerance, a_plane, v_goal)
    if found is None:
        return None
    # trim: prev ends, cur starts, where the blend arc touches them (an arc's trim is an angle)
    trim1, trim2 = found.trim1_mm, found.trim2_mm
    if prev.kind == "arc":
        trim1 = trim1 / first.radius_mm / abs(prev.arc.dphi_ds)
    if cur.kind == "arc":
        trim2 = trim2 / second.radius_mm / abs(cur.arc.dphi_ds)
    if trim1 >= prev.length or trim2 >= cur.length:
        return None
    prev.length -= trim1
    prev.owners = [(n, min(s, prev.length)) for n, s in prev.owners]
    if cur.kind == "arc":
        cur.arc = _arc_from(cur.arc, trim2)
    else:
        cur.p0 = cur.p0 + cur.u * trim2
    cur.length -= trim2
    cur.owners = [(n, max(s - trim2, 0.0)) for n, s in cur.owners]
    # the arc in the pose space: the other axes stand where the corner is
    center = corner.copy()
    center[i], center[j] = found.center
    e1 = np.zeros_like(corner)
    rad = (found.start - found.center) / found.radius_mm
    e1[i], e1[j] = rad
    side = 1.0 if t1p[0] * t2p[1] - t1p[1] * t2p[0] > 0 else -1.0
    e2 = np.zeros_like(corner)
    e2[i], e2[j] = -side * rad[1], side * rad[0]
    return _Prim("blend", found.radius_mm * found.sweep_rad,
                 found.v_plan_mm_s, TANGENTIAL_RATIO * a_plane, [],
                 p0=center, e1=e1, e2=e2, radius=found.radius_mm)


def _kink(reduce: float, *prims: _Prim) -> None:
    """Give up ``reduce`` of the moves' acceleration for a kink at one of their ends (LinuxCNC's
    ``kink_accel_reduce``: the larger of the two ends' counts, ``tcGetAccelScale``)."""
    for p in prims:
        if reduce > p.kink:
            p.accel *= (1.0 - reduce) / (1.0 - p.kink)
            p.kink = reduce


def _halve(p: _Prim) -> None:
    """Half the acceleration of a move in a parabolic blend (an arc: its split redone on half)."""
    if p.halved:
        return
    p.halved = True
    if p.split is None:
        p.accel *= 0.5
        return
    p.vmax, p.accel = _arc_limits(p.split, 0.5)
    p.accel *= 1.0 - p.kink


#: LinuxCNC's sharp-corner angle (``tpSetupTangent``: within 2° of a reversal it stops)
SHARP_CORNER_RAD = math.radians(2.0)


def _accel_direction(p: _Prim, at_end: bool) -> np.ndarray:
    """``tcGet{Start,End}AccelUnitVector`` (X/Y/Z): a line's direction; an arc's turning tangent
    in its plane (no helix), at its start tilted towards the centre by ``(0.5·F)²/r`` against the
    tangential ``0.45·a`` it has while LinuxCNC chooses the blend."""
    if p.kind != "arc":
        return p.end_tangent()[:3] if at_end else p.start_tangent()[:3]
    g = p.arc
    s = g.length_mm if at_end else 0.0
    phi = g.a0_rad + g.dphi_ds * s
    c, sn = math.cos(phi), math.sin(phi)
    sign = 1.0 if g.dphi_ds > 0 else -1.0
    out = np.zeros(3)
    if g.i < 3 and g.j < 3:
        out[g.i], out[g.j] = -sign * sn, sign * c
        if not at_end:
            feed = p.split[3] if p.split is not None else p.vmax
            a_n = (0.5 * feed) ** 2 / max(g.r0_mm, 1e-300)
            out *= 0.45 * p.a_max
            out[g.i] -= a_n * c
            out[g.j] -= a_n * sn
    n = _norm(out)
    return out / n if n > 0 else out


def _parabolic_estimate(prev: _Prim, cur: _Prim, tol: float) -> float:
    """``estimateParabolicBlendPerformance`` / 2, what ``tpChooseBestBlend`` credits a parabolic
    blend with: the mean of the two moves' blend speeds (``tpComputeBlendVelocity`` with the
    accelerations they have then: kinked, halved, an arc not yet finalized at half of that, and
    half of each move that a blend may take) projected onto the corner's bisector."""
    sides = []
    for p in (prev, cur):
        acc = 0.45 * p.a_max * (TANGENTIAL_RATIO if p.kind == "arc" else 1.0)
        sides.append((acc, min(math.sqrt(acc * max(p.length, 0.0) / 2.0), p.vmax), p.length))
    (a1, v1, L1), (a2, v2, L2) = sides
    if min(a1, a2, v1, v2) <= 0.0:
        return 0.0
    t_blend = min(min(L1 / v1, L2 / v2), max(v1 / a1, v2 / a2))
    vb1, vb2 = min(v1, t_blend * a1), min(v2, t_blend * a2)
    theta = math.acos(-_cos(_accel_direction(prev, True), _accel_direction(cur, False))) / 2.0
    if tol > 0 and math.cos(theta) > math.cos(math.pi / 2.0 - MIN_ARC_ANGLE_RAD):
        v_tol = 2.0 * math.sqrt(a1 * tol / math.cos(theta))
        vb1, vb2 = min(vb1, v_tol), min(vb2, v_tol)
    return 0.5 * math.sin(theta) * (vb1 + vb2) / 2.0


def _geometry(*prims: _Prim) -> list:
    """What a blend arc's trims change in ``prims``, for :func:`_restore`."""
    return [(p, p.length, p.owners, p.p0, p.arc) for p in prims]


def _restore(saved: list) -> None:
    for p, length, owners, p0, arc in saved:
        p.length, p.owners, p.p0, p.arc = length, owners, p0, arc


def _coplanar(a: _Prim, b: _Prim) -> bool:
    """Both in one of the arcs' planes (LinuxCNC blends arcs only so; a helix never)."""
    planes = set()
    for p in (a, b):
        if p.kind == "arc":
            if np.any(np.abs(p.arc.lin) > 1e-12):
                return False
            planes.add((p.arc.i, p.arc.j))
    if len(planes) != 1:
        return False
    (i, j), = planes
    for p in (a, b):
        if p.kind == "line" and np.any(np.abs(np.delete(p.u, [i, j])) > 1e-12):
            return False
    return True


#: the most points LinuxCNC's naive-CAM detector joins into one line (emccanon.cc ``linkable``)
NAIVE_CAM_MAX_POINTS = 100

#: grbl's arc chord length (``mm_per_arc_segment``, config.h)
GRBL_ARC_SEGMENT_MM = 0.1


def _grbl_junction_speed(machine: Machine, prev: _Prim, cur: _Prim, deviation_mm: float) -> float:
    """grbl 1.1's junction speed (``plan_buffer_line``): the speed at which a circle of radius
    ``δ·sin(θ/2)/(1 − sin(θ/2))`` through the corner is taken at the acceleration the axes allow
    along the junction's direction; 0 at a reversal, the moves' own limit when straight."""
    u1, u2 = prev.end_tangent(), cur.start_tangent()
    cos_theta = -_cos(u1, u2)
    v_cap = min(prev.vmax, cur.vmax)
    if cos_theta > 0.999999:
        return 0.0
    if cos_theta < -0.999999:
        return v_cap
    j = u2 - u1
    j /= _norm(j)
    a = math.inf
    for k, name in enumerate(AXES):
        if abs(j[k]) > 1e-12 and name in machine.axes:
            a = min(a, machine_axis_limits(machine, machine.axes[name]).accel_mm_s2 / abs(j[k]))
    sin_half = math.sqrt(0.5 * (1.0 - cos_theta))
    return min(v_cap, math.sqrt(a * deviation_mm * sin_half / (1.0 - sin_half)))


def _grbl_arc(machine: Machine, prim: _Prim, deviation_mm: float) -> None:
    """An arc as grbl runs it: chords of ``GRBL_ARC_SEGMENT_MM`` (at the plane's full acceleration,
    :func:`_arc_prim`), the speed capped by the junctions between the chords."""
    geom = prim.arc
    if geom.planar_mm <= _EPS:
        return
    a_plane = _plane_accel(machine, (AXES[geom.i], AXES[geom.j]))
    turn = min(GRBL_ARC_SEGMENT_MM, geom.planar_mm) / geom.radius_mm
    sin_half = math.cos(0.5 * turn)          # sin(θ/2) of the junction angle θ = π − turn
    if sin_half < 1.0:
        prim.vmax = min(prim.vmax, math.sqrt(a_plane * deviation_mm * sin_half / (1.0 - sin_half)))


def _parabolic_speeds(prev: _Prim, cur: _Prim, tol: float) -> "tuple[float, float]":
    """``tpComputeBlendVelocity`` of a parabolic blend (both moves at half their acceleration,
    already halved in ``accel``): the blend speeds ``(vb1, vb2)``; ``prev`` slowing below ``vb1``
    starts ``cur``."""
    a1, a2 = prev.accel, cur.accel
    v1 = min(math.sqrt(a1 * prev.length), prev.vmax)
    v2 = min(math.sqrt(a2 * cur.length), cur.vmax)
    t_reach = min(prev.length / v1, cur.length / v2)
    t_blend = min(t_reach, max(v1 / a1, v2 / a2))
    vb1, vb2 = min(v1, t_blend * a1), min(v2, t_blend * a2)
    if tol > 0:
        dot = _cos(prev.end_tangent(), cur.start_tangent())
        theta = math.acos(-dot) / 2.0
        if math.cos(theta) > math.cos(math.pi / 2.0 - MIN_ARC_ANGLE_RAD):
            v_tol = 2.0 * math.sqrt(a1 * tol / math.cos(theta))
            vb1, vb2 = min(vb1, v_tol), min(vb2, v_tol)
    return vb1, vb2


def _overlap_speed_cap(table, u1: np.ndarray, u2: np.ndarray, a1: float, a2: float, c: float
                       ) -> float:
    """The fastest the first move of a parabolic blend (direction ``u1``, slowing to rest at
    ``a1``) may go when the second (``u2``, speeding up from rest at ``a2`` to at most ``c``;
    mm/s, mm/s²) starts, for every axis to stay within its speed limit (``table``:
    :func:`_axis_table`); ``inf`` if any will do. Each move alone keeps the limits and the axis
    speeds of the sum are piecewise linear in time, so only the instant the second reaches ``c``
    can break one, where the first still runs at ``w − a1·c/a2``: at a nearly tangent corner
    LinuxCNC's overlap runs an axis past its limit there (measured: 52.8 mm/s against 50), offcut
    starts the second move that much later."""
    cap = math.inf
    if a2 <= 0.0:
        return cap
    for k, (d1, d2) in enumerate(zip(u1.tolist(), u2.tolist())):
        lim = table[k]
        if lim is not None and d1 * d2 > 0.0:
            rest = max((lim.speed_mm_s - c * abs(d2)) / abs(d1), 0.0)
            cap = min(cap, rest + a1 * c / a2)
    return cap


# --- the planner ------------------------------------------------------------------------------------

@dataclass(slots=True)
class _Mode:
    exact: bool = False            # G61 / G61.1
    p_mm: float = 0.0
    q_mm: float = 0.0
    stop: bool = False             # G61.1 (exact stop); G61 (exact path) passes tangent junctions


def _parse_blend_event(ev: Event, mode: _Mode) -> _Mode:
    if ev.code in ("G61", "G61.1"):
        return _Mode(True, mode.p_mm, mode.q_mm, ev.code == "G61.1")
    if ev.code == "G64":
        # without Q the naive-CAM tolerance is P (rs274: G64 P0.01 -> SET_NAIVECAM_TOLERANCE(0.01))
        p, q = 0.0, None
        for word in ev.detail.split():
            if word[:1] in "PQ":
                try:
                    val = float(word[1:])
                except ValueError:
                    continue
                if word[0] == "P":
                    p = val
                else:
                    q = val
        return _Mode(False, p, p if q is None else q)
    return mode


#: the blend-mode events (:func:`_parse_blend_event`)
_BLEND_CODES = ("G61", "G61.1", "G64")
#: the longest run of straight moves :func:`conventional_stream` reads before it plans it
BATCH_SEGMENTS = 1024
#: segments evaluated and built at once after a :func:`plan_lines` call
EVAL_SEGMENTS = 64
#: the shortest run of straight moves worth a :func:`plan_lines` call
MIN_BATCH = 32


#: segments that end the motion queue (LinuxCNC's task waits for the motion to finish first)
def _ends_queue(seg) -> bool:
    if isinstance(seg, (Dwell, ToolChange)):
        return True
    kind = seg.kind
    if kind in ("spindle", "coolant", "program_end"):
        return True
    if kind == "event":
        # (LinuxCNC's task also waits for the motion before it changes the offsets in effect)
        return seg.code.startswith("M") or seg.code in ("MSG", OFFSET_EVENT)
    return False


@dataclass(slots=True)
class _Pending:
    """A program segment waiting for its trajectory."""
    seg: object
    moving: bool                   # planned through primitives (else its own profile)
    closed: bool = False           # its successor (or a stop) is known: its end is decided


class _Lookahead:
    """The lookahead planner of ``kind = "linuxcnc"`` and ``"grbl"``: segments in (:meth:`feed`,
    :meth:`finish`), ``(segment, duration_s, trajectories, starts_at_rest, ends_at_rest)`` out, in
    program order, each as soon as its profile is final."""

    def __init__(self, machine: Machine):
        self.m = machine
        self.Ts = machine.sample_time_s
        c = machine.controller
        self.depth = c.lookahead_segments
        self.grbl = c.kind == "grbl"
        self.deviation_mm = c.junction_deviation_mm
        self.mode = _Mode(False, c.blend_tolerance_mm, 0.0)
        self.prims: "list[_Prim]" = []          # not yet planned
        self.planned: "list[_Prim]" = []        # planned, still needed for sampling
        self.segs: "dict[int, _Pending]" = {}
        self.order: "list[int]" = []            # segment numbers not yet emitted
        self.open: "list[_Pending]" = []        # moving segments not yet closed
        # (axis, row in AXES) of the machine's axes, and the rows of the axes it does not have
        self.rows = [(machine.axes[name], k) for k, name in enumerate(AXES) if name in machine.axes]
        self.absent = [k for k, name in enumerate(AXES) if name not in machine.axes]
        self.count = 0
        self.t = 0.0                            # end time of the last planned primitive (s)
        self.k = 0                              # the last emitted sample (global grid index)
        self.edge: "tuple | None" = None        # (k, (3 × 6) pos, vel, acc) of the last emitted sample
        self.patched: "np.ndarray | None" = None    # the edge the last _block started from
        self.no_edge = np.zeros((3, len(AXES)))
        self.t_grid = np.zeros(0)
        self.names = tuple(axis.name for axis, _ in self.rows)
        self.pmsm = tuple(axis.motor.kind == "pmsm" for axis, _ in self.rows)
        self.coef = ck.axis_constants(self.rows)
        self.absent_rows = np.array(self.absent, dtype=np.int64)
        self.moving_rows = np.array([k for _, k in self.rows], dtype=np.int64)
        self.buf: "tuple | None" = None         # (k0, 3 × 6 × n pos, vel, acc): samples from k0
        self.v = 0.0                            # speed there
        self.last: "tuple | None" = None        # (prim, "rapid"/"feed", mode, nominal length)
        self.cycle_line: "int | None" = None    # line of the canned-cycle block being fed
        self.q_run: "list | None" = None        # naive-CAM run: [prim, start, feed, [(n, end)]]
        self.last_owner: "dict[int, _Prim]" = {}  # the piece holding each segment's last part
        self.planned_end: "list[float]" = []    # end time of each planned piece
        self.lim = _limit_table(machine)
        self.last_arc: "_Prim | None" = None    # the newest programmed arc's piece

    # -- input ------------------------------------------------------------------------------------

    def feed(self, seg) -> Iterator:
        n = self.count
        self.count += 1
        if isinstance(seg, Event):
            self.mode = _parse_blend_event(seg, self.mode)
        linear_rapid = isinstance(seg, Rapid) and self.m.g00_mode == "linear"
        if isinstance(seg, Feed) or isinstance(seg, Arc) or linear_rapid:
            if not isinstance(seg, Rapid) and not seg.feed_mm_min > 0:
                raise no_feed_error(self.m, seg)
            self._close_previous()
            pend = self.segs[n] = _Pending(seg, True)
            self.open.append(pend)
            self.order.append(n)
            self._add_move(seg, n)
        else:
            # its own profile: a stop before it when it moves or ends the queue
            if isinstance(seg, Rapid) or _ends_queue(seg):
                self._stop()
            self.segs[n] = _Pending(seg, False)
            self.order.append(n)
        yield from self._emit()

    def feed_run(self, segs: list) -> Iterator:
        """:meth:`feed` of ``segs`` (:meth:`_batchable`, the first from a :meth:`_batch_ready`
        state) in turn: through :func:`planner.controller_kernels.plan_lines` when there are
        enough of them."""
        taken = 0
        if len(segs) >= MIN_BATCH:
            taken, items = self._feed_lines(segs)
            yield from items
        for seg in segs[taken:]:
            yield from self.feed(seg)

    def _batchable(self, seg) -> bool:
        """A segment :func:`plan_lines` takes: a G1 outside canned cycles that moves only axes the
        machine has, or a block that neither moves, lasts, changes the blend mode nor ends the
        motion queue. (Not a G0: the replanner classifies each rapid as the program is read,
        which it must be no further than the per-segment planner reads.)"""
        t = type(seg)
        if t is Feed:
            if not (seg.feed_mm_min > 0 and seg.origin != "cycle"):
                return False
            start, end = seg.start, seg.end
            for k in self.absent:
                if end[k] != start[k]:
                    return False
            return True
        if t is FeedRate:
            return True
        if t is Event:
            return seg.code not in _BLEND_CODES and not _ends_queue(seg)
        return False

    def _batch_ready(self) -> bool:
        """The planner's state is one :func:`plan_lines` continues: G64 without Q, no naive-CAM run
        open, no programmed arc among the pieces, the last move not in G61 and (if it is the
        window's tail) a line, the queued segments G1s or motionless blocks."""
        if self.grbl or self.mode.exact or self.mode.q_mm > 0 or self.q_run is not None \
                or len(self.open) > 1:
            return False
        if self.last is not None and (self.last[2].exact or (
                self.prims and self.last[0] is self.prims[-1] and self.prims[-1].kind != "line")):
            return False
        arc = self.last_arc
        if arc is not None:                # not planned, or still among the planned pieces
            if not arc.planned or (self.planned and self.planned[0].t0 <= arc.t0):
                return False
            self.last_arc = None
        for n in self.order:
            seg = self.segs[n].seg
            if type(seg) is not Feed and not isinstance(seg, (FeedRate, Event)):
                return False            # (a rapid comes out as soon as the Python planner has it)
        return True

    def _feed_lines(self, segs: list) -> "tuple[int, Iterator]":
        """:meth:`feed` of ``segs`` (:meth:`_batchable`, from a :meth:`_batch_ready` state) by
        :func:`planner.controller_kernels.plan_lines`: how many of ``segs`` it took, and the items
        of the segments that became final (to be taken before anything else is fed)."""
        Ts = self.Ts
        known = self.planned + self.prims
        index = {id(p): j for j, p in enumerate(known)}
        n_init, n_planned0, N = len(known), len(self.planned), len(segs)
        cap = n_init + 2 * N + 2
        pf = np.zeros((cap, ck.N_PF))
        pi = np.zeros((cap, ck.N_PI), dtype=np.int64)
        pv = np.zeros((cap, 4, len(AXES)))
        for j, p in enumerate(known):
            assert p.kind != "arc", "plan_lines holds lines and blend arcs only"
            r = pf[j]
            (r[ck.F_LEN], r[ck.F_VMAX], r[ck.F_ACC], r[ck.F_VEND], r[ck.F_VSTART], r[ck.F_JV],
             r[ck.F_T0], r[ck.F_TA], r[ck.F_TC], r[ck.F_TD], r[ck.F_VPK], r[ck.F_RAD]) = (
                p.length, p.vmax, p.accel, p.v_end, p.v_start, p.junction_vmax, p.t0, p.ta, p.tc,
                p.td, p.vpk, p.radius)
            r[ck.F_OWN_S] = p.length
            r[ck.F_END] = p.t0 + _dur(p) if p.planned else 0.0
            r[ck.F_KINK], r[ck.F_AMAX], r[ck.F_LEAD] = p.kink, p.a_max, p.lead_mm
            r[ck.F_BV], r[ck.F_OVER] = p.blend_vel, p.overlap
            pi[j] = (LINE if p.kind == "line" else BLEND, p.stop_after, p.tangent_in, p.halved,
                     p.planned, p.owners[-1][0] if p.owners else -1, -1, p.finalized,
                     p.parabolic)
            for c, vec in ((ck.V_P0, p.p0), (ck.V_U, p.u), (ck.V_E1, p.e1), (ck.V_E2, p.e2)):
                if vec is not None:
                    pv[j, c] = vec
        order = self.order
        nq0 = len(order)
        qi = np.zeros((nq0 + N, ck.N_QI), dtype=np.int64)
        qf = np.zeros(nq0 + N)
        open_e = -1
        for e, n in enumerate(order):
            pend = self.segs[n]
            qi[e, ck.Q_MOVING], qi[e, ck.Q_CLOSED] = pend.moving, pend.closed
            qi[e, ck.Q_OWNER] = -1
            if pend.moving and not pend.closed:
                open_e = e
            owner = self.last_owner.get(n) if pend.moving else None
            if owner is not None:
                j = index.get(id(owner))
                if j is None:
                    raise AssertionError("a queued segment's piece is not in the planner")
                qi[e, ck.Q_OWNER] = j
                qf[e] = max(s for k, s in owner.owners if k == n)
        sf = np.zeros(6)
        si = np.zeros(11, dtype=np.int64)
        sf[ck.SF_T], sf[ck.SF_V], sf[ck.SF_TS], sf[ck.SF_P] = self.t, self.v, Ts, self.mode.p_mm
        si[ck.SI_K], si[ck.SI_DEPTH] = self.k, self.depth
        si[ck.SI_TAIL_OWNER] = -1
        tail = self.prims[-1] if self.prims else None
        if self.last is None:
            si[ck.SI_LAST] = 0
        else:
            last, kind, mode, nominal = self.last
            si[ck.SI_LAST] = 1 if last is tail else 2
            si[ck.SI_LAST_KIND], si[ck.SI_LAST_EXACT] = kind == "rapid", mode.exact
            sf[ck.SF_LAST_NOMINAL], sf[ck.SF_LAST_P] = nominal, mode.p_mm
            if last is tail and tail.owners:
                n_prev = tail.owners[-1][0]
                si[ck.SI_TAIL_OWNER] = order.index(n_prev) if n_prev in self.segs else -1
        si[ck.SI_NPRIMS], si[ck.SI_NPLANNED], si[ck.SI_NQ] = n_init, n_planned0, nq0
        si[ck.SI_OPEN] = open_e
        seg_type = np.full(N, ck.S_STILL, dtype=np.int64)
        seg_feed = np.zeros(N)
        seg_start = np.zeros((N, len(AXES)))
        seg_end = np.zeros((N, len(AXES)))
        rows = [k for k, seg in enumerate(segs) if type(seg) is Feed]
        if rows:
            moves = [segs[k] for k in rows] if len(rows) < N else segs
            ends = _poses([seg.end for seg in moves])
            seg_end[rows] = ends
            # a move starts where the one before it ended: the interpreter hands on that pose
            starts = np.empty_like(ends)
            starts[1:] = ends[:-1]
            fresh = [0] + [i for i, (a, b) in enumerate(zip(moves, moves[1:]), 1)
                           if b.start is not a.end]
            starts[fresh] = _poses([moves[i].start for i in fresh])
            seg_start[rows] = starts
            seg_type[rows] = ck.S_FEED
            seg_feed[rows] = np.fromiter([seg.feed_mm_min for seg in moves], dtype=float,
                                         count=len(moves)) / 60.0
        seg_n = np.arange(self.count, self.count + N, dtype=np.int64)
        taken = int(ck.plan_lines(pf, pi, pv, qi, qf, sf, si, self.lim, seg_type, seg_start,
                                  seg_end, seg_feed, seg_n))
        # the planner's state back in Python objects: the pieces still needed, the queue
        n_prims, n_planned, head, nq = (int(si[c]) for c in (ck.SI_NPRIMS, ck.SI_NPLANNED,
                                                              ck.SI_HEAD, ck.SI_NQ))
        self.count += taken
        self.t, self.v, self.k = float(sf[ck.SF_T]), float(sf[ck.SF_V]), int(si[ck.SI_K])
        ends = pf[:n_planned, ck.F_END]
        keep = int(np.searchsorted(ends, self.k * Ts - 2 * Ts, side="left"))
        keep = min(keep, max(n_planned - 1, 0))
        objs: "dict[int, _Prim]" = {}

        def piece(j: int) -> _Prim:
            p = objs.get(j)
            if p is None:
                p = objs[j] = self._piece(pf, pi, pv, j, known[j] if j < n_init else None)
            return p
        entries = [self.segs[n].seg for n in order] + segs[:taken]
        numbers = list(order) + seg_n[:taken].tolist()
        pieces = [piece(j) for j in range(keep, n_prims)]
        self.planned = pieces[:n_planned - keep]
        self.planned_end = ends[keep:].tolist()
        self.prims = pieces[n_planned - keep:]
        if any(t != ck.S_STILL for t in seg_type[:taken].tolist()):
            self.cycle_line = None
        if int(si[ck.SI_LAST]) == 1 and (self.last is None or self.last[0] is not tail
                                         or n_prims > n_init):
            self.last = (self.prims[-1], "rapid" if si[ck.SI_LAST_KIND] else "feed", self.mode,
                         float(sf[ck.SF_LAST_NOMINAL]))
        segs_left: "dict[int, _Pending]" = {}
        last_owner: "dict[int, _Prim]" = {}
        self.open = []
        for e, q in enumerate(qi[head:nq].tolist(), head):
            n = numbers[e]
            moving = bool(q[ck.Q_MOVING])
            pend = self.segs.get(n) if e < nq0 else None
            if pend is None:
                pend = _Pending(entries[e], moving)
            pend.closed = bool(q[ck.Q_CLOSED]) if moving else False
            segs_left[n] = pend
            if moving and not pend.closed:
                self.open.append(pend)
            if moving and q[ck.Q_OWNER] >= 0:
                last_owner[n] = piece(q[ck.Q_OWNER])
        self.segs = segs_left
        self.order = numbers[head:]
        self.last_owner = last_owner
        return taken, self._emit_batch(entries[:head], qi[:head], pf, pi, pv, n_planned)

    def _piece(self, pf, pi, pv, j: int, p: "_Prim | None") -> _Prim:
        """Piece ``j`` of :func:`plan_lines`'s arrays as a :class:`_Prim` (``p``: the one it was
        made from, updated)."""
        r = pf[j].tolist()
        flags = pi[j].tolist()
        if p is None:
            if flags[ck.I_KIND] == LINE:
                p = _Prim("line", r[ck.F_LEN], r[ck.F_VMAX], r[ck.F_ACC],
                          [(flags[ck.I_SEG], r[ck.F_OWN_S])],
                          p0=pv[j, ck.V_P0].copy(), u=pv[j, ck.V_U].copy(), a_max=r[ck.F_AMAX])
            else:
                p = _Prim("blend", r[ck.F_LEN], r[ck.F_VMAX], r[ck.F_ACC],
                          [(flags[ck.I_SEG], 0.5 * r[ck.F_LEN]), (flags[ck.I_SEG2], r[ck.F_LEN])],
                          p0=pv[j, ck.V_P0].copy(), e1=pv[j, ck.V_E1].copy(),
                          e2=pv[j, ck.V_E2].copy(), radius=r[ck.F_RAD])
        elif r[ck.F_LEN] != p.length:                    # the tail, trimmed by a blend
            p.length = r[ck.F_LEN]
            p.owners = [(n, min(s, p.length)) for n, s in p.owners]
        p.vmax, p.accel, p.v_end, p.v_start, p.junction_vmax = (
            r[ck.F_VMAX], r[ck.F_ACC], r[ck.F_VEND], r[ck.F_VSTART], r[ck.F_JV])
        p.kink, p.lead_mm, p.blend_vel, p.overlap = (r[ck.F_KINK], r[ck.F_LEAD], r[ck.F_BV],
                                                     r[ck.F_OVER])
        p.t0, p.ta, p.tc, p.td, p.vpk = (r[ck.F_T0], r[ck.F_TA], r[ck.F_TC], r[ck.F_TD],
                                         r[ck.F_VPK])
        p.stop_after, p.tangent_in, p.halved, p.planned, p.finalized, p.parabolic = (
            bool(flags[ck.I_STOP]), bool(flags[ck.I_TAN]), bool(flags[ck.I_HALF]),
            bool(flags[ck.I_PLANNED]), bool(flags[ck.I_FIN]), bool(flags[ck.I_PARA]))
        return p

    def _emit_batch(self, entries: list, q: np.ndarray, pf, pi, pv, n_planned: int) -> Iterator:
        """The items of what :func:`plan_lines` found final (``entries``: the segments, ``q`` their
        rows of its queue): the samples of every :data:`EVAL_SEGMENTS` of them evaluated at once on
        the planned pieces and built in one :meth:`_block` (buffers that stay in the cache), each
        stretch as it is taken (its arrays are still in the cache)."""
        Ts = self.Ts
        t0s = pf[:n_planned, ck.F_T0]
        ends = pf[:n_planned, ck.F_END]
        k0s, k1s = q[:, ck.Q_K0], q[:, ck.Q_K1]
        sampled = (q[:, ck.Q_MOVING] != 0) & (k1s > k0s)
        moving = q[:, ck.Q_MOVING].tolist()
        k0l, k1l = k0s.tolist(), k1s.tolist()
        rest0l, rest1l = (q[:, ck.Q_REST0] != 0).tolist(), (q[:, ck.Q_REST1] != 0).tolist()
        long = (sampled & (k1s - k0s > trajectory.PIECE_STEPS)).tolist()
        sampled_l = sampled.tolist()

        def pieces(kA: int, kB: int) -> slice:
            """The planned pieces that decide samples kA..kB."""
            lo = int(np.searchsorted(ends, kA * Ts - 1e-12, side="left"))
            if 0 < lo < n_planned and t0s[lo] > kA * Ts:
                lo -= 1                     # as _overlapping: at rest after a stop
            return slice(lo, max(int(np.searchsorted(t0s, kB * Ts + 1e-12, side="right")), lo + 1))
        c = 0
        while c < len(entries):
            if long[c]:
                # a long move on its own, its samples a window at a time
                seg, k0, k1 = entries[c], k0l[c], k1l[c]
                w = pieces(k0, k1)
                f, i, v = pf[w].copy(), pi[w].copy(), pv[w].copy()
                yield seg, (k1 - k0) * Ts, self._windowed(
                    seg, k0, k1, lambda ka, n, f=f, i=i, v=v: _evaluate_arrays(
                        f, i, v, ka, n, Ts, self.moving_rows, self.absent_rows)), \
                    rest0l[c], rest1l[c]
                c += 1
                continue
            # up to EVAL_SEGMENTS segments and a piece's samples (at least one segment) at once
            e = c + 1
            kA = k0l[c] if sampled_l[c] else None
            while e < min(c + EVAL_SEGMENTS, len(entries)) and not long[e]:
                if sampled_l[e]:
                    if kA is None:
                        kA = k0l[e]
                    elif k1l[e] - kA > trajectory.PIECE_STEPS:
                        break
                e += 1
            picked = np.flatnonzero(sampled[c:e]) + c
            if picked.size:
                kA, kB = k0l[picked[0]], k1l[picked[-1]]
                w = pieces(kA, kB)
                self.buf = (kA, _evaluate_arrays(pf[w], pi[w], pv[w], kA, kB - kA + 1, Ts,
                                                 self.moving_rows, self.absent_rows))
                block, moves_absent = self._block(k0s[picked], k1s[picked])
            else:
                block, moves_absent = None, ()
            yield from self._from_block(zip(entries[c:e], k0l[c:e], k1l[c:e], rest0l[c:e],
                                            rest1l[c:e], moving[c:e]), block, moves_absent)
            c = e

    def finish(self) -> Iterator:
        self._stop()
        yield from self._emit()

    def _add_move(self, seg, n: int) -> None:
        kind = "rapid" if isinstance(seg, Rapid) and not self.grbl else "feed"
        what = f"the {'rapid' if isinstance(seg, Rapid) else 'move'} at line {seg.line}"
        mode = self.mode
        if getattr(seg, "origin", "") == "cycle":
            if not self._cycle_clearance(seg):
                # rs274 runs a canned cycle's moves in exact path (SET_MOTION_CONTROL_MODE
                # (CANON_EXACT_PATH) around each block's moves), after the rise to R
                mode = _Mode(True, mode.p_mm, mode.q_mm)
            self.cycle_line = seg.line
        else:
            self.cycle_line = None
        if isinstance(seg, Arc):
            self._flush_q()
            prim = _arc_prim(self.m, seg, n, self.grbl)
            if prim is not None:
                self.last_arc = prim
            if prim is not None and self.grbl:
                _grbl_arc(self.m, prim, self.deviation_mm)
        else:
            feed = math.inf if isinstance(seg, Rapid) else seg.feed_mm_min / 60.0
            if kind == "feed" and mode.q_mm > 0 and not mode.exact and self._q_extend(seg, n, feed):
                return
            self._flush_q()
            prim = _line_prim(self.m, seg.start, seg.end, feed, n, what)
            if prim is not None and kind == "feed" and mode.q_mm > 0 and not mode.exact:
                self.q_run = [prim, np.asarray(seg.start, float), feed, [(n, seg.end)], mode, kind]
                return
        if prim is None:                  # nothing moves: owned by no primitive
            return
        self._join(prim, kind, mode)

    def _cycle_clearance(self, seg) -> bool:
        """The first move of a canned-cycle block that only rises along one axis: the move to R
        rs274 makes before it switches to exact path, so it blends as the program's mode says."""
        if self.cycle_line == seg.line or not isinstance(seg, Rapid):
            return False
        delta = np.asarray(seg.end, float) - np.asarray(seg.start, float)
        moving = np.flatnonzero(np.abs(delta) > _EPS)
        return moving.size == 1 and delta[moving[0]] > 0.0

    def _q_extend(self, seg, n: int, feed: float) -> bool:
        run = self.q_run
        if run is None or run[2] != feed:
            return False
        start = run[1]
        end = np.asarray(seg.end, float)
        delta = end - start
        length = _norm(delta)
        if length <= _EPS:
            return False
        if len(run[3]) > NAIVE_CAM_MAX_POINTS:
            return False
        u = delta / length
        # every point of the run within Q of the segment from its start to the new end
        # (emccanon.cc ``linkable``)
        q = run[4].q_mm
        w = np.asarray([p for _, p in run[3]], float) - start
        along = np.clip(w @ u, 0.0, length)
        if float(np.max(np.linalg.norm(w - along[:, None] * u, axis=1))) > q:
            return False
        run[3].append((n, seg.end))
        prim = _line_prim(self.m, start, end, feed, run[3][0][0], f"the move at line {seg.line}")
        # each segment owns the run up to its end's projection (in order, within the line)
        ends = np.maximum.accumulate(np.clip(np.append(along, length), 0.0, prim.length))
        prim.owners = [(k, float(e)) for (k, _), e in zip(run[3], ends.tolist())]
        prim.owners[-1] = (prim.owners[-1][0], prim.length)
        run[0] = prim
        return True

    def _flush_q(self) -> None:
        run, self.q_run = self.q_run, None
        if run is not None:
            self._join(run[0], run[5], run[4])

    def _join(self, prim: _Prim, kind: str, mode: _Mode) -> None:
        """Append ``prim`` after the previous move, deciding the corner between them."""
        if not self.grbl:
            _clamp_by_length(prim, 1.0)
        prev_info = self.last
        self.last = (prim, kind, mode, prim.length)
        for n, _ in prim.owners:
            self.last_owner[n] = prim
        if prev_info is None or not self.prims:
            self.prims.append(prim)
            self._plan(final=False)
            return
        prev, prev_kind, prev_mode, prev_nominal = prev_info
        if prev is not self.prims[-1]:
            self.prims.append(prim)
            return
        if self.grbl:
            prev.junction_vmax = _grbl_junction_speed(self.m, prev, prim, self.deviation_mm)
            prev.stop_after = prev.junction_vmax <= 0.0
            self.prims.append(prim)
            self._plan(final=False)
            return
        # ``tpSetupTangent``: no look at the corner after an exact stop (G61.1, or between a rapid
        # and a feed), nor with a rotary axis moving; a reversal (within 2°) stops
        t1, t2 = prev.end_tangent(), prim.start_tangent()
        if prev_kind != kind or prev_mode.stop or _cos(t1, t2) < -math.cos(SHARP_CORNER_RAD):
            prev.stop_after = True
            self.prims.append(prim)
            self._plan(final=False)
            return
        rotary = _rotary(prev) or _rotary(prim)
        scale = math.inf if rotary else _kink_scale(self.m, prev, prim, t1, t2)
        if scale < KINK_RATIO:
            # tangent enough, in G61 as in G64: passed at speed, both moves giving up ``scale`` of
            # their acceleration
            _kink(scale, prev, prim)
            prev.junction_vmax = min(prev.vmax, prim.vmax)
            prim.tangent_in = True
            self.prims.append(prim)
            self._plan(final=False)
            return
        if prev_mode.exact:
            # G61 draws no blend: an exact stop, the moves at 1 − KINK_RATIO of their acceleration
            if not rotary:
                _kink(KINK_RATIO, prev, prim)
            prev.stop_after = True
            self.prims.append(prim)
            self._plan(final=False)
            return
        # G64: tpChooseBestBlend takes the best of a parabolic blend (rated at half its
        # estimated corner speed, on the moves as they are before any trim), a slow pass at the
        # speed that keeps the kink within KINK_RATIO, and a blend arc (its speed, within its
        # length per cycle); a blend arc that loses leaves the moves untrimmed
        tol = min(prev_mode.p_mm, mode.p_mm) if prev_mode.p_mm > 0 and mode.p_mm > 0 else 0.0
        kink_vel = min(prev.vmax, prim.vmax) * KINK_RATIO / scale
        # (the parabolic estimate is at most half the faster move's speed: computed only if that
        # could win)
        par_bound = 0.5 * max(prev.vmax, prim.vmax)
        perf = [par_bound, kink_vel, 0.0]
        untrimmed = _geometry(prev, prim)
        blend = None
        if prev.kind == "line" and prim.kind == "line" and not rotary:
            a_plane = _inscribed(self.m, prev.u, prim.u)
            blend = _line_line_blend(prev, prim, prev_mode.p_mm, mode.p_mm, prev_nominal,
                                     prim.length, a_plane, self._blend_goal(prev, prim))
        if prev.kind in ("line", "arc") and prim.kind in ("line", "arc") and _coplanar(prev, prim):
            blend = _arc_blend(self.m, prev, prim, prev_mode.p_mm, mode.p_mm, prev_nominal,
                               prim.length, self._blend_goal(prev, prim))
        if blend is not None:
            if prev.kind == "line" and not prev.halved \
                    and prev.length < ARC_BLEND_GAP_CYCLES * SERVO_PERIOD_S * blend.vmax:
                # blendCheckConsume: what is left of the line runs as part of the blend arc
                blend.lead_mm = max(prev.length, 0.0)
            perf[2] = min(blend.vmax, (blend.length + blend.lead_mm) / SERVO_PERIOD_S)
        if max(perf[1], perf[2]) <= par_bound:
            trimmed = _geometry(prev, prim)
            _restore(untrimmed)                    # (rated on the untrimmed moves)
            perf[0] = _parabolic_estimate(prev, prim, tol)
            _restore(trimmed)
        else:
            perf[0] = 0.0
        best = perf.index(max(perf))
        if blend is not None and best != 2:
            _restore(untrimmed)
            blend = None
        if blend is not None:
            # the corner's two halves belong to the segments on either side
            n_prev = prev.owners[-1][0] if prev.owners else None
            n_cur = prim.owners[0][0]
            blend.owners = [(n_prev, 0.5 * blend.length), (n_cur, blend.length)]
            self.last_owner[n_prev] = blend
            prev.junction_vmax = math.inf
            blend.junction_vmax = math.inf
            blend.tangent_in = prim.tangent_in = True
            if blend.lead_mm > 0.0:
                prev.finalized = True          # no clamp of its own: it is part of the arc
            self.prims.append(blend)
            if prim.length <= _EPS:
                prim.length = 0.0
            self.prims.append(prim)
        elif best == 1:
            # a slow pass (an arc, a helix, whose turn reverses in its plane into the next move;
            # a nearly tangent corner whose blend arc would be shorter than a cycle): both moves
            # at 1 - KINK_RATIO of their acceleration
            _kink(KINK_RATIO, prev, prim)
            prev.junction_vmax = kink_vel
            prim.tangent_in = True
            self.prims.append(prim)
        else:
            # a parabolic blend: the moves on either side at half acceleration (an arc's split
            # of it redone, :func:`_arc_limits`)
            _halve(prev)
            _halve(prim)
            # as LinuxCNC runs it (tpDoParabolicBlending): prev runs to rest at its end, prim
            # starts from rest as prev slows below its blend speed, the two moves overlap
            vb1, vb2 = _parabolic_speeds(prev, prim, tol)
            prev.junction_vmax = 0.0
            if vb1 > 0.0 and vb2 > 0.0:
                prev.parabolic = True
                prev.blend_vel = min(vb1, _overlap_speed_cap(_axis_table(self.m), t1, t2,
                                                             prev.accel, prim.accel, prim.vmax))
            self.prims.append(prim)
        self._plan(final=False)

    def _blend_goal(self, prev: _Prim, cur: _Prim) -> float:
        """The speed a blend arc aims at (``blendParamKinematics``): the faster of the two moves'
        speeds, within the axes' speeds in the corner's plane (a plunge's blend into the cut it
        starts runs at the cut's speed)."""
        return min(max(prev.vmax, cur.vmax),
                   _inscribed(self.m, prev.end_tangent(), cur.start_tangent(), speed=True))

    def _stop(self) -> None:
        self._close_previous()
        self._flush_q()
        if self.prims:
            last = self.prims[-1]
            if self.last is not None and self.last[0] is last and not last.stop_after \
                    and not self.last[2].exact and not self.grbl:
                vmax = last.vmax
                _halve(last)               # a G64 move with nothing to blend into
                if last.split is not None:
                    # an arc keeps the speed cap it was added with (measured with LinuxCNC's
                    # planner: a last arc of r 1 mm cruises at sqrt(0.87 a r), not sqrt(0.43 a r))
                    last.vmax = vmax
            if last.split is not None and not self.grbl:
                # no move follows it into the queue, so LinuxCNC never finalizes it: an arc keeps
                # the tangential share it starts with, half (tcInit's acc_ratio_tan)
                a_plane, _, _, _, a_lin = last.split
                scale = 0.5 if last.halved else 1.0
                last.accel = min(TANGENTIAL_RATIO * scale * a_plane, scale * a_lin) \
                    * (1.0 - last.kink)
            last.stop_after = True
        self.last = None
        self._plan(final=True)

    # -- velocity planning -------------------------------------------------------------------------

    def _plan(self, final: bool) -> None:
        prims = self.prims
        if not prims:
            return
        if not final and len(prims) < 2 * self.depth + 1:
            return
        n = len(prims)
        keep = 0 if final else self.depth + 1      # the last ones wait for their successors
        if not self.grbl:
            # every piece but the last has its final length: LinuxCNC finalizes it, and its
            # optimizer clamps a piece after a tangent junction to MIN_SEGMENT_CYCLES
            for p in itertools.islice(prims, n - 1):
                if not p.finalized:
                    p.finalized = True
                    _clamp_by_length(p, MIN_SEGMENT_CYCLES if p.tangent_in else 1.0)
        # backward: the exit speed lets the machine stop by the end of the window
        v_next = 0.0
        limit = [0.0] * n
        for k in range(n - 1, -1, -1):
            p = prims[k]
            if p.stop_after or k == n - 1:
                cap = 0.0
            else:
                cap = min(p.junction_vmax, p.vmax, prims[k + 1].vmax)
            v_end = min(cap, v_next)
            limit[k] = v_end
            if final and k == n - 1 and not self.grbl:
                # the queue's last move (not finalized): the move before it ends no faster than
                # the speed it could stop from in half of it (tpCalculateOptimizationInitialVel)
                v_next = math.sqrt(p.accel * p.length)
            else:
                v_next = math.sqrt(v_end * v_end + 2.0 * p.accel * p.length)
        # forward: what each move can reach from its entry speed
        v = self.v
        for k in range(n - keep):
            p = prims[k]
            p.v_start = v
            v_end = min(limit[k], math.sqrt(v * v + 2.0 * p.accel * p.length))
            p.v_end = v_end
            self._profile(p)
            p.planned = True
            self.planned_end.append(p.t0 + _dur(p))
            if p.parabolic:
                # the next move starts as this one slows below its blend speed (on its final
                # deceleration: at once if it never runs faster), from the start of the servo
                # cycle after which LinuxCNC finds it has (tcIsBlending)
                # (never so early that the next could end first: a move that slow is not held by
                # LinuxCNC's blend-time limit once the start is on the cycle)
                end = self.t
                start = end - (min(p.blend_vel / p.accel, p.td) if p.accel > 0.0 else 0.0)
                start = max(math.floor(start / SERVO_PERIOD_S + 1e-9) * SERVO_PERIOD_S, p.t0)
                nxt = prims[k + 1]
                self.t = max(start, end - ck.min_duration(nxt.length, nxt.accel, nxt.vmax))
                p.overlap = end - self.t
            if p.stop_after:
                # LinuxCNC starts the move after a stop on the next servo cycle
                self.t = math.ceil(self.t / SERVO_PERIOD_S - 1e-9) * SERVO_PERIOD_S
            v = v_end
            self.planned.append(p)
        self.v = v
        del prims[:n - keep]

    def _profile(self, p: _Prim) -> None:
        a, L, v0, v1 = p.accel, p.length, p.v_start, p.v_end
        p.t0 = self.t
        if L <= 0.0:
            p.ta = p.tc = p.td = 0.0
            p.vpk = v0
            return
        vpk = min(max(p.vmax, v0, v1), math.sqrt(max((2 * a * L + v0 * v0 + v1 * v1) / 2, 0.0)))
        vpk = max(vpk, v0, v1)
        ta = (vpk - v0) / a
        td = (vpk - v1) / a
        s_acc = (vpk * vpk - v0 * v0) / (2 * a)
        s_dec = (vpk * vpk - v1 * v1) / (2 * a)
        cruise = L - s_acc - s_dec
        tc = cruise / vpk if vpk > 0 and cruise > 0 else 0.0
        p.ta, p.tc, p.td, p.vpk = ta, tc, td, vpk
        self.t += ta + tc + td

    # -- sampling and emission ---------------------------------------------------------------------

    def _emit(self) -> Iterator:
        """Yield the segments at the head of the program whose trajectory is final. Consecutive
        moving segments sampled from one evaluated stretch of the path are built together
        (:meth:`_build`)."""
        Ts = self.Ts
        run: "list[tuple]" = []         # (seg, k0, k1, rest0, rest1) waiting for _build
        while self.order:
            n = self.order[0]
            pend = self.segs[n]
            if pend.moving:
                if not pend.closed:
                    break
                t_end = self._end_time(n)
                if t_end is None:
                    break
                seg = pend.seg
                k0 = self.k
                rest0 = self._speed_at(k0 * Ts) <= _REST_MM_S
                rest1 = self._speed_at(t_end) <= _REST_MM_S
                # at a stop the last sample is on or after it (at rest, on the end point)
                k1 = int(math.ceil(t_end / Ts - 1e-9)) if rest1 else int(round(t_end / Ts))
                k1 = max(k1, k0)
                if self.prims and self.planned_end and k1 * Ts > self._horizon():
                    break                  # its last sample needs the pieces after it
                self.last_owner.pop(n, None)
                if k1 - k0 > trajectory.PIECE_STEPS:
                    # a long move: its samples a window at a time, when the simulator asks
                    if run:
                        yield from self._build(run)
                        run = []
                    prims = self._overlapping(k0 * Ts, k1 * Ts)
                    yield seg, (k1 - k0) * Ts, self._windowed(
                        seg, k0, k1, lambda ka, n, prims=prims: _evaluate(
                            prims, np.arange(ka, ka + n) * Ts)), rest0, rest1
                    self.k = k1
                    self.order.pop(0)
                    del self.segs[n]
                    continue
                if k1 > k0 and not self._covered(k0, k1):
                    if run:
                        yield from self._build(run)
                        run = []
                    self._evaluate_from(k0, k1)
                run.append((seg, k0, k1, rest0, rest1))
                self.k = k1
            else:
                if run:
                    yield from self._build(run)
                    run = []
                duration, trajs = segment_trajectories(self.m, pend.seg)
                steps = int(round(duration / Ts))
                self.k += steps
                self.t = max(self.t, self.k * Ts)     # the plan resumes on the grid after it
                self.buf = None
                yield pend.seg, duration, trajs, True, True
            self.order.pop(0)
            del self.segs[n]
        self._drop_planned()
        if run:
            yield from self._build(run)

    def _close_previous(self) -> None:
        """The last move segment has its successor (or a stop): its end is decided."""
        for pend in self.open:
            pend.closed = True
        self.open.clear()

    def _end_time(self, n: int) -> "float | None":
        """When segment ``n``'s last owned path piece ends, once that piece is planned."""
        if self.q_run is not None and any(k == n for k, _ in self.q_run[3]):
            return None
        p = self.last_owner.get(n)
        if p is None:
            return self.k * self.Ts            # nothing of it moves
        if not p.planned:
            return None
        s_end = max(s for owner, s in p.owners if owner == n)
        return _time_at(p, s_end)

    def _overlapping(self, t_lo: float, t_hi: float) -> "list[_Prim]":
        """The planned pieces that run at some time in [t_lo, t_hi] (and the one before, when
        ``t_lo`` is in the wait after a stop: the machine is at rest on its end)."""
        k = bisect.bisect_left(self.planned_end, t_lo - 1e-12)
        if 0 < k < len(self.planned) and self.planned[k].t0 > t_lo:
            k -= 1
        out = []
        for p in itertools.islice(self.planned, k, None):
            if p.t0 > t_hi + 1e-12:
                break
            out.append(p)
        return out

    def _horizon(self) -> float:
        """The time up to which the planned pieces decide the samples while pieces wait to be
        planned: the last planned one's end, or, if it blends parabolically into the next,
        (just before) the next one's start, :attr:`t`."""
        if self.planned[-1].parabolic:
            return self.t - 1e-12
        return self.planned_end[-1] + 1e-12

    def _speed_at(self, t: float) -> float:
        """The path speed at ``t`` (in a parabolic blend's overlap: the sum of both moves')."""
        k = bisect.bisect_left(self.planned_end, t - 1e-12)     # the first of _overlapping(t, t)
        v = 0.0
        if k < len(self.planned):
            p = self.planned[k]
            if p.t0 <= t + 1e-12:
                v = _speed(p, t - p.t0)
                if p.parabolic and k + 1 < len(self.planned) and self.planned[k + 1].t0 <= t:
                    nxt = self.planned[k + 1]
                    v += _speed(nxt, t - nxt.t0)
        return v

    def _drop_planned(self) -> None:
        keep = bisect.bisect_left(self.planned_end, self.k * self.Ts - 2 * self.Ts)
        keep = min(keep, max(len(self.planned) - 1, 0))
        del self.planned[:keep]
        del self.planned_end[:keep]

    def _covered(self, k0: int, k1: int) -> bool:
        buf = self.buf
        return buf is not None and buf[0] <= k0 and k1 <= buf[0] + buf[1].shape[2] - 1

    def _evaluate_from(self, k0: int, k1: int) -> None:
        """Evaluate every sample from ``k0`` that the planned pieces decide, in one pass."""
        Ts = self.Ts
        if not self.planned_end:
            k_last = k1
        elif self.prims and self.planned[-1].parabolic:
            k_last = int(math.ceil(self.t / Ts - 1e-9)) - 1      # before the next piece starts
        else:
            k_last = int(math.floor(self.planned_end[-1] / Ts + 1e-9))
        # (no further than a piece ahead: the buffer's memory stays bounded)
        k_hi = max(min(k_last, k0 + trajectory.PIECE_STEPS), k1)
        self.buf = (k0, _evaluate(self._overlapping(k0 * Ts, k_hi * Ts),
                                  np.arange(k0, k_hi + 1) * Ts))

    def _times(self, samples: int) -> np.ndarray:
        """``t_s`` of a segment of ``samples`` samples (read-only, shared)."""
        if self.t_grid.size < samples:
            self.t_grid = np.arange(max(samples, 2 * self.t_grid.size), dtype=float) * self.Ts
            self.t_grid.flags.writeable = False
        return self.t_grid[:samples]

    def _build(self, run: "list[tuple]") -> Iterator:
        """Yield the items of ``run`` (consecutive segments ``(seg, k0, k1, rest0, rest1)``,
        samples ``k0..k1`` of the global grid, all within ``self.buf``): the trajectories of all of
        them in one :meth:`_block`."""
        sampled = [r for r in run if r[2] > r[1]]
        if not sampled:
            for seg, _, _, rest0, rest1 in run:
                yield seg, 0.0, {}, rest0, rest1
            return
        k0s = np.fromiter((r[1] for r in sampled), dtype=np.int64, count=len(sampled))
        k1s = np.fromiter((r[2] for r in sampled), dtype=np.int64, count=len(sampled))
        block, moves_absent = self._block(k0s, k1s)
        yield from self._from_block(((*r, True) for r in run), block, moves_absent)

    def _from_block(self, items, block: "TrajectoryBlock | None", moves_absent) -> Iterator:
        """Yield ``(seg, duration_s, trajectories, rest0, rest1)`` for ``items`` ``(seg, k0, k1,
        rest0, rest1, moves)`` in order: a motionless block (``moves`` False: a feed word, a
        comment) as its own segment (no duration, the grid stays), a zero-length move empty, the
        others views of ``block`` (:meth:`_block` of their samples, in the same order)."""
        Ts = self.Ts
        off = 0
        j = 0
        for seg, k0, k1, rest0, rest1, moves in items:
            if not moves:
                duration, trajs = segment_trajectories(self.m, seg)
                yield seg, duration, trajs, True, True
                continue
            if k1 == k0:
                yield seg, 0.0, {}, rest0, rest1
                continue
            if moves_absent[j]:
                self._absent_moves(seg, k0, k1, j)
            m = k1 - k0 + 1
            trajs = BlockTrajectories(block, off, m)
            off += m
            j += 1
            yield seg, (k1 - k0) * Ts, trajs, rest0, rest1

    def _block(self, k0s: np.ndarray, k1s: np.ndarray) -> "tuple[TrajectoryBlock, list]":
        """The trajectories of consecutive segments on samples ``k0s[j]..k1s[j]`` of the global
        grid (``k1s > k0s``, all within ``self.buf``) in one kernel call
        (:func:`planner.controller_kernels.build_segments`), each segment's arrays a read-only run
        of the shared outputs, and whether each moves an axis the machine has not."""
        b0, pva = self.buf
        lo = k0s - b0
        hi = k1s - b0
        samples = hi - lo + 1
        total = int(samples.sum())
        patch = self.edge is not None and self.edge[0] == int(k0s[0])
        edge = self.edge[1] if patch else self.no_edge
        self.patched = edge if patch else None
        n_axes = len(self.rows)
        out = np.empty((8, n_axes, total))
        moves_absent = np.zeros(lo.size, dtype=np.bool_)
        build_segments(pva, lo, hi, edge, patch, self.coef, self.Ts, _EPS, self.absent_rows, out,
                       moves_absent)
        out.flags.writeable = False
        self.edge = (int(k1s[-1]), pva[:, :, int(hi[-1])].copy())
        return (TrajectoryBlock(self.names, self.pmsm, out, self._times(int(samples.max()))),
                moves_absent.tolist())

    def _windowed(self, seg, k0: int, k1: int, pva_at) -> "dict[str, WindowedTrajectory]":
        """The trajectories of the move ``seg`` on samples ``k0..k1`` of the global grid (more than
        :data:`planner.trajectory.PIECE_STEPS` steps) as :class:`WindowedTrajectory` objects:
        ``pva_at(k, n)`` (3 × 6 × n, :func:`_evaluate`) evaluates the path at the ``n`` samples from
        ``k``, a window at a time; the windows' values are those :meth:`_block` would give. Which
        axes stand still over the move (:func:`build_segments`' test) is found here, in one pass of
        pieces over its samples."""
        Ts, m = self.Ts, k1 - k0 + 1
        patch = self.edge is not None and self.edge[0] == k0
        first = self.edge[1] if patch else pva_at(k0, 1)[:, :, 0]
        rows = self.moving_rows
        p_min, p_max = first[0, rows].copy(), first[0, rows].copy()
        v_max = np.abs(first[1, rows])
        for ka in range(k0 + 1, k1 + 1, trajectory.PIECE_STEPS):
            pva = pva_at(ka, min(trajectory.PIECE_STEPS, k1 + 1 - ka))
            np.minimum(p_min, pva[0, rows].min(axis=1), out=p_min)
            np.maximum(p_max, pva[0, rows].max(axis=1), out=p_max)
            np.maximum(v_max, np.abs(pva[1, rows]).max(axis=1), out=v_max)
        last = pva[:, :, -1].copy()
        if (np.abs(last[0, self.absent_rows] - first[0, self.absent_rows]) > _EPS).any():
            axes_of(self.m, dict(zip(AXES, first[0].tolist())), dict(zip(AXES, last[0].tolist())),
                    f"the move at line {seg.line}")
        still = ((p_max - p_min) <= _EPS) & (v_max <= _EPS)
        self.edge = (k1, last)
        names, pmsm, coef = self.names, self.pmsm, self.coef

        def evaluate(lo: int, hi: int) -> "dict[str, trajectory.AxisTrajectory]":
            a, b = max(lo - 1, 0), min(hi + 1, m - 1)      # di/dt's neighbours
            out = np.empty((8, len(names), hi - lo + 1))
            ck.build_window(pva_at(k0 + a, b - a + 1), -a, m, lo, hi, first, still, coef, Ts, out)
            out.flags.writeable = False
            t = np.arange(lo, hi + 1, dtype=float) * Ts
            return TrajectoryBlock(names, pmsm, out, t).trajectories(0, hi - lo + 1)
        source = WindowSource(evaluate)
        return {name: WindowedTrajectory(name, m - 1, Ts, source, pmsm=d)
                for name, d in zip(names, pmsm)}

    def _absent_moves(self, seg, k0: int, k1: int, j: int) -> None:
        """Raise for segment ``seg`` (the ``j``-th of the last :meth:`_block`, samples ``k0..k1``),
        which moves an axis the machine has not: the error names the axis."""
        b0, pos = self.buf[0], self.buf[1][0]
        p_first = self.patched[0] if (j == 0 and self.patched is not None) else pos[:, k0 - b0]
        axes_of(self.m, dict(zip(AXES, p_first.tolist())),
                dict(zip(AXES, pos[:, k1 - b0].tolist())), f"the move at line {seg.line}")


def _poses(poses: list) -> np.ndarray:
    """``numpy.array(poses)`` of pose tuples (len(AXES) each), read as one flat run (numpy's
    nested-list conversion costs a microsecond per pose)."""
    return np.fromiter(itertools.chain.from_iterable(poses), dtype=float,
                       count=len(AXES) * len(poses)).reshape(len(poses), len(AXES))


def _limit_table(machine: Machine) -> np.ndarray:
    """The limits :func:`planner.controller_kernels.plan_lines` reads (``ck.L_*``): each axis of
    :data:`AXES` (``inf`` and absent where the machine has none), the controller's caps."""
    lim = np.zeros(ck.N_LIM)
    for k, axis in enumerate(_axis_table(machine)):
        lim[ck.L_SPEED + k] = math.inf if axis is None else axis.speed_mm_s
        lim[ck.L_ACCEL + k] = math.inf if axis is None else axis.accel_mm_s2
        lim[ck.L_HAS + k] = axis is not None
    c = machine.controller
    lim[ck.L_CVMAX] = math.inf if c.max_linear_velocity_mm_s is None else c.max_linear_velocity_mm_s
    lim[ck.L_CAMAX] = math.inf if c.max_linear_accel_mm_s2 is None else c.max_linear_accel_mm_s2
    lim[ck.L_SHARP_COS] = math.cos(SHARP_CORNER_RAD)
    return lim


def _evaluate_arrays(pf: np.ndarray, pi: np.ndarray, pv: np.ndarray, k_first: int, n: int,
                     Ts: float, rows: np.ndarray, others: np.ndarray) -> np.ndarray:
    """:func:`_evaluate` of lines and blend arcs held in :func:`plan_lines`'s arrays at the ``n``
    samples of the grid from ``k_first`` (3 × 6 × n: pose, velocity, acceleration), the pose rows
    ``rows`` evaluated (the rows ``others``, which no piece moves, at rest:
    :func:`planner.controller_kernels.sample_grid`)."""
    pva = np.empty((3, len(AXES), n))
    ck.sample_grid(k_first, Ts, pf, pi, pv, rows, others, pva)
    return pva


def _evaluate(prims: "list[_Prim]", t: np.ndarray) -> np.ndarray:
    """Pose, velocity and acceleration (3 × 6 × n) of the planned ``prims`` (in time order) at
    times ``t`` (increasing). A time between two pieces (a stop rounded to the servo cycle) or past
    the last one is at rest on the end of the piece before it; in a parabolic blend's overlap the
    machine is where both moves' progress takes it (LinuxCNC adds each cycle's displacement of
    both)."""
    n = t.size
    if not prims:
        return np.zeros((3, len(AXES), n))
    P = len(prims)
    cols = np.empty((9, P))
    cols.T[:] = [(p.t0, p.ta, p.tc, p.td, p.v_start, p.accel, p.vpk, p.length, p.v_end)
                 for p in prims]
    kind = np.array([LINE if p.kind == "line" else BLEND if p.kind == "blend" else ARC
                     for p in prims], dtype=np.int64)
    zero6 = np.zeros(len(AXES))
    p0 = np.array([p.p0 if p.p0 is not None else zero6 for p in prims])
    u = np.array([p.u if p.u is not None else zero6 for p in prims])
    e1 = np.array([p.e1 if p.e1 is not None else zero6 for p in prims])
    e2 = np.array([p.e2 if p.e2 is not None else zero6 for p in prims])
    radius = np.array([max(p.radius, 1e-300) for p in prims])
    pieces = (prims, cols, kind, p0, u, e1, e2, radius)
    k = np.clip(np.searchsorted(cols[0], t, side="right") - 1, 0, P - 1)
    pva = _sample(pieces, t, k)
    pos, vel, acc = pva
    for j, p in enumerate(prims[:-1]):
        if not p.parabolic:
            continue
        # the overlap: from the next piece's start (whose samples those are) to this one's end
        a, b = np.searchsorted(t, (prims[j + 1].t0, p.t0 + _dur(p)), side="left").tolist()
        if a < b:
            pj, vj, aj = _sample(pieces, t[a:b], np.full(b - a, j))
            pos[:, a:b] += pj - p.end_point()[:, None]
            vel[:, a:b] += vj
            acc[:, a:b] += aj
    return pva


def _sample(pieces: tuple, t: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Pose, velocity and acceleration (3 × 6 × n) at times ``t`` (increasing), each on piece
    ``k[i]`` of ``pieces`` (:func:`_evaluate`'s pieces and their columns)."""
    prims, cols, kind, p0, u, e1, e2, radius = pieces
    n = t.size
    # (every sample is written below: by the kernel on a line or blend, from its arc's geometry)
    pva = np.empty((3, len(AXES), n))
    pos, vel, acc = pva
    s, v, at = np.empty(n), np.empty(n), np.empty(n)
    sample_pieces(t, k, *cols, kind, p0, u, e1, e2, radius, pos, vel, acc, s, v, at)
    arcs = np.flatnonzero(kind == ARC)
    if arcs.size:
        # t increases, so each piece's samples are one run of k
        lo = np.searchsorted(k, arcs, side="left").tolist()
        hi = np.searchsorted(k, arcs, side="right").tolist()
        for j, a, b in zip(arcs.tolist(), lo, hi):
            if a == b:
                continue
            P_, d1, d2 = prims[j].arc.eval(s[a:b])
            vj = v[a:b]
            pos[:, a:b] = P_
            vel[:, a:b] = d1 * vj
            acc[:, a:b] = d2 * (vj * vj) + d1 * at[a:b]
    return pva


def _rotary(p: _Prim) -> bool:
    """A move of a rotary axis (LinuxCNC blends none, nor checks its tangency)."""
    u = p.u if p.kind == "line" else p.arc.lin if p.kind == "arc" else None
    return u is not None and (abs(u[3]) > 1e-12 or abs(u[4]) > 1e-12 or abs(u[5]) > 1e-12)


def _inscribed(machine: Machine, u1: np.ndarray, u2: np.ndarray, speed: bool = False) -> float:
    """``calculateInscribedDiameter``: the acceleration (``speed``: the speed) available in every
    direction of the plane of the two lines (the box of the axes' limits cut by that plane)."""
    x1, y1, z1 = float(u1[0]), float(u1[1]), float(u1[2])
    x2, y2, z2 = float(u2[0]), float(u2[1]), float(u2[2])
    b = (y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2)
    nb = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    limits = [machine_axis_limits(machine, machine.axes[name]) if name in machine.axes else None
              for name in AXES[:3]]
    bounds = [math.inf if lim is None else lim.speed_mm_s if speed else lim.accel_mm_s2
              for lim in limits]
    a = math.inf
    if nb <= 1e-12:
        a = min(bounds)
    else:
        b = (b[0] / nb, b[1] / nb, b[2] / nb)
        for k in range(3):
            # |e_k − b·b_k|: the length of axis k's unit vector projected into the plane
            scale = math.sqrt(max(1.0 - b[k] * b[k], 0.0))
            if scale > 1e-12:
                a = min(a, bounds[k] / scale)
    c = machine.controller.max_linear_velocity_mm_s if speed \
        else machine.controller.max_linear_accel_mm_s2
    return min(a, c) if c is not None else a


def _dur(p: _Prim) -> float:
    return p.ta + p.tc + p.td


def _speed(p: _Prim, tau: float) -> float:
    if tau < p.ta:
        return p.v_start + p.accel * tau
    if tau < p.ta + p.tc:
        return p.vpk
    return max(p.vpk - p.accel * (tau - p.ta - p.tc), p.v_end)


def _svsa(p: _Prim, tau: np.ndarray) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
    """Path length, speed and tangential acceleration of ``p`` at local times ``tau``."""
    a, v0, vpk = p.accel, p.v_start, p.vpk
    ta, tc = p.ta, p.tc
    s_a = v0 * ta + 0.5 * a * ta * ta
    k1, k2 = np.searchsorted(tau, (ta, ta + tc), side="left")
    s = np.empty_like(tau)
    v = np.empty_like(tau)
    acc = np.zeros_like(tau)
    x = tau[:k1]
    s[:k1] = v0 * x + 0.5 * a * x * x
    v[:k1] = v0 + a * x
    acc[:k1] = a
    x = tau[k1:k2] - ta
    s[k1:k2] = s_a + vpk * x
    v[k1:k2] = vpk
    x = np.minimum(tau[k2:] - ta - tc, p.td)
    s[k2:] = s_a + vpk * tc + vpk * x - 0.5 * a * x * x
    v[k2:] = vpk - a * x
    acc[k2:] = -a
    np.clip(s, 0.0, p.length, out=s)
    return s, v, acc


def _time_at(p: _Prim, s: float) -> float:
    """When ``p`` reaches path length ``s`` (closed form in its phase)."""
    a, v0, vpk = p.accel, p.v_start, p.vpk
    if s <= 0.0:
        return p.t0
    s_a = v0 * p.ta + 0.5 * a * p.ta * p.ta
    if s <= s_a:
        return p.t0 + (math.sqrt(max(v0 * v0 + 2 * a * s, 0.0)) - v0) / a
    s_c = s_a + vpk * p.tc
    if s <= s_c:
        return p.t0 + p.ta + (s - s_a) / vpk
    rest = s - s_c
    disc = max(vpk * vpk - 2 * a * rest, 0.0)
    return p.t0 + p.ta + p.tc + min((vpk - math.sqrt(disc)) / a, p.td)


# --- the stream ---------------------------------------------------------------------------------------

def conventional_stream(machine: Machine, motion: Iterable, *, batched: bool = True) -> Iterator:
    """``(segment, duration_s, {axis: AxisTrajectory}, starts_at_rest, ends_at_rest)`` for every
    segment of ``motion`` in order, as the machine's controller runs the program (module docstring).
    A blended segment's ``{axis: AxisTrajectory}`` is a read-only mapping onto the arrays built for
    its stretch of the path (:class:`planner.trajectory.BlockTrajectories`): its objects are made
    when first asked for.

    ``batched``: runs of straight G64 moves go through the compiled planner
    (:func:`planner.controller_kernels.plan_lines`, the same plan; a run of up to
    :data:`BATCH_SEGMENTS` feeds is read before its first segment comes out); ``False`` feeds every
    segment to the Python planner as it is read, the reference the tests compare it with.
    """
    if not machine.controller.blends:
        for seg in motion:
            duration, trajs = segment_trajectories(machine, seg)
            yield seg, duration, trajs, True, True
        return
    planner = _Lookahead(machine)
    if not batched or planner.grbl:
        for seg in motion:
            yield from planner.feed(seg)
        yield from planner.finish()
        return
    # a run of straight moves is read whole before it is planned; anything else is fed as it is
    # read, so the motion is read no further ahead of the output than by the per-segment planner
    # except within such runs (nothing in them but feeds and motionless blocks)
    run: list = []
    for seg in motion:
        if planner._batchable(seg) and (run or planner._batch_ready()):
            run.append(seg)
            if len(run) >= BATCH_SEGMENTS:
                yield from planner.feed_run(run)
                run = []
            continue
        if run:
            yield from planner.feed_run(run)
            run = []
        yield from planner.feed(seg)
    if run:
        yield from planner.feed_run(run)
    yield from planner.finish()
