"""``offcut motion FILE``: print a program's canonical motion, one segment per line.

The motion is what every later stage works from (machine coordinates in mm, inch programs
converted, canned cycles and subprograms expanded), so this is the command to check how offcut
read a program. ``--json`` prints one JSON object per line (``kind``, ``line``, ``start``/``end`` as
``{"x":..,"y":..,"z":..}`` in mm, ``feed_mm_min``, and for arcs ``center``, ``plane``,
``clockwise``, ``turns``). Bad input: every error found is printed (``file:line:col: message``, the
line, a caret) and the exit status is 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from itertools import islice
from math import copysign
from pathlib import Path

from gcode import GCodeError, GCodeErrors, interpret
from gcode.motion import AXES, Arc, Event, Feed, FeedRate, MoveRun, Rapid, segment_dict
from energy.cli import add_interpreter_options, interpreter_settings


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "motion", help="print the canonical motion of a program (one segment per line)",
        description="Interpret FILE as a controller would and print its canonical motion: rapids, "
                    "feeds, arcs, dwells, tool/spindle/coolant changes and events, in machine "
                    "coordinates (mm). Exit status 2 with every error listed on bad input.")
    p.add_argument("file", metavar="FILE", type=Path, help="NC program (G-code)")
    add_interpreter_options(p, machine=False)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.set_defaults(func=run)
    return p


#: Segments read, formatted and written to stdout at once (a chunk: one write, and no Python
#: code of this loop per segment). A MoveRun counts as one: 256 of them are ~3000 lines, ~1 MB of
#: JSON (4096 made 10 MB chunks: 30 % more peak memory, no faster).
CHUNK_LINES = 256


def run(args) -> int:
    settings = interpreter_settings(args)
    out = sys.stdout
    write = out.write
    line_of = JsonLines() if args.json else text_line
    errors: list[GCodeError] = []
    chunk: list = []
    try:
        motion = interpret(args.file, dialect=args.dialect, settings=settings, errors="collect",
                           move_runs=True)
        for seg in islice(motion, 1):      # interpret's first segment: the dialect event
            if seg.__class__ is Event and seg.code == "dialect":
                print(f"dialect: {seg.detail}", file=sys.stderr)
                if not args.json:
                    continue
            chunk.append(seg)
        while True:
            # (extend keeps the segments read before an error: they are written below)
            chunk.extend(islice(motion, CHUNK_LINES - len(chunk)))
            if not chunk:
                break
            write("\n".join(map(line_of, chunk)))
            write("\n")
            chunk.clear()
    except GCodeErrors as exc:
        errors = exc.errors
    except GCodeError as exc:
        errors = [exc]
    if chunk:
        write("\n".join(map(line_of, chunk)))
        write("\n")
    if errors:
        out.flush()
        for e in errors:
            print(str(e), file=sys.stderr)
        print(f"offcut: {len(errors)} error{'s' if len(errors) != 1 else ''} in {args.file}",
              file=sys.stderr)
        return 2
    return 0


#: Values a :class:`FloatTexts` holds before it starts again (about 100 bytes each: some 7 MB).
FLOAT_TEXTS_LIMIT = 1 << 16


class NotFinite(Exception):
    """A value that the JSON templates do not write (NaN, infinities: ``json.dumps`` decides)."""


class FloatTexts(dict):
    """``fmt(v)`` of floats by value, each computed once: use ``texts[v] or fmt(v)``.

    Programs repeat their numbers (a Z level, a hole's X and Y for each move of its cycle, the
    two sides of a zigzag), and a dict lookup costs a fraction of formatting a float. A dict finds
    a key *equal* to ``v``; for floats that is the same value, so the same text, except that
    ``0.0 == -0.0`` (printed ``0.0`` / ``-0.0``): both zeros find the entry ``0.0 -> ""``, which
    is falsy, so a zero is formatted every time. NaN equals nothing (a lookup finds only the same
    object). Segments hold floats (the interpreter makes them with ``float``); an int equal to a
    float would find the float's text. ``finite_only``: a NaN or infinity raises
    :class:`NotFinite` (for the JSON form, which writes them otherwise)."""

    def __init__(self, fmt, finite_only: bool = False):
        super().__init__({0.0: ""})
        self.fmt = fmt
        self.finite_only = finite_only

    def __missing__(self, v):
        if self.finite_only and (v - v != 0.0 or v.__class__ is not float):
            raise NotFinite(v)
        text = self.fmt(v)
        if len(self) >= FLOAT_TEXTS_LIMIT:
            self.clear()
            self[0.0] = ""
        self[v] = text
        return text


_RAPID_TEXT = f"%6d  {'rapid':<11} X%.4f Y%.4f Z%.4f"
_FEED_TEXT = f"%6d  {'feed':<11} X%.4f Y%.4f Z%.4f  F%.4g"
_ARC_TEXT = f"%6d  {'arc':<11} X%.4f Y%.4f Z%.4f  centre X%.4f Y%.4f Z%.4f  %s %s  F%.4g"
_FEED_RATE_TEXT = f"%6d  {'feed_rate':<11} F%g mm/min"


def text_line(seg) -> str:
    """:func:`format_segment`, by template for the common moves (the same text, equal by test).
    (Here a :class:`FloatTexts` costs more than it saves: ``%.4f`` is cheap beside a lookup.)"""
    cls = seg.__class__
    if cls is Rapid:
        e = seg.end
        if not (e[3] or e[4] or e[5]):
            origin = seg.origin
            text = _RAPID_TEXT % (seg.line, e[0], e[1], e[2])
            return text if origin == "g0" else f"{text}  ({origin})"
    elif cls is Feed:
        e = seg.end
        if not (e[3] or e[4] or e[5]):
            origin = seg.origin
            text = _FEED_TEXT % (seg.line, e[0], e[1], e[2], seg.feed_mm_min)
            return text if origin == "g1" else f"{text}  ({origin})"
    elif cls is MoveRun:
        return _run_text(seg)
    elif cls is FeedRate:
        return _FEED_RATE_TEXT % (seg.line, seg.feed_mm_min)
    elif cls is Arc:
        e, c = seg.end, seg.center
        if not (e[3] or e[4] or e[5] or c[3] or c[4] or c[5]) and seg.turns == 1:
            return _ARC_TEXT % (seg.line, e[0], e[1], e[2], c[0], c[1], c[2],
                                "cw" if seg.clockwise else "ccw", seg.plane, seg.feed_mm_min)
    return format_segment(seg)


#: Leg templates a cache holds before it starts again (a few kB each)
LEG_TEMPLATES_LIMIT = 1024


_TEXT_LEGS: dict = {}
# (a line of a leg's template: the slots, \0, for its line's and base's texts; then the value's
# and the origin's)
_RAPID_LEG_TEXT = f"\0  {'rapid':<11} \0%s\0%s"
_FEED_LEG_TEXT = f"\0  {'feed':<11} \0%s\0  F%s%s"
_AXIS_LETTER = tuple(name.upper() for name in AXES)


def _slots(text: str) -> list:
    """A template to fill by ``parts[1::2] = values`` and ``"".join(parts)``: the pieces of
    ``text`` between its ``\0`` slots at the even places. (Joined, the pieces are copied once:
    ``%`` on a template of a few kB costs ten times more, per literal character.)"""
    pieces = text.split("\0")
    parts = [None] * (2 * len(pieces) - 1)
    parts[0::2] = pieces
    return parts


def _run_text(run: MoveRun) -> str:
    """:func:`text_line` of each move of a run, a leg (a hole) at a time: a leg's lines are a
    template made once per shape (:func:`_text_leg`), filled with the line number and the text
    of the base pose before and after its value on the run's axis."""
    axis = run.axis
    letter = _AXIS_LETTER[axis]
    line = "%6d" % run.line
    origin = run.origin
    if "\0" in origin:                        # (not in a template's text)
        return format_segment(run)
    templates = _TEXT_LEGS
    join = "".join
    rows = []
    for base, leg in zip(run.bases, run.legs):
        parts = templates.get((leg, origin)) or _text_leg(leg, origin)
        text = _pose(base)
        i = text.index(letter) + 1
        j = text.find(" ", i)
        parts[1::2] = (line, text[:i], text[j:] if j >= 0 else "") * (len(leg.levels) + 1)
        rows.append(join(parts))
    return "\n".join(rows)


def _text_leg(leg, origin: str) -> list:
    """The template of a leg's lines (:func:`_slots`), kept by the leg (an object per shape):
    per line, its line number, then the text of the base before and after its value on the
    run's axis."""
    tail_r = _suffix(origin, "g0")
    tail_f = _suffix(origin, "g1")
    rows = [_RAPID_LEG_TEXT % ("%.4f" % leg.start, tail_r)]
    for level, feed in zip(leg.levels, leg.feeds):
        rows.append(_RAPID_LEG_TEXT % ("%.4f" % level, tail_r) if feed is None
                    else _FEED_LEG_TEXT % ("%.4f" % level, "%.4g" % feed, tail_f))
    parts = _slots("\n".join(rows))
    if len(_TEXT_LEGS) >= LEG_TEMPLATES_LIMIT:
        _TEXT_LEGS.clear()
    _TEXT_LEGS[leg, origin] = parts
    return parts


def _suffix(origin: str, default: str) -> str:
    """`` (origin)`` after a move's line when it is not the default."""
    return "" if origin == default else f"  ({origin})"


# (JsonLines writes its lines by f-strings: twice as fast as % on a line's literal text)
_ABC_ZERO_JSON = ', "a": 0.0, "b": 0.0, "c": 0.0}'
_BOOL = {True: "true", False: "false"}
_AXIS_JSON = tuple(f'"{name}": ' for name in AXES)


class JsonLines:
    """:func:`json_line` as a callable, by template for the moves and feed changes whose numbers
    are all finite, every number's text from a :class:`FloatTexts` (the same text, equal by
    test); else by ``json``. A move starts where the one before ended (the same tuple), so the
    text of the last end pose is kept for the next start.

    (Measured and dropped, session 6: a numba writer fed with each chunk's fields, byte-identical
    to this one. It formats in ~40 % of the time, but gathering the fields out of the segment
    objects costs about what it saves, and numba's import and first cache load ~1 s CPU: end to
    end no faster on 300k and 1M-line programs. numpy's float to text is slower than ``repr``.
    Session 7: chunks of 4096 segments formatted column by column -- ``map(getattr, ...)`` per
    field, one ``%`` of one template per chunk, byte-identical -- were 15-40 % slower than this:
    each column pass walks the chunk's objects again. What did pay: no segment objects at all for
    a drilling hole's moves, :class:`MoveRun`, and its x, y text made once. Session 8: a hole's
    lines as one template per hole shape (:meth:`_leg`), filled by slots and a join, and the
    lines by f-strings: ``%`` parses a template's literal text on every call, ~5 ns a character,
    where a join copies it. Session 9: a pose's numbers by ``repr``, not from the
    :class:`FloatTexts` (which keeps the feeds' and legs' texts): -15 % CPU end to end.)"""

    def __init__(self):
        self._pose: "tuple | None" = None
        self._pose_text = ""
        self._strings: dict[str, str] = {}
        self._legs: dict = {}                      # leg templates (see _leg)
        self.repr = FloatTexts(float.__repr__, finite_only=True)
        # the a, b, c objects last found +0.0 (a move passes on its unmoved axes' float objects)
        self._zeros = (None, None, None)
        # the x and y objects of the last pose of +0.0 a, b, c and their text (poses that share
        # them, the moves of a hole, share it)
        self._x = self._y = None
        self._xy_text = ""

    def pose(self, p) -> str:
        """A pose as JSON (finite floats only: else :class:`NotFinite`).

        Each number by ``repr`` (what ``json`` writes), not from a :class:`FloatTexts`: a
        pose's numbers are new as often as not (a pocket's every Y, an arc's end and centre),
        and a miss, a call of ``__missing__``, costs twice a ``repr`` (session 9: poses by
        ``repr`` took half the time on the 300k-line program's arcs). The sum of the six finds
        a NaN or infinity (a huge sum of finite values too: that pose is written by ``json``,
        the same text) and a value that is not a float (its sum is not: a numpy float's repr
        is not json's)."""
        x, y, z, a, b, c = p
        s = x + y + z + a + b + c
        if s - s != 0.0 or s.__class__ is not float:
            raise NotFinite(s)
        zeros = self._zeros
        if (a is zeros[0] and b is zeros[1] and c is zeros[2]) or (
                not (a or b or c)
                and copysign(1.0, a) + copysign(1.0, b) + copysign(1.0, c) == 3.0):
            self._zeros = (a, b, c)
            if x is self._x and y is self._y:      # (a drilling cycle moves along Z only)
                return f"{self._xy_text}{z!r}{_ABC_ZERO_JSON}"
            text = self._xy_text = f'{{"x": {x!r}, "y": {y!r}, "z": '
            self._x = x
            self._y = y
            return f"{text}{z!r}{_ABC_ZERO_JSON}"
        return f'{{"x": {x!r}, "y": {y!r}, "z": {z!r}, "a": {a!r}, "b": {b!r}, "c": {c!r}}}'

    def __call__(self, seg) -> str:
        cls = seg.__class__
        try:
            if (cls is Rapid or cls is Feed or cls is Arc) and seg.line.__class__ is int:
                s = seg.start
                start = self._pose_text if s is self._pose else self.pose(s)
                e = self._pose = seg.end
                end = self._pose_text = self.pose(e)
                r = self.repr
                strings = self._strings
                if cls is Rapid:
                    o = seg.origin
                    return (f'{{"kind": "rapid", "line": {seg.line}, "start": {start}, '
                            f'"end": {end}, "origin": {strings.get(o) or self._string(o)}}}')
                f = seg.feed_mm_min
                if cls is Feed:
                    o = seg.origin
                    return (f'{{"kind": "feed", "line": {seg.line}, "start": {start}, '
                            f'"end": {end}, "feed_mm_min": {r[f] or repr(f)}, '
                            f'"origin": {strings.get(o) or self._string(o)}, '
                            f'"inverse_time": {_BOOL[seg.inverse_time]}}}')
                if seg.turns.__class__ is int:
                    return (f'{{"kind": "arc", "line": {seg.line}, "start": {start}, '
                            f'"end": {end}, "center": {self.pose(seg.center)}, '
                            f'"plane": {strings.get(seg.plane) or self._string(seg.plane)}, '
                            f'"clockwise": {_BOOL[seg.clockwise]}, "turns": {seg.turns}, '
                            f'"feed_mm_min": {r[f] or repr(f)}, '
                            f'"inverse_time": {_BOOL[seg.inverse_time]}}}')
            elif cls is MoveRun and seg.line.__class__ is int:
                return self._run(seg)
            elif cls is FeedRate and seg.line.__class__ is int:
                f = seg.feed_mm_min
                return f'{{"kind": "feed_rate", "line": {seg.line}, "feed_mm_min": {self.repr[f] or repr(f)}}}'
        except NotFinite:
            self._pose = None
            if cls is MoveRun:
                return "\n".join(map(self, seg.segments()))
        return json_line(seg)

    def _run(self, run: MoveRun) -> str:
        """The lines of a run's moves, a leg (a hole) at a time: a leg's lines are a template
        made once per shape (:meth:`_leg`), filled with the line number, the text of the pose
        before and the base's text before and after its value on the run's axis (:meth:`pose`
        of the base, cut there: the numbers' texts have no ``"`` or ``,``)."""
        s = run.start
        start = self._pose_text if s is self._pose else self.pose(s)
        axis = run.axis
        key_of_axis = _AXIS_JSON[axis]
        cut = len(key_of_axis)
        head = (run.origin, run.inverse_time)
        templates = self._legs
        pose = self.pose
        line = "%d" % run.line
        join = "".join
        rows = []
        for base, leg in zip(run.bases, run.legs):
            template = templates.get((leg, head)) or self._leg(leg, head)
            text = pose(base)
            i = text.index(key_of_axis) + cut
            j = text.find(",", i)
            p = text[:i]
            q = text[j:] if j >= 0 else "}"
            parts = template[0]
            parts[1::2] = (line, start, p, q) + (line, p, q, p, q) * len(leg.levels)
            rows.append(join(parts))
            start = p + template[1] + q
        self._pose = run.end
        self._pose_text = start
        return "\n".join(rows)

    def _leg(self, leg, head: tuple) -> tuple:
        """The template of a leg's lines (:func:`_slots`) and the text of its last level, kept by
        the leg (an object per shape) and ``head``: per line, its line number, the start pose
        (the first line's; the others' as the end's), the end pose as the text of the base
        before and after its value on the run's axis. (A JSON text has no \\0: json.dumps
        escapes it.)"""
        origin, inverse = head
        r = self.repr
        o = self._strings.get(origin) or self._string(origin)
        inv = _BOOL[inverse]
        last = r[leg.start] or repr(leg.start)
        end = "\0" + last + "\0"
        rows = [f'{{"kind": "rapid", "line": \0, "start": \0, "end": {end}, "origin": {o}}}']
        for level, feed in zip(leg.levels, leg.feeds):
            last = r[level] or repr(level)
            start, end = end, "\0" + last + "\0"
            rows.append(
                f'{{"kind": "rapid", "line": \0, "start": {start}, "end": {end}, "origin": {o}}}'
                if feed is None else
                f'{{"kind": "feed", "line": \0, "start": {start}, "end": {end}, '
                f'"feed_mm_min": {r[feed] or repr(feed)}, "origin": {o}, "inverse_time": {inv}}}')
        template = (_slots("\n".join(rows)), last)
        templates = self._legs
        if len(templates) >= LEG_TEMPLATES_LIMIT:
            templates.clear()
        templates[leg, head] = template
        return template

    def _string(self, text: str) -> str:
        got = self._strings.get(text)
        if got is None:
            got = self._strings[text] = json.dumps(text)
        return got


def json_line(seg) -> str:
    """One segment as a JSON object (:func:`segment_dict`, NaN as null): the ``--json`` line
    (a :class:`MoveRun`: the lines of its segments)."""
    if seg.__class__ is MoveRun:
        return "\n".join(map(json_line, seg.segments()))
    return json.dumps(_json_ready(segment_dict(seg)))


def _json_ready(d: dict) -> dict:
    for key, value in d.items():
        if isinstance(value, float) and value != value:  # NaN is not JSON
            d[key] = None
    return d


def _pose(p) -> str:
    text = f"X{p[0]:.4f} Y{p[1]:.4f} Z{p[2]:.4f}"
    for name, v in zip(AXES[3:], p[3:]):
        if v:
            text += f" {name.upper()}{v:.4f}"
    return text


def format_segment(seg) -> str:
    """One readable line for a segment (mm, mm/min, s); a :class:`MoveRun`: the lines of its
    segments."""
    kind = seg.kind
    if kind == "move_run":
        return "\n".join(map(format_segment, seg.segments()))
    head = f"{seg.line:>6}  {kind:<11}"
    if kind == "rapid":
        return f"{head} {_pose(seg.end)}" + ("" if seg.origin == "g0" else f"  ({seg.origin})")
    if kind == "feed":
        extra = "" if seg.origin == "g1" else f"  ({seg.origin})"
        return f"{head} {_pose(seg.end)}  F{seg.feed_mm_min:.4g}{extra}"
    if kind == "arc":
        turns = f" P{seg.turns}" if seg.turns != 1 else ""
        return (f"{head} {_pose(seg.end)}  centre {_pose(seg.center)}  "
                f"{'cw' if seg.clockwise else 'ccw'} {seg.plane}{turns}  F{seg.feed_mm_min:.4g}")
    if kind == "dwell":
        return f"{head} {seg.seconds:g} s"
    if kind == "tool_change":
        return f"{head} T{seg.tool}"
    if kind == "spindle":
        return f"{head} {seg.direction} S{seg.speed_rpm:g}"
    if kind == "coolant":
        return f"{head} mist {'on' if seg.mist else 'off'}, flood {'on' if seg.flood else 'off'}"
    if kind == "feed_rate":
        return f"{head} F{seg.feed_mm_min:g} mm/min"
    if kind == "event":
        return f"{head} {seg.code} {seg.detail}".rstrip()
    if kind == "program_end":
        return f"{head} {seg.code}"
    return f"{head} {segment_dict(seg)}"
