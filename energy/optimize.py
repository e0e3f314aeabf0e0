"""``offcut optimize``: tie an audit's results to the G-code emitter.

Two output modes (``gcode.emit`` does the text work; this module decides what to write):

- ``annotate`` (default): the program unchanged, every rapid line carrying a comment with its class,
  OT/OE roles, move time before -> after and the total energy saved with the axes' energy beside it
  (``energy.terminal.saving_text``; or why it was not replanned), and a header comment block with
  the program's totals.
- ``rewrite``: each replanned rapid replaced by ``G01`` moves whose points follow the planned OT/OE
  path (chord error from the planned, sampled path <= ``tolerance_mm``, rounding of the written
  coordinates included; the last point written with the original words, so it is exactly the
  commanded end point) and whose feeds give each piece the planned time. Afterwards the modal state is
  restored: ``G0`` again if a following line relies on the modal motion mode (a bare ``G0`` line,
  which rs274 reports as a zero-length traverse), and the previous ``F`` word. A controller that only
  knows G-code then executes an approximation of the plan; the timing is per piece, not per sample.

  Corners: the chord error takes half the tolerance; where a LinuxCNC program sets its own path
  mode, ``G64 P<half the tolerance>`` before the moves lets the controller blend their corners and
  the program's ``G61``/``G64 ...`` comes back after them. A controller in exact-stop mode stops at
  every G01 corner, and so does offcut's simulation of a machine whose ``[controller]`` is
  ``exact-stop`` (``thesis-dc``): there ``offcut diff`` of a program and its rewrite shows *more*
  time and axis energy for the rewritten rapids than the plan promises, and the rewrite's own audit
  says so. The rewrite pays off only on a controller that blends; ``annotate`` is the safe default.

  A rapid is only rewritten when that is certain to be safe; otherwise it stays as it is, and the
  annotation says why: the line must be a plain ``G0 X.. Y..`` (N word and comments allowed: other
  words on the line would change meaning or order), produce exactly one rapid, run in straight-line
  code (no subprograms/loops/parameters anywhere before it: text order must be execution order), in
  G94 feed mode and with cutter compensation off.

``optimize(...)`` runs ``energy.pipeline.audit`` with an ``on_segment`` callback that keeps, per
rapid, only what the output needs (numbers, and for rewrite the simplified point list), so memory
stays small for big programs.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from gcode.emit import (TextModal, TextStyle, detect_style, emit_lines, format_number,
                        simple_rapid_words, write_atomic)
from gcode.motion import AXES, LINEAR_AXES
from planner.replan import AIR_FEED, FAST_FEED
from energy.polyline import simplify_path
from energy.version import offcut_version

MODES = ("annotate", "rewrite")
DEFAULT_TOLERANCE_MM = 0.01
MM_PER_INCH = 25.4
#: Decimals of written coordinates: the rounding error (half a unit of the last digit) must stay a
#: small part of the chord tolerance.
DECIMALS = {False: 4, True: 5}        # mm, inch
#: The most the rounding of written coordinates can move a point: half a unit of the last digit on
#: each of up to six axes, for the coarser of the two (5 decimals of an inch = 1.27e-4 mm).
ROUNDING_ALLOWANCE_MM = math.sqrt(6) * 0.5e-5 * MM_PER_INCH


def chord_budget_mm(tolerance_mm: float) -> float:
    """The chord error allowed to the point selection: half the tolerance (the other half is the
    corner blending a controller may add, ``G64 P``), less the rounding of written coordinates."""
    return tolerance_mm / 2 - ROUNDING_ALLOWANCE_MM


#: The smallest usable --tolerance: the rounding alone must leave room for a chord error.
MIN_TOLERANCE_MM = 4 * ROUNDING_ALLOWANCE_MM


# ---------------------------------------------------------------------------------------------
# what we keep per rapid
@dataclass(slots=True)
class RapidRecord:
    """One rapid segment as the output needs it. Times in s, energies in J (sum over axes of the
    electrical input), positions in machine mm/deg."""
    index: int
    line: int
    origin: str
    rapid_class: "str | None"
    eligible: bool
    reason: str
    roles: "dict[str, str]" = field(default_factory=dict)
    reason_code: str = ""           # planner.errors.Reason of a rapid kept as G00 ("" unknown)
    reason_values: tuple = (None, None)    # (value, limit) it was judged by
    replanned: bool = False
    start: tuple = ()
    end: tuple = ()
    duration_s: "dict[str, float]" = field(default_factory=dict)
    energy_j: "dict[str, float]" = field(default_factory=dict)
    #: total energy saved (J): axis + stand-by + spindle, what the plan was kept for
    #: (``SegmentRecord.total_saving_j``); None when the audit did not give it
    total_saving_j: "float | None" = None
    path_mm: "np.ndarray | None" = None     # (k, 6) simplified planned points, machine frame
    path_t_s: "np.ndarray | None" = None    # (k,) planned time of each point, from 0


def chord_error(points: np.ndarray, polyline: np.ndarray) -> float:
    """Largest distance of any of ``points`` from the polyline through ``polyline`` (both (n, d)):
    the independent check of :func:`simplify_path` used by the tests."""
    worst = 0.0
    for p in points:
        best = math.inf
        for a, b in zip(polyline[:-1], polyline[1:]):
            ab = b - a
            denom = float(ab @ ab)
            u = 0.0 if denom == 0 else min(1.0, max(0.0, float((p - a) @ ab) / denom))
            best = min(best, float(np.linalg.norm(p - (a + u * ab))))
        worst = max(worst, best)
    return worst


def planned_points(plan: Any, start: tuple, end: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The planned tool path of a rapid as ``(t_s (n,), points (n, 6))`` in machine mm/deg.
    Axes without a trajectory stand still. Each axis trajectory is anchored at the rapid's start
    (whether the planner reports absolute or relative positions) and its last sample is the
    commanded end."""
    trajs = plan.trajectories
    some = next(iter(trajs.values()))
    t = np.asarray(some.t_s, dtype=float)
    pts = np.empty((len(t), len(AXES)))
    for k, axis in enumerate(AXES):
        tr = trajs.get(axis)
        if tr is None or len(tr.position_mm) != len(t):
            pts[:, k] = np.linspace(start[k], end[k], len(t)) if tr is not None else start[k]
            continue
        pos = np.asarray(tr.position_mm, dtype=float)
        pts[:, k] = pos - pos[0] + start[k]
    pts[-1] = end
    return t, pts


class _Collector:
    """The ``on_segment`` callback: records rapids (and, for rewrite, their simplified paths)."""

    def __init__(self, mode: str, tolerance_mm: float, chained: "Callable | None"):
        self.mode = mode
        self.tolerance_mm = tolerance_mm
        self.chained = chained
        self.rapids: dict[int, RapidRecord] = {}

    def __call__(self, version: str, planned: Any, t0_s: float, sims: dict, *,
                 piece: bool = False) -> None:
        if self.chained is not None:
            if piece:
                self.chained(version, planned, t0_s, sims, piece=True)
            else:
                self.chained(version, planned, t0_s, sims)
        if piece:              # a piece of a long segment: its own call follows
            return
        seg = planned.segment
        if seg.kind != "rapid" and planned.rapid_class is None:
            return
        rec = self.rapids.get(planned.index)
        if rec is None:
            plan = planned.plan
            rec = RapidRecord(index=planned.index, line=planned.line,
                              origin=getattr(seg, "origin", "g1" if seg.kind == "feed" else ""),
                              rapid_class=planned.rapid_class, eligible=bool(planned.eligible),
                              reason=planned.reason or "",
                              reason_code=str(getattr(planned, "reason_code", "") or ""),
                              reason_values=tuple(getattr(planned, "reason_values", (None, None))),
                              roles=dict(plan.roles) if plan is not None else {},
                              replanned=plan is not None, start=tuple(seg.start),
                              end=tuple(seg.end))
            if plan is not None and self.mode == "rewrite":
                t, pts = planned_points(plan, rec.start, rec.end)
                keep = simplify_path(pts, chord_budget_mm(self.tolerance_mm))
                rec.path_mm, rec.path_t_s = pts[keep], t[keep]
            self.rapids[planned.index] = rec
        duration = 0.0
        energy = 0.0
        for sim in sims.values():
            if len(sim.t_s):
                duration = max(duration, float(sim.t_s[-1]))
                energy += float(sim.energy_j[-1] - sim.energy_j[0])
        rec.duration_s[version] = duration
        rec.energy_j[version] = energy
        if all(hasattr(sim, "input_energy_j") for sim in sims.values()):
            # the figure of the accounts (their input energy summed over the axes as the
            # report's tables sum it: pandas' compensated sum)
            from energy.accounts import kahan_group_sums
            rec.energy_j[version] = float(kahan_group_sums(
                [0] * len(sims), [sim.input_energy_j for sim in sims.values()], 1)[0])


# ---------------------------------------------------------------------------------------------
# notes and header
def _roles_text(roles: dict) -> str:
    ot = [a for a, r in roles.items() if r == "OT"]
    oe = [a for a, r in roles.items() if r == "OE"]
    parts = []
    if ot:
        parts.append("OT " + ",".join(ot))
    if oe:
        parts.append("OE " + ",".join(oe))
    return " ".join(parts)


def _pair(values: dict, unit: str, digits: int) -> str:
    o = values.get("original", 0.0)
    r = values.get("replanned", o)
    return f"{o:.{digits}f} {unit} -> {r:.{digits}f} {unit}"


def _energy_text(records: "list[RapidRecord]", energy: dict) -> str:
    """The energy part of a note: the total saving with the axes' energy beside it
    (:func:`energy.terminal.saving_text`, as the summary and the report say it), or the axes'
    energy alone when the audit gave no total."""
    if any(r.total_saving_j is None for r in records):
        return _pair(energy, "J", 2)
    from energy.terminal import saving_text
    return saving_text(sum(r.total_saving_j for r in records), energy.get("original", 0.0),
                       energy.get("replanned", energy.get("original", 0.0)))


def rapid_note(records: "list[RapidRecord]") -> str:
    """The annotation of one line from its rapid records (a canned-cycle line has several)."""
    if len(records) == 1:
        rec = records[0]
        kind = rec.rapid_class or rec.origin or "rapid"
        times = _pair(rec.duration_s, "s", 3)
        if rec.replanned:
            return (f"offcut: {kind} {_roles_text(rec.roles)}, {times}, "
                    f"{_energy_text(records, rec.energy_j)}")
        reason = _kept_texts(records)[0][0] if rec.reason_code else rec.reason or "not replanned"
        # the summary's texts start with the class ("single-axis: ...") where they are its
        why = reason if reason.startswith(kind) else f"{kind} kept, {reason}"
        return (f"offcut: {why}, {rec.duration_s.get('original', 0.0):.3f} s, "
                f"{rec.energy_j.get('original', 0.0):.2f} J")
    total = {v: sum(r.duration_s.get(v, r.duration_s.get("original", 0.0)) for r in records)
             for v in ("original", "replanned")}
    energy = {v: sum(r.energy_j.get(v, r.energy_j.get("original", 0.0)) for r in records)
              for v in ("original", "replanned")}
    done = sum(r.replanned for r in records)
    kept = [r for r in records if not r.replanned]
    if all(r.reason_code for r in kept):
        reasons = _kept_texts(kept)
    else:
        reasons = Counter(r.reason for r in kept if r.reason).most_common()
    origin = next((r.origin for r in records if r.origin), "rapid")
    text = (f"offcut: {len(records)} rapids [{origin}], {done} replanned, "
            f"{_pair(total, 's', 3)}, "
            f"{_energy_text(records, energy) if done else _pair(energy, 'J', 2)}")
    if reasons:
        text += ", kept: " + ", ".join(f"{why} x{n}" for why, n in reasons[:2])
    return text


def _kept_texts(records: "list[RapidRecord]") -> "list[tuple[str, int]]":
    """(text, count) per reason of the kept ``records``, in the summary's words and order
    (``energy.accounts.ReasonGroups``: one source of the reason texts)."""
    from energy.accounts import ReasonGroups
    groups = ReasonGroups()
    for r in records:
        groups.add(r.reason_code, *r.reason_values)
    return [(g["text"], g["count"]) for g in groups.table(with_count=False)]


def _first_sentence(text: str, limit: int = 100) -> str:
    """The first sentence of a description, cut at a word boundary if it is still long."""
    from energy.terminal import clip
    head = re.split(r"(?<=[.;])\s", text.strip(), maxsplit=1)[0]
    return clip(head, limit, " ...")


def header_lines(summary: dict, machine: Any, mode: str, *, rewritten: int = 0,
                 tolerance_mm: float = DEFAULT_TOLERANCE_MM) -> list[str]:
    """The summary comment block written at the top of the output program."""
    def get(key, version, default=0.0):
        value = summary.get(key) or {}
        return float(value.get(version, default)) if isinstance(value, dict) else default

    name = getattr(machine, "name", str(machine))
    desc = (getattr(machine, "description", "") or "").strip().splitlines()
    from energy.terminal import saving_text
    lines = [f"offcut {offcut_version()} {mode}: each rapid notes its class, OT/OE roles, "
             f"time original -> replanned and the total energy it saves [axes, stand-by and "
             f"spindle over its time: what a plan is kept for] with the axes' energy beside it",
             f"machine {name}" + (f": {_first_sentence(desc[0])}" if desc else "")]
    lines.append(f"cycle time {get('cycle_time_s', 'original'):.2f} s -> "
                 f"{get('cycle_time_s', 'replanned'):.2f} s")
    total_o, total_r = get("total_energy_j", "original"), get("total_energy_j", "replanned")
    lines.append(f"total energy {total_o / 3.6e6:.5f} kWh -> {total_r / 3.6e6:.5f} kWh, "
                 + saving_text(total_o - total_r, get("axis_energy_j", "original"),
                               get("axis_energy_j", "replanned"), total_original_j=total_o))
    reasons = summary.get("not_replanned") or {}
    text = f"rapids {summary.get('rapids', 0)}, replanned {summary.get('replanned_rapids', 0)}"
    if reasons:
        text += "; kept: " + ", ".join(f"{code} x{n}" for code, n in reasons.items())
    lines.append(text)
    if mode == "rewrite":
        lines.append(f"rewrite: {rewritten} replanned rapids written as G01 moves within "
                     f"{tolerance_mm:g} mm of the plan [half chord, half G64 P blending where the "
                     f"program sets a path mode], modal G0, F and path mode restored after each")
    return lines


# ---------------------------------------------------------------------------------------------
# rewrite
_MOTION_CODE = re.compile(
    r"(?i)G\s*0*(?:0|1|2|3|33(?:\.1)?|38\.[2-5]|73|76|8[0-9])(?![\d.])")
_AXIS_WORD = re.compile(r"(?i)[XYZABCUVW]\s*[-+.\d\[#]")
_COMMENT = re.compile(r"\([^)]*\)|;.*$")


@dataclass(slots=True)
class RewriteBlock:
    """The replacement of one rapid line (program units), before the modal-restore decision."""
    lines: "list[str]"
    restore_f: "str | None"
    moves: int
    restore_path: "str | None" = None      # the path-control mode to put back after the moves


def rewrite_block(rec: RapidRecord, words, modal: TextModal, style: TextStyle, *,
                  blend_mm: "float | None" = None) -> "RewriteBlock | str":
    """G01 lines for a replanned rapid, or the reason it cannot be rewritten (a str).
    ``blend_mm``: write ``G64 P..`` (LinuxCNC blending within that distance, mm) before the
    moves and put the program's own path-control mode back after them."""
    if not modal.straight_line:
        return "rewrite needs straight-line code (subprograms, loops or parameters before it)"
    if modal.feed_mode != "G94":
        return f"rewrite needs G94 feed mode, program is in {modal.feed_mode}"
    if modal.cutter_comp:
        return "rewrite refused under cutter compensation"
    if rec.path_mm is None or len(rec.path_mm) < 2:
        return "no planned path to write"
    inch = modal.inch
    decimals = DECIMALS[inch]
    scale = {a: (MM_PER_INCH if inch and a in LINEAR_AXES else 1.0) for a in AXES}
    moving = [k for k, a in enumerate(AXES) if abs(rec.end[k] - rec.start[k]) > 1e-9]
    for k in moving:
        if AXES[k].upper() not in words.axes:
            return f"axis {AXES[k].upper()} moves without a word on the line"
    ticks = 10 ** decimals
    if modal.incremental:
        for k in moving:
            written = float(words.axes[AXES[k].upper()]) * scale[AXES[k]]
            if abs(written - (rec.end[k] - rec.start[k])) > 1e-6 * max(1.0, abs(written)):
                return "incremental words do not match the rapid"
    else:
        offset = {k: rec.end[k] - float(words.axes[AXES[k].upper()]) * scale[AXES[k]]
                  for k in moving}
    pts, t = rec.path_mm, rec.path_t_s
    lines: list[str] = []
    prev_ticks = {k: 0 for k in moving}
    prev_pt = pts[0]
    prev_t = t[0]
    linear = [k for k in moving if AXES[k] in LINEAR_AXES]
    for i in range(1, len(pts)):
        last = i == len(pts) - 1
        dt = float(t[i] - prev_t)
        delta = pts[i] - prev_pt
        use = linear or moving
        length = math.sqrt(sum((delta[k] / scale[AXES[k]]) ** 2 for k in use))
        if dt <= 0 or (length == 0 and not last):
            continue
        feed = length / dt * 60.0 if length > 0 else 0.0
        feed_text = format_number(max(feed, 10 ** -(1 + inch)), 1 + inch)
        parts = ["G1"]
        if last:
            parts += [f"{a}{v}" for a, v in words.axes.items()]
        else:
            for k in moving:
                letter = AXES[k].upper()
                if modal.incremental:
                    cum = round((pts[i][k] - rec.start[k]) / scale[AXES[k]] * ticks)
                    parts.append(f"{letter}{format_number((cum - prev_ticks[k]) / ticks, decimals)}")
                    prev_ticks[k] = cum
                else:
                    value = (pts[i][k] - offset[k]) / scale[AXES[k]]
                    parts.append(f"{letter}{format_number(value, decimals)}")
        if modal.incremental and last:
            # the increments written so far plus the last one must add up to the original word
            parts = ["G1"]
            for a, v in words.axes.items():
                k = AXES.index(a.lower())
                if k in moving:
                    total = round(float(v) * ticks)
                    parts.append(f"{a}{format_number((total - prev_ticks[k]) / ticks, decimals)}")
                else:
                    parts.append(f"{a}{v}")
        parts.append(f"F{feed_text}")
        lines.append(" ".join(parts))
        prev_pt, prev_t = pts[i], t[i]
    if not lines:
        return "planned path has no length"
    head = [words.n] if words.n else []
    moves = len(lines)
    lines[0] = " ".join(head + [lines[0]] + words.comments)
    restore_path = None
    if blend_mm is not None and modal.path_mode is not None:
        # blend the G01 corners (no stop at each) within the other half of the tolerance
        # rounded down: the blend must stay within its half of the tolerance
        p = math.floor(blend_mm / (MM_PER_INCH if inch else 1.0) * ticks) / ticks
        lines.insert(0, f"G64 P{format_number(p, decimals)}")
        if words.n:
            lines[0] = f"{words.n} {lines[0]}"
            lines[1] = lines[1][len(words.n) + 1:]
        restore_path = modal.path_mode
    return RewriteBlock(lines=lines, restore_f=modal.last_f, moves=moves,
                        restore_path=restore_path)


#: The classes of feed moves that the audit ran as rapids (``--fast-feed``, ``--replan-air-cuts``):
#: their lines are G1/G2/G3, not G0, so a rewrite leaves them as they are.
FEED_CLASSES = (FAST_FEED, AIR_FEED)


def plan_rewrites(lines: Iterable[tuple[int, str, bytes]], rapids: "dict[int, list[RapidRecord]]",
                  style: TextStyle, *, blend_mm: "float | None" = None) \
        -> "tuple[dict[int, list[str]], dict[int, str], dict[int, int]]":
    """One pass over the source: ``({line: replacement lines}, {line: reason not rewritten},
    {line: number of G01 moves})`` for the lines whose only rapid was replanned."""
    replacements: dict[int, list[str]] = {}
    refused: dict[int, str] = {}
    moves: dict[int, int] = {}
    modal = TextModal()
    awaiting: "int | None" = None          # a replaced line whose G0 restore is undecided
    for line_no, text, _ in lines:
        records = rapids.get(line_no)
        block: "RewriteBlock | str | None" = None
        if records and any(r.replanned for r in records):
            words = simple_rapid_words(text)
            if len(records) != 1:
                block = "line makes several rapids"
            elif records[0].rapid_class in FEED_CLASSES:
                block = ("a feed run as a rapid (--fast-feed, --replan-air-cuts): the rewrite "
                         "writes G0 lines only")
            elif records[0].origin not in ("g0", ""):
                block = f"{records[0].origin} rapid is not a plain G0"
            elif words is None:
                block = "line has words that must stay with the rapid"
            elif not (words.has_g0 or modal.motion == "G0"):
                block = "modal motion is not G0"
            else:
                if words.prefix:
                    # the words that act before the motion take effect first, on their own line
                    modal.update(" ".join(words.prefix))
                block = rewrite_block(records[0], words, modal, style, blend_mm=blend_mm)
                if isinstance(block, RewriteBlock) and words.prefix:
                    head = [words.n] if words.n else []
                    first = block.lines[0]
                    if words.n and first.startswith(words.n + " "):
                        first = first[len(words.n) + 1:]
                    block.lines[0] = first
                    block.lines.insert(0, " ".join(head + words.prefix))
        body = _COMMENT.sub(" ", text)
        if awaiting is not None and (isinstance(block, RewriteBlock) or _MOTION_CODE.search(body)):
            awaiting = None                # the next motion line sets its own mode
        elif awaiting is not None and _AXIS_WORD.search(body):
            replacements[awaiting].insert(-1, "G0")   # the next move relies on modal G0
            awaiting = None
        modal.update(text)
        if isinstance(block, RewriteBlock):
            restore = [f"F{block.restore_f}"] if block.restore_f else []
            if block.restore_path:
                restore.append(block.restore_path)
            moves[line_no] = block.moves
            replacements[line_no] = block.lines + [" ".join(restore)] if restore else \
                block.lines + [""]
            awaiting = line_no
            modal.motion = "G0"            # what the restored program means from here on
        elif isinstance(block, str):
            refused[line_no] = block
    # tidy: the restore line is "G0", "G0 F..", "F.." or nothing
    for line_no, new in replacements.items():
        if len(new) >= 2 and new[-2] == "G0":
            tail = new.pop()
            new[-1] = ("G0 " + tail).strip()
        if new and new[-1] == "":
            new.pop()
    return replacements, refused, moves


# ---------------------------------------------------------------------------------------------
@dataclass(slots=True)
class OptimizeResult:
    """What ``optimize`` did: the audit, where it wrote, and per-line decisions."""
    audit: Any
    output: "Path | None"
    mode: str
    rapids: "list[RapidRecord]"
    notes: "dict[int, str]"
    rewritten: "dict[int, int]" = field(default_factory=dict)     # line -> number of G01 moves
    not_rewritten: "dict[int, str]" = field(default_factory=dict)  # line -> reason
    written_summary: "dict | None" = None    # the written program's own audit (rewrite), see below


def written_program_summary(output: "str | os.PathLike", machine: Any, *, dialect: str = "auto",
                            audit: "Callable | None" = None, settings: Any = None) -> dict:
    """The summary of the written program's own audit, not replanned: how the chosen controller
    model moves the G01s a rewrite wrote (its ``"original"`` figures); ``settings``: the
    interpreter's ``gcode.Settings``, as for the input."""
    from planner.replan import ReplanOptions
    extra = {"settings": settings} if settings is not None else {}
    if audit is None:
        from energy.pipeline import audit
        extra["axis_accounts"] = False
    return audit(str(output), machine, dialect=dialect, replan_options=ReplanOptions(plan=False),
                 keep_top=0, **extra).summary


def rewrite_verdict(summary: dict, written: dict) -> "list[str]":
    """Lines that set the plan's figures beside the written program's own (both against the input
    as the machine runs it today), and say plainly when the rewrite is worse on this controller
    model."""
    def pair(s, key, version):
        return float((s.get(key) or {}).get(version, 0.0))

    t_o, t_p = pair(summary, "cycle_time_s", "original"), pair(summary, "cycle_time_s", "replanned")
    e_o, e_p = pair(summary, "total_energy_j", "original"), pair(summary, "total_energy_j", "replanned")
    a_o = pair(summary, "axis_energy_j", "original")
    t_w, e_w = pair(written, "cycle_time_s", "original"), pair(written, "total_energy_j", "original")
    a_w = pair(written, "axis_energy_j", "original")

    def pct(o, r):
        return (r - o) / o * 100.0 if o else 0.0

    lines = [f"plan:            {t_o:.2f} s -> {t_p:.2f} s, total energy {pct(e_o, e_p):+.2f} %",
             f"written program: {t_o:.2f} s -> {t_w:.2f} s, total energy {pct(e_o, e_w):+.2f} %, "
             f"axis {pct(a_o, a_w):+.1f} % (simulated as written)"]
    if e_w > e_o or t_w > t_o:
        lines.append("the rewrite is WORSE than the original on this controller model; "
                     "keep --mode annotate unless the controller blends G01 corners")
    return lines


def same_file(a: "str | os.PathLike", b: "str | os.PathLike") -> bool:
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return pa.resolve() == pb.resolve()


def optimize(source: Any, output: "str | os.PathLike | None", machine: Any, *,
             mode: str = "annotate", tolerance_mm: float = DEFAULT_TOLERANCE_MM,
             dialect: str = "auto", replan_options: Any = None, in_place: bool = False,
             on_segment: "Callable | None" = None, progress: "Callable | None" = None,
             audit: "Callable | None" = None, stock: Any = None,
             settings: Any = None, check_written: "bool | None" = None) -> OptimizeResult:
    """Audit ``source`` (a path or ``gcode.source.Source``) on ``machine`` and write the annotated
    or rewritten program to ``output`` (atomically; ``None`` = do not write). ``on_segment`` is
    passed on to the audit (the MCAP logger). ``audit`` replaces ``energy.pipeline.audit`` (tests).
    ``stock``: ``energy.stock.audit.StockOptions``; the feed lines that cut air are then marked.
    ``check_written`` (default: with the real audit): a rewrite's output is audited again as
    written (``OptimizeResult.written_summary``, :func:`rewrite_verdict`).
    Raises ``ValueError`` for a bad mode/tolerance or when ``output`` is the input without
    ``in_place``. ``settings``: the interpreter's ``gcode.Settings`` (None: its defaults)."""
    from gcode.source import Source

    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r} (annotate or rewrite)")
    if not (tolerance_mm > MIN_TOLERANCE_MM):
        raise ValueError(f"tolerance {tolerance_mm} mm is too small: it must be more than "
                         f"{MIN_TOLERANCE_MM:.4f} mm (the rounding of written coordinates)")
    src = source if isinstance(source, Source) else Source.from_path(source)
    if output is not None and not isinstance(source, Source) and same_file(source, output) \
            and not in_place:
        raise ValueError(f"{output}: output is the input program; pass --in-place to overwrite it")
    real_audit = audit is None
    if check_written is None:
        check_written = real_audit
    if audit is None:
        from energy.pipeline import audit
    collector = _Collector(mode, tolerance_mm, on_segment)
    # a path goes to the audit as a path: it names the file in the summary and sizes the progress
    extra = {"stock": stock} if stock is not None else {}
    if settings is not None:
        extra["settings"] = settings
    if real_audit:          # no per-axis accounts nor the top rapids' arrays needed here
        extra["axis_accounts"] = False
        extra["keep_top"] = 0
    result = audit(src if isinstance(source, Source) else str(source), machine, dialect=dialect,
                   replan_options=replan_options,
                   on_segment=collector, progress=progress, **extra)
    audited_machine = getattr(result, "machine", machine)
    for seg in getattr(result, "segments", None) or []:
        rec = collector.rapids.get(seg.index)
        if rec is not None and hasattr(seg, "total_saving_j"):
            # the audit's own figure (the one its plan decision and its ranking use)
            rec.total_saving_j = seg.total_saving_j(audited_machine)
        # rapids that were never simulated (zero length, zero time) still get their note
        if getattr(seg, "rapid_class", None) is not None and seg.index not in collector.rapids:
            collector.rapids[seg.index] = RapidRecord(
                index=seg.index, line=seg.line, origin="", rapid_class=seg.rapid_class,
                eligible=bool(seg.eligible), reason=seg.reason or "",
                reason_code=str(getattr(seg, "reason_code", "") or ""),
                duration_s={"original": seg.duration_original_s,
                            "replanned": seg.duration_replanned_s},
                energy_j={"original": getattr(seg, "energy_original_j", 0.0),
                          "replanned": getattr(seg, "energy_replanned_j", 0.0)})
    by_line: dict[int, list[RapidRecord]] = {}
    for rec in sorted(collector.rapids.values(), key=lambda r: r.index):
        by_line.setdefault(rec.line, []).append(rec)
    dialect_used = (str(getattr(result, "dialect", dialect) or dialect).split() or ["auto"])[0]
    style = detect_style(src.lines(), dialect=dialect_used)
    replacements: dict[int, list[str]] = {}
    refused: dict[int, str] = {}
    moves: dict[int, int] = {}
    if mode == "rewrite":
        # LinuxCNC blends G01 corners within G64 P; other controllers' continuous modes have no
        # tolerance word, so there the moves keep the program's own path-control mode
        blend = tolerance_mm / 2 if dialect_used in ("linuxcnc", "auto") else None
        replacements, refused, moves = plan_rewrites(src.lines(), by_line, style, blend_mm=blend)
    notes = {}
    for line, recs in by_line.items():
        note = rapid_note(recs)
        if line in refused:
            kept = "as programmed" if any(r.rapid_class in FEED_CLASSES for r in recs) else "as G0"
            note += f"; kept {kept}: {refused[line]}"
        notes[line] = note
    stock_result = getattr(result, "stock", None)
    if stock_result is not None and stock_result.modelled:
        from energy.stock.audit import air_notes
        for line, note in air_notes(stock_result).items():
            notes[line] = f"{notes[line]}; {note}" if line in notes else note
    for line, new in replacements.items():
        # the note of a replaced line goes on its own line, before the G01 moves
        new.insert(0, _comment_line(notes.pop(line) + f"; G0 replaced by "
                                    f"{moves[line]} G01 moves",
                                    style))
    header = header_lines(getattr(result, "summary", {}) or {}, getattr(result, "machine", machine),
                          mode,
                          rewritten=len(replacements), tolerance_mm=tolerance_mm)
    written = None
    if output is not None:
        chunks = (raw for raw, _ in emit_lines(src.lines(), notes=notes,
                                               replacements=replacements, header=header,
                                               style=style))
        write_atomic(output, chunks)
        written = Path(output)
    for rec in collector.rapids.values():
        rec.path_mm = rec.path_t_s = None          # the points are in the file now
    written_summary = None
    if written is not None and mode == "rewrite" and moves and check_written:
        written_summary = written_program_summary(written, getattr(result, "machine", machine),
                                                  dialect=dialect, audit=audit,
                                                  settings=settings)
    return OptimizeResult(audit=result, output=written, mode=mode,
                          rapids=sorted(collector.rapids.values(), key=lambda r: r.index),
                          notes=notes,
                          rewritten=moves,
                          not_rewritten=refused, written_summary=written_summary)


def _comment_line(note: str, style: TextStyle) -> str:
    from gcode.emit import comment_text
    return comment_text(note, style, limit=style.max_line_chars)
