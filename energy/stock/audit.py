"""The stock model inside an audit: options, the stock pass over the program, and the figures the
summary, the CSV and the report show.

The stock pass interprets the program once more (twice with ``--stock auto``; the interpreter is
fast; the pass is a pure
function of the program, the stock and the tools) before the audit's replanning, so that
``--replan-air-cuts`` can hand the air feeds whose whole box is clear of the stock to the replanner.
Its per-move figures are joined to the accounts by motion index afterwards.

Cutting energy: spindle power while cutting = the machine's air-cut spindle power + ``k · MRR``;
over a move that is ``k`` × its removed volume, the same in both versions (replanning changes no
cut). It is added to the total energy when a material is given.
"""

from __future__ import annotations

from energy.stock.errors import StockError

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from energy.stock.materials import Material
from energy.stock.removal import (AUTO_MARGIN_MM, DEFAULT_AIR_MARGIN_MM, DEFAULT_RESOLUTION_MM, StockBox,
                                  StockResult, auto_box, auto_box_and_clearance, stock_pass)
from energy.stock.tools import CuttingTool, ToolResolver, tool_comments
from energy.stock.zmap import HeightField

VERSIONS = ("original", "replanned")
MIN_AUTO_RESOLUTION_MM = 0.02


@dataclass(frozen=True, slots=True)
class StockOptions:
    """``stock``: a box or ``"auto"``; ``tool_table``: a LinuxCNC tool table (diameters);
    ``material``: for cutting energy (``None``: volumes and air only); ``replan_air_cuts``: plan air
    feeds with OT/OE like rapids (opt-in); ``resolution_mm`` ``None``: 0.25 mm, finer where the
    program's smallest known tool is small (an eighth of its diameter, at least 0.02 mm)."""
    stock: "StockBox | str"
    tool_table: "Path | None" = None
    material: "Material | None" = None
    resolution_mm: "float | None" = None
    air_margin_mm: float = DEFAULT_AIR_MARGIN_MM
    replan_air_cuts: bool = False
    default_tool: "CuttingTool | None" = None


def _source_lines(path_or_source) -> "list[str]":
    from gcode import Source
    src = path_or_source if isinstance(path_or_source, Source) else Source.from_path(path_or_source)
    return [text for _, text in src.numbered_texts()]


def run_stock_pass(path_or_source, options: StockOptions, *, dialect: str = "auto",
                   clearance_mm: "float | None" = None, settings=None, machine=None) -> StockResult:
    """Interpret the program and cut it out of the stock (see :func:`energy.stock.stock_pass`),
    streaming (``--stock auto`` reads the program once more first, for its clearance height and the
    box around its cuts below it; ``settings``: the interpreter's ``gcode.Settings``; ``machine``:
    a ``planner.Machine`` whose ``[tools.N]`` describe the tools that no tool table or comment
    does). Raises ``GCodeError`` for the program's mistakes and ``ValueError`` for a bad option."""
    from gcode import interpret, load_tool_table
    lines = _source_lines(path_or_source)
    table = None
    if options.tool_table is not None:
        table = {n: t.diameter_mm for n, t in load_tool_table(options.tool_table).items()
                 if t.diameter_mm > 0}
    comments = tool_comments(lines)
    own = {n: CuttingTool(t.diameter_mm, t.corner_radius_mm, t.flute_length_mm,
                          source=f"machine file T{n}")
           for n, t in (getattr(machine, "tools", None) or {}).items()}
    box = options.stock
    notes: "list[str]" = []
    if box == "auto":
        motion = interpret(path_or_source, dialect=dialect, settings=settings)
        tools = ToolResolver(table, comments, options.default_tool, own)
        if clearance_mm is None:
            box, _ = auto_box_and_clearance(motion, tools)
        else:
            box = auto_box(motion, clearance_mm, tools)
        if box is None:
            raise StockError("--stock auto: the program has no feed move below its clearance "
                             "height to put a stock around; give --stock X0,Y0,Z0,X1,Y1,Z1")
        notes.append(f"stock guessed from the program (--stock auto): the box around its cutting "
                     f"feeds plus the tool radius and {AUTO_MARGIN_MM:g} mm, top at Z{box.z1:g}")
    res = options.resolution_mm
    if res is None:
        sizes = ([c.tool.diameter_mm for c in comments] + list((table or {}).values())
                 + [t.diameter_mm for t in own.values()])
        res = min([DEFAULT_RESOLUTION_MM] + [max(MIN_AUTO_RESOLUTION_MM, d / 8) for d in sizes])
        fine = res
        res = _fitting_resolution(box, res)
        if res > fine:
            notes.append(
                f"resolution {res:.3g} mm, coarser than the {fine:g} mm the program's smallest "
                f"tool asks for, to keep the {box.x1 - box.x0:g} x {box.y1 - box.y0:g} mm stock "
                f"within {HeightField.MAX_CELLS:,} cells (--resolution MM sets it)")
    result = stock_pass(interpret(path_or_source, dialect=dialect, settings=settings),
                        box, ToolResolver(table, comments, options.default_tool, own),
                        resolution_mm=res, air_margin_mm=options.air_margin_mm,
                        replannable_air=options.replan_air_cuts)
    result.warnings[:0] = notes
    result.operation_names = _operation_names(lines)
    return result


def _fitting_resolution(box: StockBox, res_mm: float) -> float:
    """``res_mm``, or the finest resolution above it whose grid over ``box`` stays within
    ``HeightField.MAX_CELLS`` (an automatic resolution must not refuse the stock)."""
    import math
    def cells(r):
        return math.ceil((box.x1 - box.x0) / r - 1e-9) * math.ceil((box.y1 - box.y0) / r - 1e-9)
    if cells(res_mm) <= HeightField.MAX_CELLS:
        return res_mm
    r = math.sqrt((box.x1 - box.x0) * (box.y1 - box.y0) / HeightField.MAX_CELLS)
    while cells(r) > HeightField.MAX_CELLS:
        r *= 1.001
    return r


def _operation_names(lines: "list[str]") -> "tuple[list[int], list[str]]":
    """The comment-only lines of the program (line numbers, texts): operation names, as
    ``energy.diff`` splits operations."""
    from energy.comments import comment_lines
    return comment_lines((n, text, b"") for n, text in enumerate(lines, 1))


def _operation_of(line: int, names: "tuple[list[int], list[str]]") -> str:
    """The operation a move at ``line`` belongs to: the nearest operation comment before it."""
    import bisect
    numbers, texts = names
    k = bisect.bisect_right(numbers, line) - 1
    return texts[k] if k >= 0 else "(start)"


def per_segment(result: StockResult) -> pd.DataFrame:
    """``segment``, ``removed_mm3``, ``air`` (bool) per move, for the CSV."""
    import numpy as np
    return pd.DataFrame({"segment": np.frombuffer(result.index, dtype=np.int64),
                         "removed_mm3": np.frombuffer(result.removed_mm3, dtype=np.float64),
                         "air": np.frombuffer(result.air, dtype=np.int8).astype(bool)})


def stock_summary(result: StockResult, seg_table: pd.DataFrame, machine,
                  material: "Material | None") -> dict:
    """The ``"stock"`` block of the audit summary (see the README); ``seg_table`` is
    ``energy.accounts.segment_table`` of the audit's accounts."""
    box = result.box
    out: dict = {
        "modelled": result.modelled,
        "box_mm": list(box.as_tuple()),
        "auto": box.auto,
        "resolution_mm": result.resolution_mm,
        "air_margin_mm": result.air_margin_mm,
        "warnings": list(result.warnings),
        "tools": dict(result.tools),
    }
    if not result.modelled:
        out["why_not"] = result.why_not
        return out
    k = material.specific_energy_j_mm3 if material is not None else None
    out["material"] = material.name if material is not None else None
    out["specific_cutting_energy_j_mm3"] = k
    out["material_source"] = material.source if material is not None else None
    out["volume_removed_mm3"] = result.volume_removed_mm3
    out["stock_volume_mm3"] = box.volume_mm3
    names = getattr(result, "operation_names", None) or ([], [])
    figures: dict = {}
    for v in VERSIONS:
        g = seg_table[seg_table["version"] == v]
        feeds = g[g["kind"].isin(("feed", "arc")) & g["rapid_class"].isna()]
        air_mask = feeds["segment"].isin(result.air_segments)
        spin = feeds["spindle_on"].astype(bool)
        def energy(frame, on):
            return float(frame["input_energy_j"].sum() + machine.standby_power_w * frame["duration_s"].sum()
                         + machine.spindle_power_w * frame.loc[on.loc[frame.index], "duration_s"].sum())
        air = feeds[air_mask]
        figures[v] = {
            "feed_time_s": float(feeds["duration_s"].sum()),
            "air_feed_time_s": float(air["duration_s"].sum()),
            "feed_energy_j": energy(feeds, spin),
            "air_feed_energy_j": energy(air, spin),
            "air_feeds": int(air_mask.sum()),
        }
        # Air feeds replanned as rapids leave the feed table: count them as air all the same.
        replanned_air = g[g["segment"].isin(result.air_segments) & g["rapid_class"].notna()]
        figures[v]["air_feed_time_s"] += float(replanned_air["duration_s"].sum())
        figures[v]["feed_time_s"] += float(replanned_air["duration_s"].sum())
        e_air = energy(replanned_air, replanned_air["spindle_on"].astype(bool))
        figures[v]["air_feed_energy_j"] += e_air
        figures[v]["feed_energy_j"] += e_air
        figures[v]["air_feeds"] += int(len(replanned_air))
    for key in ("feed_time_s", "air_feed_time_s", "feed_energy_j", "air_feed_energy_j", "air_feeds"):
        out[key] = {v: figures[v][key] for v in VERSIONS}
    orig = figures["original"]
    out["air_feed_time_share_pct"] = (100.0 * orig["air_feed_time_s"] / orig["feed_time_s"]
                                      if orig["feed_time_s"] > 0 else 0.0)
    out["air_feed_energy_share_pct"] = (100.0 * orig["air_feed_energy_j"] / orig["feed_energy_j"]
                                        if orig["feed_energy_j"] > 0 else 0.0)
    out["replannable_air_feeds"] = len(result.replannable_air)
    orig_rows = seg_table[seg_table["version"] == "original"]
    out["replanned_air_feeds"] = int((orig_rows["segment"].isin(result.replannable_air)
                                      & orig_rows["replanned"].astype(bool)).sum())
    if k is not None:
        cutting = k * result.volume_removed_mm3
        out["cutting_energy_j"] = cutting
        out["specific_energy_j_mm3"] = None
        # Per tool and operation: k × the volume each removed.
        g = seg_table[seg_table["version"] == "original"][["segment", "tool"]]
        tool_of = dict(zip(g["segment"], g["tool"]))
        by_tool: dict = {}
        by_op: dict = {}
        for idx, line, vol in zip(result.index, result.line, result.removed_mm3):
            if vol <= 0.0:
                continue
            t = int(tool_of.get(idx, 0))
            by_tool[t] = by_tool.get(t, 0.0) + k * vol
            name = _operation_of(line, names)
            by_op[name] = by_op.get(name, 0.0) + k * vol
        out["cutting_energy_by_tool_j"] = dict(sorted(by_tool.items()))
        out["cutting_energy_by_operation_j"] = by_op
    return out


def add_cutting_energy(summary: dict, stock: dict) -> None:
    """Fold the cutting energy into the summary's totals (both versions; the same cut) and set the
    program's specific energy (total energy / volume removed, J/mm³)."""
    cutting = stock.get("cutting_energy_j")
    if cutting is None:
        return
    summary.setdefault("energy_by_category_j", {})["cutting"] = {v: cutting for v in VERSIONS}
    for v in VERSIONS:
        summary["total_energy_j"][v] += cutting
        summary["total_kwh"][v] = summary["total_energy_j"][v] / 3.6e6
    summary["cutting_energy_j"] = {v: cutting for v in VERSIONS}
    # ... and into each tool's energy, which holds all the energy spent while it is in use
    for tool, e in stock.get("cutting_energy_by_tool_j", {}).items():
        row = summary.get("by_tool", {}).get(tool)
        if row is not None:
            for v in VERSIONS:
                row["energy_j"][v] += e
    o, r = summary["total_energy_j"]["original"], summary["total_energy_j"]["replanned"]
    summary["savings_pct"] = (o - r) / o * 100.0 if o else 0.0
    vol = stock.get("volume_removed_mm3") or 0.0
    stock["specific_energy_j_mm3"] = (summary["total_energy_j"]["original"] / vol) if vol > 0 else None


def air_notes(result: StockResult) -> "dict[int, str]":
    """``{line: note}`` for the annotated program: the feed lines that cut air (several moves of
    one line are counted together)."""
    count: dict[int, int] = {}
    for idx, line, air in zip(result.index, result.line, result.air):
        if air:
            count[line] = count.get(line, 0) + 1
    return {line: ("air cut (stock model): removes nothing" + (f" ({n} moves)" if n > 1 else ""))
            for line, n in count.items()}
