"""Material removal over a program's canonical motion: which moves cut, how much, and which cut air.

``stock_pass(segments, stock, tools)`` walks the motion once, in program order, cutting every move
(rapids too: a rapid that removes material is a crash, reported) out of a :class:`HeightField`. It
keeps, per move, the removed volume and whether a feed move cut air — compact arrays indexed like
``planner.replan``'s segments (the position in the motion stream) — plus warnings a machinist can
act on. Memory is the height field plus 17 bytes per move.

A feed move (G1, G2/G3) is **air** when it removes nothing and its tool passes at least
``air_margin_mm + corner radius`` above the material under it everywhere along its path (the
margin covers what the height field cannot resolve and the CAM's stock-to-leave); a surface that
lies exactly on the tool's envelope (a repeated pass over its own cut) counts as passed. A move that
grazes the material by less than the margin is not air.

Removal is modelled for 3-axis milling only: a program that moves a rotary axis, or that looks like
a lathe program (XZ motion only, arcs in G18), gets ``modelled = False`` and the reason; no
volume is reported for it.
"""

from __future__ import annotations

from energy.lathe_signs import LatheSigns
from energy.stock.errors import StockError

import math
from array import array
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from energy.stock.tools import INCH_MM, CuttingTool, ToolResolver
from energy.stock.zmap import HeightField
from gcode.motion import PLANE_AXES, PLANE_NORMAL, Arc, Event, Feed, Rapid, ToolChange

DEFAULT_RESOLUTION_MM = 0.25
DEFAULT_AIR_MARGIN_MM = 1.0
AUTO_MARGIN_MM = 1.0
MAX_WARNINGS_PER_KIND = 10
MAX_AIR_KEPT = 4000          # air moves kept for the report's picture
_ROTARY = (3, 4, 5)


@dataclass(frozen=True, slots=True)
class StockBox:
    """The raw stock: ``x0 < x1``, ``y0 < y1``, ``z0 < z1`` in mm; ``auto`` when guessed."""
    x0: float
    y0: float
    z0: float
    x1: float
    y1: float
    z1: float
    auto: bool = False

    def as_tuple(self) -> "tuple[float, float, float, float, float, float]":
        return (self.x0, self.y0, self.z0, self.x1, self.y1, self.z1)

    @property
    def volume_mm3(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0) * (self.z1 - self.z0)


def parse_stock(text: str) -> "StockBox | str":
    """``"X0,Y0,Z0,X1,Y1,Z1"`` -> :class:`StockBox`; ``"auto"`` -> ``"auto"``. Raises
    ``ValueError`` saying what is accepted."""
    if text.strip().lower() == "auto":
        return "auto"
    parts = [p for p in text.replace(" ", "").split(",")]
    try:
        v = [float(p) for p in parts]
    except ValueError:
        v = []
    if len(v) != 6 or not all(math.isfinite(x) for x in v):
        raise StockError(f"--stock {text!r}: expected six numbers X0,Y0,Z0,X1,Y1,Z1 (mm) or 'auto'")
    x0, y0, z0, x1, y1, z1 = v
    if not (x1 > x0 and y1 > y0 and z1 > z0):
        raise StockError(f"--stock {text!r}: the second corner must be above the first on every axis "
                         f"(x1 > x0, y1 > y0, z1 > z0)")
    return StockBox(x0, y0, z0, x1, y1, z1)


@dataclass(slots=True)
class StockResult:
    """What the stock pass found. Per-move arrays are indexed by ``index`` (the motion position).

    ``air`` is 1 for feed moves that cut air, 0 otherwise (rapids 0). ``modelled`` is ``False``
    (with ``why_not``) when removal is not modelled for this program; then the arrays are empty."""
    box: StockBox
    resolution_mm: float
    air_margin_mm: float
    modelled: bool = True
    why_not: str = ""
    index: array = field(default_factory=lambda: array("q"))
    line: array = field(default_factory=lambda: array("q"))
    removed_mm3: array = field(default_factory=lambda: array("d"))
    air: array = field(default_factory=lambda: array("b"))
    volume_removed_mm3: float = 0.0
    warnings: "list[str]" = field(default_factory=list)
    tools: "dict[str, str]" = field(default_factory=dict)       # tool -> description used
    field_mm: "np.ndarray | None" = None                         # final heights (ny × nx)
    swept_pieces: int = 0
    air_segments: "set[int]" = field(default_factory=set)        # indices of air feeds
    replannable_air: "set[int]" = field(default_factory=set)     # ... whose box clears the stock
    air_moves: "list[tuple[float, float, float, float]]" = field(default_factory=list)  # XY, drawn
    operation_names: "tuple[list[int], list[str]]" = ([], [])   # comment-only lines (numbers, texts)

    def removed_by_index(self) -> "dict[int, float]":
        return dict(zip(self.index, self.removed_mm3))


class _FeedExtent:
    """What bounds an automatic stock, collected in one pass: the end points of the feed moves
    (x, y, z), the XY extremes of the arcs in G17 (with their start Z), and the largest tool reach.
    Compact arrays (48 bytes per feed), so the clearance height can be found in the same pass and
    applied afterwards."""

    def __init__(self, tools: ToolResolver):
        self.tools = tools
        self.ends = array("d")           # x, y, z per end point
        self.arcs = array("d")           # x, y, start z per arc extreme
        self.reach = 0.0
        self.tool = None

    def observe(self, s) -> None:
        if isinstance(s, ToolChange):
            self.tool = s.tool
            return
        if not isinstance(s, (Feed, Arc)):
            return
        self.ends.extend(s.start[:3] + s.end[:3])
        if isinstance(s, Arc):
            for point in arc_extremes(s):
                self.arcs.extend(point)
        self.reach = max(self.reach, self.tools.tool(self.tool, s.line).radius_mm)

    def box(self, clearance_mm: "float | None") -> "StockBox | None":
        ends = np.frombuffer(self.ends).reshape(-1, 3)
        arcs = np.frombuffer(self.arcs).reshape(-1, 3)
        if clearance_mm is not None:
            ends = ends[ends[:, 2] < clearance_mm - 1e-9]
            arcs = arcs[arcs[:, 2] < clearance_mm]
        if not len(ends):
            return None
        xy = np.concatenate([ends[:, :2], arcs[:, :2]])
        m = self.reach + AUTO_MARGIN_MM
        zmin, zmax = float(ends[:, 2].min()), float(ends[:, 2].max())
        top = 0.0 if zmin < 0.0 else zmax
        if top <= zmin:
            top = zmin + AUTO_MARGIN_MM
        (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
        return StockBox(float(x0) - m, float(y0) - m, zmin - AUTO_MARGIN_MM, float(x1) + m,
                        float(y1) + m, top, auto=True)


def auto_box(segments, clearance_mm: "float | None", tools: ToolResolver) -> "StockBox | None":
    """The box around the feed moves below the clearance height (tool reach plus
    ``AUTO_MARGIN_MM`` around the tool centres in XY; top at Z0 when the cuts go below zero — the
    CAM convention — else the highest cutting feed; bottom ``AUTO_MARGIN_MM`` under the deepest).
    ``None`` when the program has no such feed."""
    extent = _FeedExtent(tools)
    for s in segments:
        extent.observe(s)
    return extent.box(clearance_mm)


def auto_box_and_clearance(segments, tools: ToolResolver
                           ) -> "tuple[StockBox | None, float | None]":
    """:func:`auto_box` below the program's own clearance height
    (``planner.classify.program_clearance_mm``), both found in one pass; and that height."""
    from planner.classify import ClearanceTracker
    extent = _FeedExtent(tools)
    tracker = ClearanceTracker()
    for s in segments:
        tracker.observe(s)
        extent.observe(s)
    return extent.box(tracker.clearance_mm), tracker.clearance_mm


def arc_extremes(seg: Arc) -> "list[tuple[float, float, float]]":
    """The points (x, y, z mm) where an arc reaches an extreme of its plane's two axes: the
    circle's quadrant points that its sweep passes, not the whole circle (a long arc of a large
    radius would otherwise widen an automatic stock to the circle's size); along the plane's normal
    a helix is where it is at that angle."""
    i, j = PLANE_AXES[seg.plane]
    k = PLANE_NORMAL[seg.plane]
    ci, cj = seg.center[i], seg.center[j]
    r = seg.radius_mm
    sweep = seg.sweep_rad
    a0 = math.atan2(seg.start[j] - cj, seg.start[i] - ci)
    out = []
    for q in range(4):
        # how far along the sweep's direction quadrant angle q·90° lies from the start
        ahead = ((q * 0.5 * math.pi - a0) * (1.0 if sweep >= 0 else -1.0)) % (2.0 * math.pi)
        turns = 0.0
        while ahead + turns <= abs(sweep) + 1e-12:     # every pass of a helix over more turns
            p = [0.0, 0.0, 0.0]
            p[i] = ci + r * math.cos(q * 0.5 * math.pi)
            p[j] = cj + r * math.sin(q * 0.5 * math.pi)
            frac = (ahead + turns) / abs(sweep) if sweep else 0.0
            p[k] = seg.start[k] + (seg.end[k] - seg.start[k]) * frac
            out.append(tuple(p))
            turns += 2.0 * math.pi
    return out


def arc_points(seg: Arc, tol_mm: float) -> np.ndarray:
    """Tool-tip points along an arc (n × 3, mm), chords within ``tol_mm`` of the circle."""
    i, j = PLANE_AXES[seg.plane]
    k = PLANE_NORMAL[seg.plane]
    r = seg.radius_mm
    sweep = seg.sweep_rad
    if r <= tol_mm:
        n = 1
    else:
        step = 2.0 * math.acos(max(-1.0, 1.0 - tol_mm / r))
        n = max(1, int(math.ceil(abs(sweep) / step)))
    a0 = math.atan2(seg.start[j] - seg.center[j], seg.start[i] - seg.center[i])
    t = np.arange(n + 1, dtype=np.float64)       # np.linspace(0, 1, n + 1), without its overhead
    t *= 1.0 / n
    t[-1] = 1.0
    angle = a0 + sweep * t
    pts = np.empty((n + 1, 3))
    pts[:, i] = seg.center[i] + r * np.cos(angle)
    pts[:, j] = seg.center[j] + r * np.sin(angle)
    pts[:, k] = seg.start[k] + (seg.end[k] - seg.start[k]) * t
    pts[0] = seg.start[:3]
    pts[-1] = seg.end[:3]
    return pts


_KIND = {Rapid: 0, Feed: 1, Arc: 2}
CHUNK_MOVES = 16_384


class _Chunk:
    """Moves buffered for one :func:`energy.stock.zmap.sweep_moves` call (program order; memory
    bounded by ``CHUNK_MOVES``), and the bookkeeping of their results."""

    def __init__(self, hf: HeightField, result: "StockResult", box_check: bool):
        self.hf, self.result, self.box_check = hf, result, box_check
        self.warn = _Warnings()
        self._reset()

    def _reset(self):
        self.pts = array("d")
        self.first = array("q", [0])
        self.moves: "list[tuple[int, int, float, float, float]]" = []  # index, kind, R, rc, margin
        self.segs: list = []

    def add(self, seg, move: "tuple[int, int, float, float, float]",
            points: "np.ndarray | None" = None) -> None:
        """Buffer a move (``(index, kind, radius_mm, corner_mm, margin_mm)``) along ``points``
        (n × 3, mm), or along its straight start-end line."""
        if points is None:
            self.pts.extend(seg.start[:3] + seg.end[:3])
        else:
            self.pts.extend(points.ravel().tolist())
        self.first.append(len(self.pts) // 3)
        self.moves.append(move)
        self.segs.append(seg)
        if len(self.segs) >= CHUNK_MOVES:
            self.flush()

    def flush(self):
        if not self.moves:
            return
        moves = np.array(self.moves)
        idx = moves[:, 0].astype(np.int64)
        kind = moves[:, 1].astype(np.int8)
        margin = np.ascontiguousarray(moves[:, 4])
        check = (kind != 0) if self.box_check else np.zeros(len(kind), dtype=np.bool_)
        out, pieces = self.hf.sweep_moves(
            np.frombuffer(self.pts, dtype=np.float64).reshape(-1, 3),
            np.frombuffer(self.first, dtype=np.int64), np.ascontiguousarray(moves[:, 2]),
            np.ascontiguousarray(moves[:, 3]), margin, check)
        r = self.result
        r.swept_pieces += pieces
        removed = out[:, 0]
        air = (kind != 0) & (removed == 0.0) & (out[:, 1] >= margin)
        r.index.extend(idx.tolist())
        r.line.extend(s.line for s in self.segs)
        r.removed_mm3.extend(removed.tolist())
        r.air.extend(air.astype(np.int8).tolist())
        r.volume_removed_mm3 += float(removed.sum())
        r.air_segments.update(idx[air].tolist())
        if self.box_check:
            # clear with the same margin as the air rule, over the whole box the plan may use; a
            # feed that does not move (Fusion's repeated Z) takes no time: nothing to replan
            moves = np.array([tuple(s.start) != tuple(s.end) for s in self.segs], dtype=bool)
            r.replannable_air.update(idx[air & moves & (out[:, 3] >= margin - 1e-9)].tolist())
        for k in np.flatnonzero(air)[: max(0, MAX_AIR_KEPT - len(r.air_moves))]:
            s = self.segs[k]
            r.air_moves.append((s.start[0], s.start[1], s.end[0], s.end[1]))
        crash = ("a rapid (G0) cuts the guessed stock (--stock auto): a crash on a real machine "
                 "unless the real stock is smaller or already cut there (give it with --stock)"
                 if r.box.auto else "a rapid (G0) cuts the stock: a crash on a real machine")
        for k in np.flatnonzero((kind == 0) & (removed > 0.0)):
            self.warn.add("rapid", self.segs[k].line, crash)
        for k in np.flatnonzero(out[:, 2] < self.hf.box[2] - 1e-6):
            self.warn.add("floor", self.segs[k].line,
                          f"the tool goes below the stock's bottom (Z{self.hf.box[2]:g} mm)")
        self._reset()


class _Warnings:
    def __init__(self):
        self.lines: dict[str, list[int]] = {}
        self.text: dict[str, str] = {}

    def add(self, kind: str, line: int, text: str) -> None:
        got = self.lines.setdefault(kind, [])
        if not got:
            self.text[kind] = text
        got.append(line)

    def render(self) -> "list[str]":
        out = []
        for kind, lines in self.lines.items():
            if lines == [0]:
                out.append(self.text[kind])
                continue
            shown = ", ".join(str(n) for n in lines[:MAX_WARNINGS_PER_KIND])
            more = f" and {len(lines) - MAX_WARNINGS_PER_KIND} more" if len(lines) > MAX_WARNINGS_PER_KIND else ""
            out.append(f"{self.text[kind]} (line{'s' if len(lines) > 1 else ''} {shown}{more})")
        return out


def _inch_hint(box: StockBox, cut_lo: "tuple[float, ...]", cut_hi: "tuple[float, ...]") -> str:
    """When the feeds would cut the box read in inches (a user of an inch program gave its stock in
    the program's units), what to give instead; else empty."""
    scaled = [round(v * INCH_MM, 4) for v in box.as_tuple()]
    overlaps = all(scaled[k] < cut_hi[k] and cut_lo[k] < scaled[k + 3] for k in range(3))
    if not overlaps:
        return ""
    return (f"; it is in mm, and the cuts pass through it read in inches: "
            f"--stock {','.join(f'{v:g}' for v in scaled)}")


def stock_pass(segments: Iterable, box: StockBox, tools: ToolResolver, *,
               resolution_mm: float = DEFAULT_RESOLUTION_MM,
               air_margin_mm: float = DEFAULT_AIR_MARGIN_MM,
               keep_field: bool = True, replannable_air: bool = False) -> StockResult:
    """Cut the program's moves out of ``box``, streaming (any iterable, in program order); see
    the module docstring.

    ``replannable_air``: also find the air feeds whose tool tip's lowest point clears the material
    by the margin (``air_margin_mm`` + corner radius) anywhere in their box of end points widened by
    the tool radius plus the margin — a replanned path stays in that box (and at or above that
    height), so it passes the stock as an air cut does (``result.replannable_air``).
    """
    result = StockResult(box=box, resolution_mm=resolution_mm, air_margin_mm=air_margin_mm)
    lathe = LatheSigns()
    hf = HeightField(box.as_tuple(), resolution_mm)
    chunk = _Chunk(hf, result, replannable_air)
    tool_no = None
    tool: "CuttingTool | None" = None
    described = 0          # tool descriptions passed while no tool change has named a tool
    seen_tools: dict[str, str] = {}
    seen_shapes: dict[str, tuple] = {}
    tol = 0.25 * resolution_mm
    dx, dy = box.x1 - box.x0, box.y1 - box.y0
    # the feeds' end points' box, mm (scalars: this runs for every feed of the program)
    lo_x = lo_y = lo_z = math.inf
    hi_x = hi_y = hi_z = -math.inf
    for index, seg in enumerate(segments):
        if isinstance(seg, ToolChange):
            tools.at_tool_change(seg.tool, seg.line)
            tool_no = seg.tool
            tool = None
            continue
        kind = _KIND.get(type(seg))
        if kind is None:
            if isinstance(seg, Event):
                lathe.observe(seg)
            continue
        lathe.observe(seg)
        start, end = seg.start, seg.end
        if start[3] != end[3] or start[4] != end[4] or start[5] != end[5]:
            if any(abs(end[a] - start[a]) > 1e-9 for a in _ROTARY):
                result.modelled = False
                result.why_not = (f"line {seg.line} moves a rotary axis: material removal is "
                                  f"modelled for 3-axis milling only")
                result.index, result.removed_mm3, result.air = array("q"), array("d"), array("b")
                result.air_segments, result.replannable_air, result.air_moves = set(), set(), []
                return result
        if tool_no is None and tools.described_by(seg.line) != described:
            described = tools.described_by(seg.line)
            tool = None                # a new description (a FreeCAD operation's tool controller)
        if tool is None:
            tool = tools.tool(tool_no, seg.line)
            spec = (tool.radius_mm, tool.corner_radius_mm, air_margin_mm + tool.corner_radius_mm)
            name = f"T{tool_no}" if tool_no is not None else "T-"
            what = (f"{tool.diameter_mm:g} mm {tool.shape}"
                    + (f" r{tool.corner_radius_mm:g}" if tool.shape == "bull" else "")
                    + f" ({tool.source})")
            shape = (tool.diameter_mm, tool.corner_radius_mm)
            if seen_shapes.setdefault(name, shape) != shape:    # another tool without a number
                name = f"{name} {tool.diameter_mm:g} mm"
            if name not in seen_tools:
                seen_tools[name] = what
                if tool.diameter_mm > min(dx, dy):
                    chunk.warn.add(f"big{name}", seg.line,
                                   f"{name} ({tool.diameter_mm:g} mm) is wider than the stock "
                                   f"({dx:g} x {dy:g} mm)")
        chunk.add(seg, (index, kind) + spec, arc_points(seg, tol) if kind == 2 else None)
        if kind != 0:
            lo_x, hi_x = min(lo_x, start[0], end[0]), max(hi_x, start[0], end[0])
            lo_y, hi_y = min(lo_y, start[1], end[1]), max(hi_y, start[1], end[1])
            lo_z, hi_z = min(lo_z, start[2], end[2]), max(hi_z, start[2], end[2])
    chunk.flush()
    if lathe.is_lathe():
        return StockResult(box=box, resolution_mm=resolution_mm, air_margin_mm=air_margin_mm,
                           modelled=False,
                           why_not=lathe.why() + ": material removal is modelled for 3-axis milling only")
    warn = chunk.warn
    if result.volume_removed_mm3 == 0.0:
        warn.add("untouched", 0, "the program never touches the stock: check --stock "
                 "(the box is in the coordinates `offcut motion` prints)"
                 + _inch_hint(box, (lo_x, lo_y, lo_z), (hi_x, hi_y, hi_z)))
    result.warnings = tools.warnings + warn.render()
    result.tools = seen_tools
    if keep_field:
        result.field_mm = hf.h
    return result
