"""``offcut diff A B``: how two programs differ in motion, time and energy.

For two programs (before/after a CAM change, or the input and output of ``offcut optimize``):

- **Motion.** Each program's canonical motion (``gcode.interpret``) is split into *operations* --
  at every tool change and at every comment-only line that comes after some motion (CAM systems
  write one per operation: ``(Adaptive1)``, ``(T2 drill 8.5 mm)``) and whose text both programs
  have (a remark added on one side, or offcut's own notes, does not split anything). Operations are aligned by their
  (tool, name) with :mod:`difflib`, then the moves inside aligned operations are aligned over a
  normalised key of each move (kind, end point rounded to 1e-4 mm/deg, feed, arc centre/plane/
  direction/turns, dwell time, tool, spindle state). Inserted lines, renumbered N words, comments
  and changed formatting therefore do not make everything after them differ; only moves that really
  changed are reported, each with its line and text in both files.
- **Time and energy** (unless ``--no-energy``): both programs are audited on the same machine and
  their *original* versions compared (how the machine runs each program today): cycle time, energy
  by category and by tool, side by side with the difference.

Exit status (like ``diff``): 0 when the motion is identical, 1 when it differs, 2 on error.
"""

from __future__ import annotations

import bisect
import difflib
import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable

from energy.comments import comment_lines
from energy.segment_counts import MOVE_KINDS

KEY_DECIMALS = 4          # mm / deg: far below any machine's resolution, above float noise
MOTION_KINDS = ("rapid", "feed", "arc", "dwell", "tool_change", "spindle")
_OWN_NOTE = re.compile(r"offcut(:| \d)")      # offcut's annotations and header


@dataclass(slots=True)
class Move:
    """One move of a program, as the diff compares it."""
    kind: str
    line: int
    key: tuple
    end: "tuple | None" = None


@dataclass(slots=True)
class Operation:
    """A run of moves between tool changes / operation comments. Once diffed, ``diff_programs``
    drops its moves (:meth:`release`: a program's moves take ~0.6 kB each) and keeps what the
    outputs print of it (``counts``: its line range, items and moves)."""
    name: str
    tool: "int | None"
    moves: "list[Move]" = field(default_factory=list)
    counts: "tuple | None" = None      # ((first line, last line), items, moves) once released

    @property
    def key(self) -> tuple:
        return (self.tool, " ".join(self.name.lower().split()))

    @property
    def lines(self) -> tuple[int, int]:
        if self.counts is not None:
            return self.counts[0]
        if not self.moves:
            return (0, 0)
        return (min(m.line for m in self.moves), max(m.line for m in self.moves))

    @property
    def items(self) -> int:
        """Moves, dwells, tool and spindle changes."""
        return self.counts[1] if self.counts is not None else len(self.moves)

    @property
    def move_count(self) -> int:
        """Rapids, feeds and arcs (``energy.segment_counts.MOVE_KINDS``)."""
        if self.counts is not None:
            return self.counts[2]
        return sum(m.kind in MOVE_KINDS for m in self.moves)

    def release(self) -> None:
        """Drop the moves, keeping what the outputs print (the differences keep their own)."""
        self.counts = (self.lines, self.items, self.move_count)
        self.moves = []


@dataclass(slots=True)
class Difference:
    """Moves that differ: ``a`` (removed/changed, program A) and ``b`` (added/changed, B)."""
    change: str                      # "replace", "insert" (only in B), "delete" (only in A)
    op_a: "Operation | None"
    op_b: "Operation | None"
    a: "list[Move]"
    b: "list[Move]"


def _r(x: float) -> float:
    v = round(float(x), KEY_DECIMALS)
    return 0.0 if v == 0 else v          # -0.0 and 0.0 are the same position


def move_key(seg: Any) -> "tuple | None":
    """The normalised comparison key of a segment, or ``None`` if it is not motion."""
    kind = seg.kind
    if kind == "rapid":
        return ("rapid", tuple(_r(v) for v in seg.end))
    if kind == "feed":
        return ("feed", tuple(_r(v) for v in seg.end), _r(seg.feed_mm_min), seg.inverse_time)
    if kind == "arc":
        return ("arc", tuple(_r(v) for v in seg.end), tuple(_r(v) for v in seg.center),
                seg.plane, seg.clockwise, seg.turns, _r(seg.feed_mm_min))
    if kind == "dwell":
        return ("dwell", _r(seg.seconds))
    if kind == "tool_change":
        return ("tool_change", seg.tool)
    if kind == "spindle":
        return ("spindle", seg.direction, _r(seg.speed_rpm))
    return None


def operations(segments: Iterable[Any], comments: "tuple[list[int], list[str]]" = ([], [])) \
        -> "list[Operation]":
    """Split a motion stream into operations (see the module docstring)."""
    numbers, texts = comments
    ops = [Operation(name="(start)", tool=None)]
    tool: "int | None" = None
    last_line = 0
    for seg in segments:
        line = seg.line
        if line > last_line and numbers:
            lo = bisect.bisect_right(numbers, last_line)
            hi = bisect.bisect_left(numbers, line)
            if hi > lo:
                name = next((t for t in reversed(texts[lo:hi]) if t), texts[lo])  # nearest
                current = ops[-1]
                if _has_motion(current):
                    ops.append(Operation(name=name, tool=tool))
                else:
                    current.name = name
        if seg.kind == "tool_change":
            tool = seg.tool
            current = ops[-1]
            if _has_motion(current):
                ops.append(Operation(name=f"T{tool}", tool=tool))
            else:
                current.tool = tool
                if current.name == "(start)":
                    current.name = f"T{tool}"
        key = move_key(seg)
        if key is not None:
            ops[-1].moves.append(Move(kind=seg.kind, line=line, key=key,
                                      end=getattr(seg, "end", None)))
        last_line = max(last_line, line)
    return [op for op in ops if op.moves]


def _has_motion(op: Operation) -> bool:
    """An operation is under way once it moved (a tool change or spindle start alone is still its
    preamble, where the operation's comment may follow)."""
    return any(m.kind in ("rapid", "feed", "arc") for m in op.moves)


def diff_operations(ops_a: "list[Operation]", ops_b: "list[Operation]") -> "list[Difference]":
    """The moves that differ, aligned by operation and then by move key."""
    out: list[Difference] = []
    matcher = difflib.SequenceMatcher(None, [o.key for o in ops_a], [o.key for o in ops_b],
                                      autojunk=False)
    for tag, i1, i2, j1, j2 in matcher.get_opcodes():
        if tag == "equal":
            for oa, ob in zip(ops_a[i1:i2], ops_b[j1:j2]):
                out.extend(_diff_moves(oa, ob, oa.moves, ob.moves))
        elif tag == "replace":
            # operations renamed or re-tooled: align their moves all together
            moves_a = [m for o in ops_a[i1:i2] for m in o.moves]
            moves_b = [m for o in ops_b[j1:j2] for m in o.moves]
            out.extend(_diff_moves(ops_a[i1], ops_b[j1], moves_a, moves_b))
        elif tag == "delete":
            for oa in ops_a[i1:i2]:
                out.append(Difference("delete", oa, None, list(oa.moves), []))
        else:
            for ob in ops_b[j1:j2]:
                out.append(Difference("insert", None, ob, [], list(ob.moves)))
    return out


def _diff_moves(op_a, op_b, moves_a, moves_b) -> "list[Difference]":
    keys_a = [m.key for m in moves_a]
    keys_b = [m.key for m in moves_b]
    if keys_a == keys_b:
        return []
    out = []
    matcher = difflib.SequenceMatcher(None, keys_a, keys_b, autojunk=False)
    for tag, i1, i2, j1, j2 in matcher.get_opcodes():
        if tag != "equal":
            out.append(Difference(tag, op_a, op_b, moves_a[i1:i2], moves_b[j1:j2]))
    return out


# ---------------------------------------------------------------------------------------------
@dataclass(slots=True)
class ProgramDiff:
    """The result of :func:`diff_programs`."""
    a: str
    b: str
    ops_a: "list[Operation]"
    ops_b: "list[Operation]"
    differences: "list[Difference]"
    summary_a: "dict | None" = None
    summary_b: "dict | None" = None
    text_a: Any = None                   # line_no -> source text
    text_b: Any = None
    energy_error: "str | None" = None     # why time/energy could not be compared

    @property
    def identical(self) -> bool:
        return not self.differences

    @property
    def moves_changed(self) -> tuple[int, int]:
        return (sum(len(d.a) for d in self.differences), sum(len(d.b) for d in self.differences))


def _name(text: str) -> str:
    return " ".join(text.lower().split())


def shared_comments(a: "tuple[list[int], list[str]]", b: "tuple[list[int], list[str]]") \
        -> "tuple[tuple[list[int], list[str]], tuple[list[int], list[str]]]":
    """Keep only the comment lines whose text appears in both programs, and never offcut's own
    notes: a comment one side added (a remark, offcut's annotations) must not split an operation
    there and make its moves look different."""
    common = {_name(t) for t in a[1]} & {_name(t) for t in b[1]}

    def keep(c):
        pairs = [(n, t) for n, t in zip(*c)
                 if _name(t) in common and not _OWN_NOTE.match(_name(t))]
        return [n for n, _ in pairs], [t for _, t in pairs]
    return keep(a), keep(b)


def _program_ops(paths, dialect: str, settings=None):
    from gcode import interpret
    from gcode.source import Source
    sources = [Source.from_path(p) for p in paths]
    comments = shared_comments(*(comment_lines(s.lines()) for s in sources))
    return [(src, operations(interpret(src, dialect=dialect, settings=settings), c))
            for src, c in zip(sources, comments)]


def diff_programs(a, b, *, machine: Any = None, dialect: str = "auto", energy: bool = True,
                  replan_options: Any = None, settings: Any = None) -> ProgramDiff:
    """Diff two program files. ``machine`` is used for the energy comparison (``energy=False``
    skips the audits: motion only); ``settings`` are the interpreter's (``gcode.Settings``)."""
    if machine is not None:        # (its controller decides what --dialect auto defaults to)
        from energy.pipeline import machine_settings, resolve_machine
        machine = resolve_machine(machine)
        settings = machine_settings(settings, machine)
    (src_a, ops_a), (src_b, ops_b) = _program_ops((a, b), dialect, settings)
    result = ProgramDiff(a=str(a), b=str(b), ops_a=ops_a, ops_b=ops_b,
                         differences=diff_operations(ops_a, ops_b),
                         text_a=src_a.line_text, text_b=src_b.line_text)
    for op in (*ops_a, *ops_b):          # not held through the audits
        op.release()
    if energy:
        from energy.pipeline import audit
        from planner.errors import MachineError
        try:
            result.summary_a = audit(str(a), machine, dialect=dialect, settings=settings,
                                     replan_options=replan_options, keep_top=0,
                                     axis_accounts=False).summary
            result.summary_b = audit(str(b), machine, dialect=dialect, settings=settings,
                                     replan_options=replan_options, keep_top=0,
                                     axis_accounts=False).summary
        except MachineError as exc:
            # e.g. a 4-axis program on a 3-axis machine: the motion diff still stands
            result.summary_a = result.summary_b = None
            result.energy_error = str(exc)
    return result


# ---------------------------------------------------------------------------------------------
# views
VERSION = "original"        # compare how the machine runs each program today
TOTALS = (("cycle_time_s", "cycle time", "s"), ("axis_energy_j", "axis energy", "J"),
          ("standby_energy_j", "stand-by energy", "J"), ("spindle_energy_j", "spindle energy", "J"),
          ("total_energy_j", "total energy", "J"))


def _value(summary: "dict | None", key: str, sub: "str | None" = None) -> "float | None":
    if not summary:
        return None
    v = summary.get(key)
    if sub is not None and isinstance(v, dict):
        v = v.get(sub)
    if isinstance(v, dict):
        v = v.get(VERSION)
    return None if v is None else float(v)


def side_by_side(d: ProgramDiff) -> "list[dict]":
    """Rows ``{group, name, unit, a, b, diff}``: totals, energy by category, time/energy by tool."""
    rows = []
    for key, name, unit in TOTALS:
        rows.append(_row("total", name, unit, _value(d.summary_a, key), _value(d.summary_b, key)))
    cats_a = (d.summary_a or {}).get("energy_by_category_j") or {}
    cats_b = (d.summary_b or {}).get("energy_by_category_j") or {}
    for cat in list(dict.fromkeys([*cats_a, *cats_b])):
        rows.append(_row("category", cat, "J", _value(cats_a, cat), _value(cats_b, cat)))
    tools_a = (d.summary_a or {}).get("by_tool") or {}
    tools_b = (d.summary_b or {}).get("by_tool") or {}
    for tool in sorted(set(tools_a) | set(tools_b), key=lambda t: (str(type(t)), t)):
        ta, tb = tools_a.get(tool) or {}, tools_b.get(tool) or {}
        label = f"T{tool}" if tool not in (0, None, "0") else "no tool"
        rows.append(_row("tool", f"{label} time", "s", _value(ta, "time_s"),
                         _value(tb, "time_s")))
        rows.append(_row("tool", f"{label} energy", "J", _value(ta, "energy_j"),
                         _value(tb, "energy_j")))
    return rows


def _row(group, name, unit, a, b) -> dict:
    diff = None if (a is None or b is None) else b - a
    pct = None if (diff is None or not a) else diff / a * 100
    return {"group": group, "name": name, "unit": unit, "a": a, "b": b, "diff": diff,
            "diff_pct": pct}


def _move_json(m: Move, text) -> dict:
    out = {"line": m.line, "kind": m.kind, "text": _text(text, m.line)}
    if m.end is not None:
        out["end"] = dict(zip(("x", "y", "z", "a", "b", "c"), m.end))
    return out


def _text(text, line: int) -> str:
    try:
        return text(line) if text is not None else ""
    except (IndexError, KeyError, ValueError):
        return ""


def _moves(ops: "list[Operation]") -> int:
    """The moves of the operations, as every output counts them (``energy.segment_counts.MOVE_KINDS``)."""
    return sum(o.move_count for o in ops)


def _items(ops: "list[Operation]") -> int:
    return sum(o.items for o in ops)


def to_json(d: ProgramDiff) -> dict:
    """The ``--json`` document."""
    ca, cb = d.moves_changed
    return {
        "a": d.a, "b": d.b, "identical": d.identical,
        "version_compared": VERSION if d.summary_a is not None else None,
        "operations": {"a": len(d.ops_a), "b": len(d.ops_b)},
        "moves": {"a": _moves(d.ops_a), "b": _moves(d.ops_b)},
        "items": {"a": _items(d.ops_a), "b": _items(d.ops_b)},
        "moves_changed": {"a": ca, "b": cb},
        "side_by_side": side_by_side(d) if d.summary_a is not None else [],
        "energy_error": d.energy_error,
        "differences": [{
            "change": x.change,
            "operation_a": _op_json(x.op_a), "operation_b": _op_json(x.op_b),
            "a": [_move_json(m, d.text_a) for m in x.a],
            "b": [_move_json(m, d.text_b) for m in x.b]} for x in d.differences],
    }


def _op_json(op: "Operation | None") -> "dict | None":
    if op is None:
        return None
    first, last = op.lines
    return {"name": op.name, "tool": op.tool, "lines": [first, last]}


#: What each kind of difference is called in the text report's counts.
CHANGE_NAMES = {"replace": "replaced", "delete": "only in A", "insert": "only in B"}
#: Differences listed (with their moves) by the text report unless all are asked for.
FIRST_PLACES = 3


def format_text(d: ProgramDiff, *, max_moves: int = 5, places: "int | None" = FIRST_PLACES) -> str:
    """The human-readable report: the figures side by side, then the differing moves, counted per
    kind of change; the first ``places`` differences (None: all) with up to ``max_moves`` moves
    of each side."""
    from energy.terminal import clip
    out = [f"offcut diff  A: {d.a}", f"             B: {d.b}"]
    if d.energy_error:
        out.append(f"  (no time/energy comparison: {d.energy_error})")
    if d.summary_a is not None:
        out.append("")
        out.append(f"  {'':28s}{'A':>14s}{'B':>14s}{'B - A':>14s}{'':>9s}")
        group = None
        for row in side_by_side(d):
            if row["group"] != group:
                group = row["group"]
                if group != "total":
                    out.append(f"  {'by ' + group}:")
            name = f"{row['name']} ({row['unit']})"
            if group != "total":
                name = "  " + name
            pct = "" if row["diff_pct"] is None else f"{row['diff_pct']:+.1f} %"
            out.append(f"  {name:28s}{_fmt(row['a']):>14s}{_fmt(row['b']):>14s}"
                       f"{_fmt(row['diff'], signed=True):>14s}{pct:>9s}")
    out.append("")
    items_a, items_b = _items(d.ops_a), _items(d.ops_b)
    if d.identical:
        out.append(f"motion identical: {_moves(d.ops_a)} moves (rapids, feeds, arcs) and "
                   f"{items_a - _moves(d.ops_a)} dwells/tool/spindle changes in {len(d.ops_a)} "
                   f"operations")
        return "\n".join(out) + "\n"
    ca, cb = d.moves_changed
    counts = _change_counts(d.differences)
    out.append(f"motion differs: {len(d.differences)} places ({counts}); {ca} of {items_a} items "
               f"in A and {cb} of {items_b} in B (items: moves, dwells, tool and spindle changes)")
    shown = d.differences if places is None else d.differences[:places]
    for x in shown:
        op = x.op_a or x.op_b
        where_a = f"A lines {x.a[0].line}-{x.a[-1].line}" if x.a else "not in A"
        where_b = f"B lines {x.b[0].line}-{x.b[-1].line}" if x.b else "not in B"
        tool = f", tool {op.tool}" if op is not None and op.tool is not None else ""
        name = clip(op.name, 60) if op else "?"
        out.append(f"  {CHANGE_NAMES.get(x.change, x.change)} in operation '{name}'{tool}: "
                   f"{where_a}, {where_b}")
        for sign, moves, text, label in (("-", x.a, d.text_a, "A"), ("+", x.b, d.text_b, "B")):
            for m in moves[:max_moves]:
                out.append(f"    {sign} {label}:{m.line:<6d} {clip(_text(text, m.line), 70)}"
                           f"   [{m.kind}{_end_text(m)}]")
            if len(moves) > max_moves:
                out.append(f"    {sign} ... {len(moves) - max_moves} more")
    if len(shown) < len(d.differences):
        out.append(f"  ... {len(d.differences) - len(shown)} more places ("
                   f"{_change_counts(d.differences[len(shown):])}): --all lists every one")
    return "\n".join(out) + "\n"


def _change_counts(differences) -> str:
    """``2 replaced, 1 only in B``: how many of ``differences`` are of each kind of change."""
    kinds = Counter(x.change for x in differences)
    return ", ".join(f"{kinds[k]} {name}" for k, name in CHANGE_NAMES.items() if kinds[k])


def _end_text(m: Move) -> str:
    if m.end is None:
        return ""
    return " to " + ", ".join(f"{v:.3f}" for v in m.end[:3])


def _fmt(v: "float | None", signed: bool = False) -> str:
    if v is None:
        return "-"
    return f"{v:+.3f}" if signed else f"{v:.3f}"
