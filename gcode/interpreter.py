"""From parsed blocks to canonical motion: the G-code interpreter.

:func:`interpret` streams ``gcode.motion`` segments in program order. Positions are machine
coordinates in mm (work offsets, G92 and tool length offsets applied; inch programs converted once).
The semantics are LinuxCNC 2.9's (its standalone ``rs274`` is the test oracle), with dialect
switches for Fanuc/Haas and grbl programs:

========================  ===================================  ===================================
question                  ``linuxcnc``                          ``fanuc`` (Haas) / ``grbl``
========================  ===================================  ===================================
G1/G2/G3 with no F yet    error (as LinuxCNC)                   accepted, ``Settings.missing_feed``
                                                                + a warning event
unknown M code            error                                 event (no motion assumed)
G04 P                     seconds                               fanuc: ms without decimal point,
                                                                seconds with one; X = seconds
K0 on a G17 arc           accepted (FreeCAD writes it)          accepted
canned cycle default      G99 (rs274's power-on state)          G98 (Fanuc's power-on state)
axis words, no G yet      error                                 G0 (fanuc/grbl power-on G00)
integer without ``.``     whole units                           fanuc: least increments if
                                                                ``Settings.fanuc_least_incr..``
========================  ===================================  ===================================

Control flow: LinuxCNC O-words (sub/call/return/if/elseif/else/while/do/repeat/break/continue) and
Fanuc Custom Macro B (IF..GOTO, IF..THEN, GOTO, WHILE..DO/END, M98/M99, M97, G65) run with a loop
guard that names the loop's line. Only the blocks of re-read lines are cached (see ``control``).

Also: canned cycles G73 G81-G86 G89 in any plane (``cycles``), G33.1 rigid tapping (two feeds),
G5/G5.1 splines (as eight chords each, origin ``"g5"``/``"g5.1"``: the motion contract has no
spline), LinuxCNC polar words ``@``/``^``, G7/G8 diameter mode, Fanuc/Haas lathe programs (X as a
diameter, G98/G99 as feed per minute/revolution, G70-G76 lathe cycles reported as events, not
expanded). Not supported (a positioned error): G33/G76 threading motion under ``linuxcnc``, G38
probing, G41.1/G42.1 and non-zero cutter compensation (accepted, warned, not applied), G52,
coordinate system rotation (G10 L2 R), UVW axes.

Speed: most CAM lines never reach the parser. :meth:`Interpreter._plain_lines` reads the next
lines of the main program straight from the text while they are literal words: the commonest
shapes (a G0/G1 move, an arc, a canned-cycle hole) by one regular-expression match each, other
plain lines word by word (:func:`plain_words`'s reading), with the state in locals; G0/G1 moves
are made there, arcs and holes go straight to :meth:`Interpreter._arc` / ``_cycle``, other plain
lines to :meth:`Interpreter._fast_words`. The parser itself (lark) is imported only when a line
needs the grammar. Tests prove the hot paths equal to the parser + general path
(:meth:`Interpreter._execute`, which handles everything else) on every corpus program.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Iterator

from gcode import arcs, cycles, dialects
from gcode.blocks import Binary, Block, Num, Param, Unary
from gcode.control import Control, Frame, LineReader
from gcode.errors import GCodeError, GCodeErrors
from gcode.lexer import parse_fast
from gcode.modal import (CYCLES, FANUC_EVENT_G, FANUC_EVENT_M, G_GROUPS, GROUP_NAMES, M_GROUPS,
                         g_name)
from gcode.motion import (ORIGIN, PLANE_AXES, PLANE_NORMAL, Arc, Coolant, Dwell, Event, Feed,
                          FeedRate, ProgramEnd, Rapid, Segment, Spindle, ToolChange)
from gcode.segment_build import FeedTwin, RapidTwin, new_arc, new_feed, new_rapid
from gcode.settings import WORK_SYSTEMS, Settings, Tool

AXIS_LETTERS = ("X", "Y", "Z", "A", "B", "C")
AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2, "A": 3, "B": 4, "C": 5}
_AXIS_SET = frozenset(AXIS_LETTERS)
#: Words that may appear in a block without a G/M code that uses them.
_FREE_WORDS = frozenset("FSTNDHO")
PLANE_OF = {170: "xy", 180: "zx", 190: "yz"}
#: In-plane centre-offset letters per plane, in PLANE_AXES order.
ARC_OFFSET_LETTERS = {"xy": ("I", "J", "K"), "zx": ("K", "I", "J"), "yz": ("J", "K", "I")}
#: G65 argument letters -> local variable numbers (Fanuc argument specification I).
G65_ARGS = {"A": 1, "B": 2, "C": 3, "I": 4, "J": 5, "K": 6, "D": 7, "E": 8, "F": 9, "H": 11,
            "M": 13, "Q": 17, "R": 18, "S": 19, "T": 20, "U": 21, "V": 22, "W": 23, "X": 24,
            "Y": 25, "Z": 26}
_MOVE_CODES = (0, 10, 20, 30)
#: G value -> motion code, for the motions the hot path takes (G0-G3, G73 G81-G86 G89)
_FAST_MOTION = {**{float(c // 10): c for c in _MOVE_CODES}, **{c / 10: c for c in CYCLES}}


#: A plain CAM line: optional N number, then literal words of the letters the hot path knows
#: (``G1 X10.5 Y-3. F800``), nothing else (no comments, parameters, block delete ...).
_PLAIN_TOKEN = re.compile(
    r"[ \t]*(?:([GXYZABCFIJKRPQLgxyzabcfijkrpql])[ \t]*([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))|(.))",
    re.ASCII)


def _shape(g_codes: str, letters: str) -> "re.Pattern":
    """A line of one shape: ``[N..] [G<g_codes>] [<letter>..] ...``, each word optional, in the
    order of ``letters``, upper case, at most one space between words; groups: the G digit, then
    each letter's number. Every word is atomic and possessive: a line of another shape fails at
    once instead of retrying every split of its numbers (that was 10x slower on 4-axis lines)."""
    number = r"([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))"
    return re.compile(r"(?>N[0-9]+ ?)?+" + (rf"(?>G0?([{g_codes}]) ?)?+" if g_codes else "")
                      + "".join(rf"(?>{letter}{number} ?)?+" for letter in letters), re.ASCII)


#: The commonest plain line, in one match: [N..] [G0|G1] [X..] [Y..] [Z..] [A..] [B..] [C..] [F..]
_PLAIN_SHAPE = _shape("01", "XYZABCF")
#: ... the commonest arc line: [N..] [G2|G3] [X..] [Y..] [Z..] [I..] [J..] [R..] [F..]
_ARC_SHAPE = _shape("23", "XYZIJRF")
#: ... and a canned-cycle hole position: [N..] [X..] [Y..] [Z..] [R..] [Q..] [F..]
_CYCLE_SHAPE = _shape("", "XYZRQF")
#: ... and a line of one comment: [N..] ( ... ) (what gcode.lexer.parse_fast reads as such)
_COMMENT_LINE = re.compile(r"[ \t]*(?:[Nn][ \t]*[0-9]+)?[ \t]*\(([^()]*)\)[ \t]*", re.ASCII)
_PLAIN_HEAD = re.compile(r"[ \t]*[Nn][ \t]*[0-9]+", re.ASCII)
_UPPER = {c: c.upper() for c in "GXYZABCFIJKRPQLgxyzabcfijkrpql"}


def plain_words(text: str) -> "list[tuple[str, float]] | None":
    """``[(letter, value), ...]`` of a plain line, or None when the line needs the parser.

    Equal, by test on every corpus line, to the words ``gcode.parser.parse_line`` gives. (The hot
    loop, :meth:`Interpreter._plain_lines`, reads the lines that are not of a common shape the
    same way, inline.)"""
    pos = 0
    if text[:1] in "Nn \t":
        m = _PLAIN_HEAD.match(text)
        if m is not None:
            pos = m.end()
    toks = _PLAIN_TOKEN.findall(text, pos)
    if not toks:
        return None
    upper = _UPPER
    out = []
    for letter, number, bad in toks:
        if bad:
            return None
        out.append((upper[letter], float(number)))
    return out


def _ijk_free(vals: dict, plane: str) -> bool:
    """No in-plane arc centre offset (I/J in G17, K/I in G18, J/K in G19) among the words."""
    la, lb, _lc = ARC_OFFSET_LETTERS[plane]
    return la not in vals and lb not in vals


def _token_pairs(toks: list) -> "list[tuple[str, float]] | None":
    """The ``(letter, value)`` pairs of :data:`_PLAIN_TOKEN` items, None if one is not a word."""
    try:
        return [(_UPPER[letter], float(number)) for letter, number, _ in toks]
    except KeyError:           # (an item that is not a word has no letter)
        return None


def _parser():
    return _parse_line


def _parse_line(text: str, line_no: int = 1, *, file: str = "<string>",
                dialect: str = "linuxcnc") -> Block:
    """``gcode.parser.parse_line`` for a known dialect, importing the parser (and lark, and
    building the grammar: a tenth of a second) only when a line first needs the grammar."""
    block = parse_fast(text, line_no)
    if block is not None:
        return block
    from gcode.parser import parse_line_grammar
    return parse_line_grammar(text, line_no, file=file, dialect=dialect)


def _source_of(source):
    from gcode.source import Source
    if isinstance(source, Source):
        return source
    if isinstance(source, (str, os.PathLike)):
        return Source.from_path(source)
    if hasattr(source, "lines") and hasattr(source, "name"):
        return source
    raise TypeError(f"interpret() needs a gcode.Source or a path, not {type(source).__name__}")


def interpret(source, *, dialect: str = "auto", settings: "Settings | None" = None,
              errors: str = "raise") -> Iterator[Segment]:
    """Stream the canonical motion of a program (a ``gcode.Source`` or a path).

    The first segment is ``Event("dialect", "<name> (<why>)", 0)`` so a caller can show which
    dialect was used. ``errors="collect"`` keeps going after a bad line where that is sound and
    raises one :class:`GCodeErrors` with all of them at the end; ``"raise"`` stops at the first.
    """
    if errors not in ("raise", "collect"):
        raise ValueError("errors must be 'raise' or 'collect'")
    src = _source_of(source)
    if dialect == "auto":
        chosen, reason = dialects.detect(src.raw)
    else:
        chosen, reason = dialects.normalise(dialect), "chosen"
    return Interpreter(src, chosen, settings or Settings(), errors == "collect",
                       reason).run()


def read_motion(path, **kw) -> list[Segment]:
    """All segments of a program as a list (convenience for small programs and notebooks)."""
    return list(interpret(path, **kw))


class _Stop(Exception):
    """Program end reached (M2/M30/M99 in the main program)."""


class Interpreter:
    """The machine state while one program runs. Use :func:`interpret`."""

    #: False sends every line through the parser and the general path (tests compare the two)
    hot_path = True

    def __init__(self, source, dialect: str, settings: Settings, collect: bool,
                 reason: str = ""):
        self.dialect = dialect
        self.reason = reason
        self.fanuc = dialect == "fanuc"
        self.lenient = dialect != "linuxcnc"
        self.settings = settings
        self.collect = collect
        self.errors: list[GCodeError] = []
        self.parse = _parser()
        self.reader = LineReader(source, self.parse, dialect)
        self.main_reader = self.reader
        self.folder = Path(settings.subprogram_dir) if settings.subprogram_dir else (
            Path(source.name).resolve().parent if source.name and not source.name.startswith("<")
            else None)
        self.out: list = []
        # position and frames (machine mm / deg)
        self.pos = [0.0] * 6
        self.system = 1
        self.work = {n: list(settings.work_offset(n)) for n in range(1, 10)}
        self.g92 = [0.0] * 6
        self.g92_saved = [0.0] * 6
        self.tlo = [0.0] * 6
        self.off = [0.0] * 6
        self._update_offsets()
        self.g28 = list(settings.g28_position)
        self.g30 = list(settings.g30_position)
        # modal state
        self.u = 1.0
        self.inch = False
        self.absolute = True
        self.arc_absolute = False
        self.plane = "xy"
        self.motion: "int | None" = 0 if self.lenient else None
        self.feed = 0.0
        self.feed_mode = 940
        self.retract_to_r = not self.fanuc
        self.diameter_mode = False
        self.cycle_r: "float | None" = None
        self.cycle_z: "float | None" = None
        self.cycle_p = 0.0
        self.cycle_q = 0.0
        self.cycle_il: "float | None" = None   # height before the first of a run of cycles
        self.spindle_dir = "off"
        self.speed = 0.0
        self.mist = self.flood = False
        self.tool_selected: "int | None" = None
        self.tool_in_spindle: "int | None" = None
        self.cutter_comp = 400
        self.warned_missing_feed = False
        # parameters
        self.params: dict[int, float] = {}
        self.named: dict[str, float] = {}
        self.frames: list[Frame] = []
        self.controls: list[Control] = []
        self.goto_counts: dict[int, int] = {}
        self.next_line = 1
        self.line = 0
        self.block: "Block | None" = None
        self.text: "str | None" = None
        self.least_increment = settings.fanuc_least_increment if self.fanuc else None
        self.lathe = self.fanuc and dialects.is_fanuc_lathe(source.raw)
        if self.lathe:
            self.diameter_mode = True
        self._refresh_fast_state()

    # ------------------------------------------------------------------------------- main loop
    def run(self) -> Iterator[Segment]:
        yield Event("dialect", f"{self.dialect} ({self.reason})", 0)
        if self.lathe:
            yield Event("lathe", "Fanuc/Haas lathe program: X is a diameter, G98/G99 = feed per "
                                 "minute/revolution, lathe cycles are not expanded", 0)
        out = self.out
        main = self.main_reader
        lines = main._lines
        parse = self.parse
        name = main.source.name
        dialect = self.dialect
        fast = self._fast
        hot = self.hot_path
        ended = False
        while not ended:
            n = self.next_line
            reader = self.reader
            if reader is main and n == main._pos + 1:
                # the common case: the next line of the main program, read in order
                if hot and self.fast_state:
                    item = yield from self._plain_lines(lines)
                else:
                    item = next(lines, None)
                if item is None:
                    main.exhausted = True
                    blk = None
                else:
                    # (a plain line here has been offered to _fast_words by the loop above)
                    main._pos = n = item[0]
                    self.line = n
                    try:
                        blk = parse(item[1], n, file=name, dialect=dialect)
                    except GCodeError as exc:
                        blk = exc
            else:
                blk = reader.block(n)
            if blk is None:
                if self.frames:
                    frame = self.frames[-1]
                    self._record(GCodeError(
                        "file ended inside a subprogram called here (no endsub/M99)",
                        file=name, line=frame.call_line))
                out.append(ProgramEnd("EOF", tuple(self.pos), self.line))
                ended = True
            else:
                self.next_line = n + 1
                if blk.__class__ is not Block:          # a parse error
                    self._record(blk)
                    continue
                self.line = n
                try:
                    if not fast(blk):
                        self.pos_t = None
                        self._execute(blk)
                except _Stop:
                    ended = True
                except GCodeError as exc:
                    self._record(exc)
                    if not self.collect:
                        ended = True
            if out:
                yield from out
                out.clear()
            if self.errors and not self.collect:
                raise self.errors[0]
        if self.errors:
            if len(self.errors) == 1 and not self.collect:
                raise self.errors[0]
            raise GCodeErrors(self.errors)

    def _plain_lines(self, lines) -> Iterator[Segment]:
        """The hot loop: the next lines of the main program while they are plain CAM lines.

        Lines of literal words only (most of a CAM program) are read here with the state in
        locals: the commonest shapes by one regular-expression match each (a G0/G1 move, an arc,
        a canned-cycle hole), other plain lines word by word (:data:`_PLAIN_TOKEN`); G0/G1 moves
        are made right here, arcs and cycle holes go straight to :meth:`_arc` / :meth:`_cycle`,
        other plain lines to :meth:`_fast_words`; a line of one comment (not ``MSG,``) does
        nothing. It all means exactly what the parser and the general path mean
        (tests/test_interpreter.py: hot paths on == off on every corpus program). Returns the
        first line it does not take, ``(line_no, text)``, for the general path, or None at the
        end of the file; the state is written back either way."""
        out = self.out
        main = self.main_reader
        cur = self.pos_t
        if cur is None:
            cur = tuple(self.pos)
        motion = self.motion
        feed_now = self.feed
        u = self.u
        off = self.off
        absolute = self.absolute
        shape = _PLAIN_SHAPE.fullmatch
        arc_shape = _ARC_SHAPE.fullmatch
        cycle_shape = _CYCLE_SHAPE.fullmatch
        comment_line = _COMMENT_LINE.fullmatch
        findall = _PLAIN_TOKEN.findall
        head = _PLAIN_HEAD.match
        upper = _UPPER
        axis_get = AXIS_INDEX.get
        call = self._hot_call
        n = n0 = main._pos
        item = None
        for item in lines:
            n = item[0]
            text = item[1]
            toks = None
            m = shape(text) if absolute and (motion == 0 or motion == 10) else None
            if m is not None:
                # [N..] [G0|G1] [X..] [Y..] [Z..] [A..] [B..] [C..] [F..]
                gs, x, y, z, a, b, c, f = m.groups()
                g = -1 if gs is None else 0 if gs == "0" else 10
                if x is None and y is None and z is None and a is None and b is None \
                        and c is None:
                    new = None
                else:
                    new = list(cur)
                    if x is not None:
                        new[0] = float(x) * u + off[0]
                    if y is not None:
                        new[1] = float(y) * u + off[1]
                    if z is not None:
                        new[2] = float(z) * u + off[2]
                    if a is not None:              # (rotary axes: degrees, no unit scale)
                        new[3] = float(a) + off[3]
                    if b is not None:
                        new[4] = float(b) + off[4]
                    if c is not None:
                        new[5] = float(c) + off[5]
                if f is not None:
                    f = float(f)
            else:
                if motion in CYCLES:
                    m = cycle_shape(text)
                    if m is not None:
                        # a hole position: [N..] [X..] [Y..] [Z..] [R..] [Q..] [F..]
                        x, y, z, r, q, f = m.groups()
                        vals = {}
                        if x is not None:
                            vals["X"] = float(x)
                        if y is not None:
                            vals["Y"] = float(y)
                        if z is not None:
                            vals["Z"] = float(z)
                        if r is not None:
                            vals["R"] = float(r)
                        if q is not None:
                            vals["Q"] = float(q)
                        if f is not None:
                            f = float(f) * u
                        if (("X" in vals or "Y" in vals or "Z" in vals)
                                and (feed_now if f is None else f) > 0.0):
                            if f is not None and f != feed_now:
                                feed_now = f
                                out.append(FeedRate(f, n))
                            cur, motion, feed_now = call(self._cycle, (motion, vals, {}, motion),
                                                         cur, motion, feed_now, n, text)
                            if out:
                                yield from out
                                out.clear()
                            continue
                else:
                    m = arc_shape(text)
                    if m is not None:
                        # [N..] [G2|G3] [X..] [Y..] [Z..] [I..] [J..] [R..] [F..]
                        gs, x, y, z, i, j, r, f = m.groups()
                        mo = motion if gs is None else 20 if gs == "2" else 30
                        vals = {}
                        if x is not None:
                            vals["X"] = float(x)
                        if y is not None:
                            vals["Y"] = float(y)
                        if z is not None:
                            vals["Z"] = float(z)
                        if i is not None:
                            vals["I"] = float(i)
                        if j is not None:
                            vals["J"] = float(j)
                        if r is not None:
                            vals["R"] = float(r)
                        if f is not None:
                            f = float(f) * u
                        if ((mo == 20 or mo == 30)
                                and (gs is not None or "X" in vals or "Y" in vals or "Z" in vals)
                                and (feed_now if f is None else f) > 0.0):
                            if gs is not None:
                                if mo != motion:
                                    self.cycle_il = None
                                motion = mo
                            if f is not None and f != feed_now:
                                feed_now = f
                                out.append(FeedRate(f, n))   # (not yielded if the arc fails)
                            cur, motion, feed_now = call(self._arc, (mo == 20, vals, feed_now,
                                                                     False),
                                                         cur, motion, feed_now, n, text)
                            if out:
                                yield from out
                                out.clear()
                            continue
                if text[-1:] == ")":
                    m = comment_line(text)
                    if m is not None and m.group(1).lstrip()[:4].upper() != "MSG,":
                        continue               # [N..] (a comment): nothing to do
                # any other plain line, word by word
                p0 = 0
                if text[:1] in "Nn \t":
                    m = head(text)
                    if m is not None:
                        p0 = m.end()
                toks = findall(text, p0)
                if not toks:
                    break
                if len(toks) == 1:
                    letter, number, bad = toks[0]
                    if not bad and letter in "Gg" and float(number) == 80.0:
                        motion = None          # G80 alone: what _run_block does
                        self.cycle_il = None
                        continue
                new = None
                seen = 0
                g = -1
                f = None
                for letter, number, bad in toks:
                    if bad:
                        break
                    letter = upper[letter]
                    i = axis_get(letter)
                    if i is not None:
                        if g < 0 and motion != 0 and motion != 10:
                            break              # arc / cycle modal: _fast_words
                        bit = 1 << i
                        if seen & bit:
                            break
                        seen |= bit
                        if new is None:
                            new = list(cur)
                        v = float(number)
                        if i < 3:
                            v *= u
                        new[i] = v + off[i] if absolute else new[i] + v
                    elif letter == "G":
                        v = float(number)
                        if v == 0.0 or v == 1.0:
                            if g >= 0:
                                bad = "G"      # two G words: the parser's path
                                break
                            g = 0 if v == 0.0 else 10
                        else:
                            break              # G2, G99 G81 ...: _fast_words
                    elif letter == "F":
                        if f is not None:
                            break
                        f = float(number)
                    else:
                        break
                else:
                    bad = None
                if bad is not None:            # the word loop stopped early
                    if bad:
                        break                  # not a plain line: the parser's path
                    pairs = _token_pairs(toks)
                    if pairs is None:
                        break
                    state = call(self._fast_words, (pairs, None), cur, motion, feed_now, n, text)
                    if state is None:
                        break                  # declined: the general path
                    cur, motion, feed_now = state
                    if out:
                        yield from out
                        out.clear()
                    continue
            # a G0/G1 line (or F alone): what _fast_words does with it
            mo = motion if g < 0 else g
            if mo == 0:
                simple = True
            elif mo == 10:
                simple = not ((new is not None or g >= 0) and (
                    f * u if f is not None else feed_now) <= 0.0)
            else:                              # arcs, cycles, no motion mode yet
                simple = new is None and g < 0 and f is not None
            if not simple:
                pairs = _token_pairs(toks) if toks is not None else None
                if pairs is None:
                    break                      # (a shape line: _fast_words would decline it)
                state = call(self._fast_words, (pairs, None), cur, motion, feed_now, n, text)
                if state is None:
                    break
                cur, motion, feed_now = state
                if out:
                    yield from out
                    out.clear()
                continue
            if g >= 0:
                if g != motion:
                    self.cycle_il = None
                motion = g
            if f is not None:
                f *= u
                if f != feed_now:
                    feed_now = f
                    yield FeedRate(f, n)
            if new is None:
                if g < 0:
                    continue                   # F only
                end = cur
            else:
                end = tuple(new)
            if mo == 0:                        # new_rapid / new_feed, inlined
                seg = RapidTwin()
                seg.start = cur
                seg.end = end
                seg.line = n
                seg.origin = "g0"
                seg.kind = "rapid"
                seg.__class__ = Rapid
            else:
                seg = FeedTwin()
                seg.start = cur
                seg.end = end
                seg.feed_mm_min = feed_now
                seg.line = n
                seg.origin = "g1"
                seg.inverse_time = False
                seg.kind = "feed"
                seg.__class__ = Feed
            cur = end
            yield seg
        else:
            item = None
        self.pos = list(cur)
        self.pos_t = cur
        self.motion = motion
        self.feed = feed_now
        if n != n0:
            main._pos = self.line = n
            self.next_line = n + 1
        return item

    def _hot_call(self, method, args: tuple, cur: tuple, motion, feed: float, n: int,
                  text: str) -> "tuple | None":
        """Run a general-path method for a line of :meth:`_plain_lines`: the loop's state is
        written back first and read again after. ``(position, motion, feed)`` after the line, or
        None when the method declined the line (having changed nothing)."""
        self.pos = list(cur)
        self.pos_t = None
        self.motion = motion
        self.feed = feed
        self.line = n
        self.block = None
        self.text = text
        try:
            if method(*args) is False:
                return None
        except GCodeError as exc:
            self.main_reader._pos = n
            self.next_line = n + 1
            self._record(exc)
        cur = self.pos_t
        if cur is None:
            cur = tuple(self.pos)
        return cur, self.motion, self.feed

    def _fast(self, blk: Block) -> bool:
        """The hot path for the lines CAM programs are made of: literal axis/F words with at most
        one G0/G1/G2/G3 (arc words I J K R P allowed), or the modal X/Y lines of a canned cycle.
        G0/G1 moves are made right here; arcs and cycle lines go straight to :meth:`_move`,
        skipping the general block analysis. Returns False, having changed nothing, for anything
        else: the general path (:meth:`_execute`) then handles the block. It must mean exactly
        what the general path means (the corpus oracle test exercises both)."""
        if (blk.assignments or blk.oword is not None or blk.macro is not None or blk.block_delete
                or blk.special is not None or not self.fast_state or not blk.words
                or not self.hot_path):
            return False
        for c in blk.comments:
            if c.text.lstrip()[:4].upper() == "MSG,":
                return False
        return self._fast_words([(w.letter, w.value) for w in blk.words], blk)

    def _fast_words(self, pairs: list, blk: "Block | None") -> bool:
        """:meth:`_fast` on ``(letter, value)`` pairs (from a Block, or straight from the text of
        a plain line, see :func:`plain_words`)."""
        motion = self.motion
        u = self.u
        off = self.off
        absolute = self.absolute
        pos = self.pos
        new = pos[:]
        seen = 0
        feed = None
        g_seen = False
        retract = None
        extra = None
        axis = AXIS_INDEX
        for letter, v in pairs:
            if v.__class__ is not float:
                return False
            i = axis.get(letter)
            if i is not None:
                bit = 1 << i
                if seen & bit:
                    return False
                seen |= bit
                if i < 3:
                    v *= u
                new[i] = v + off[i] if absolute else new[i] + v
            elif letter == "G":
                if v == 98.0 or v == 99.0:     # retract mode, set before a cycle moves
                    if retract is not None:
                        return False
                    retract = v == 99.0
                    continue
                if g_seen:
                    return False
                motion = _FAST_MOTION.get(v)
                if motion is None:
                    return False
                g_seen = True
            elif letter == "F":
                if feed is not None:
                    return False
                feed = v
            elif letter in "IJKRPQL":
                seen |= 64
            else:
                return False
        if motion is None:
            if seen or feed is None:
                return False
        simple = motion == 0 or motion == 10
        if seen & 64:                  # arc / cycle words: only with an arc or cycle motion
            if simple or not (seen & 63 or g_seen):
                return False           # (arc/cycle words alone: the general path decides)
        elif not simple and motion not in (20, 30) and motion not in CYCLES:
            return False
        if not simple:
            extra = dict(pairs)
            g_words = g_seen + (retract is not None)
            if (len(extra) != len(pairs) - (g_words - 1 if g_words else 0)
                    or (self.fanuc and "P" in extra)):
                return False           # a repeated letter (an error) / Fanuc P (ms) dwell
            extra.pop("G", None)
        if motion == 10 and (seen or g_seen):
            f = self.feed if feed is None else feed * u
            if f <= 0.0:
                return False                       # the general path reports / warns
        # commit
        line = self.line
        out = self.out
        prev = self.motion
        if retract is not None:
            self.retract_to_r = retract
        if g_seen:
            if prev != motion and motion not in CYCLES:
                self.cycle_il = None
            self.motion = motion
        if feed is not None:
            feed *= u
            if feed != self.feed:
                self.feed = feed
                out.append(FeedRate(feed, line))
        if not (seen or g_seen):
            return True
        if simple:
            start = self.pos_t
            if start is None:
                start = tuple(pos)
            end = tuple(new)
            if motion == 0:
                out.append(new_rapid(start, end, line))
            else:
                out.append(new_feed(start, end, self.feed, line))
            self.pos = new
            self.pos_t = end
        else:
            self.block = blk
            self.pos_t = None
            self._move(motion, extra, {}, False, prev)
        return True

    def _refresh_fast_state(self) -> None:
        # the hot path assumes units-per-minute feeds and radius X; it keeps the position also
        # as a tuple (pos_t), which the general path does not maintain
        self.fast_state = (self.feed_mode == 940 and not self.diameter_mode
                           and self.least_increment is None)
        self.pos_t = None

    def _record(self, exc: GCodeError) -> None:
        self.errors.append(exc)
        if not self.collect:
            raise exc

    def _err(self, message: str, col: int = 0, hint: "str | None" = None,
             word: str = "") -> GCodeError:
        """The error at this line; ``word`` (e.g. ``"M98"``) puts the column on that word, and
        without a column it points at the block's first character."""
        blk = self.block
        text = blk.text if blk is not None else self.text
        if not col and text:
            at = text.upper().find(word.upper()) if word else -1
            col = at + 1 if at >= 0 else len(text) - len(text.lstrip()) + 1
        return GCodeError(message, file=self.reader.source.name, line=self.line, col=col,
                          source_line=text, hint=hint)

    # --------------------------------------------------------------------------- one block
    def _execute(self, blk: Block) -> None:
        self.block = blk
        self.text = blk.text
        if blk.block_delete and self.settings.block_delete:
            return
        if blk.oword is not None:
            self._oword(blk.oword)
            return
        if blk.macro is not None:
            self._macro(blk.macro)
            return
        if blk.special is not None:
            self.out.append(Event(blk.special.split()[0] if blk.special.strip() else "$",
                                  blk.special, self.line))
            return
        for c in blk.comments:
            t = c.text.lstrip()
            if t[:4].upper() == "MSG,":
                self.out.append(Event("MSG", t[4:].strip(), self.line))
        words = blk.words
        if not words:
            if blk.assignments:
                self._assign(blk.assignments)
            return
        vals: dict[str, float] = {}
        gs: list = []
        ms: list = []
        wobj: dict = {}
        for w in words:
            v = w.value
            if v.__class__ is not float:
                v = self._eval(v, w.col)
            letter = w.letter
            if letter == "G":
                code = round(v * 10)
                if abs(v * 10 - code) > 1e-6:
                    raise self._err(f"unknown G code G{v:g}", w.col)
                gs.append((code, w))
            elif letter == "M":
                code = round(v)
                if abs(v - code) > 1e-6:
                    raise self._err(f"unknown M code M{v:g}", w.col)
                ms.append((code, w))
            else:
                if letter in vals:
                    raise self._err(f"two {letter} words on one line", w.col)
                if (self.least_increment is not None and letter in "XYZIJKRQUVW"
                        and w.value.__class__ is float and "." not in (w.text or ".")):
                    v *= self.least_increment
                vals[letter] = v
                wobj[letter] = w
        if blk.assignments:
            self._assign(blk.assignments)
        self._run_block(blk, vals, gs, ms, wobj)
        self._refresh_fast_state()

    def _run_block(self, blk, vals, gs, ms, wobj) -> None:
        out = self.out
        line = self.line
        # ---- sort codes into groups, checking one code per group
        groups: dict[int, int] = {}
        events_g: list = []
        g65 = False
        for code, w in gs:
            if self.fanuc and code in FANUC_EVENT_G:
                events_g.append((code, w))
                continue
            if self.fanuc and code == 650:
                g65 = True
                continue
            if self.fanuc and code == 440:
                raise self._err("G44 (negative tool length offset) is not supported", w.col)
            grp = G_GROUPS.get(code)
            if code == 800 and self.fanuc:
                grp = 9   # Fanuc: G80 is in the canned-cycle group, not the motion group
            if grp is None:
                if self.fanuc and code in (1540, 541, 150, 160, 120, 130, 1500):
                    events_g.append((code, w))
                    continue
                raise self._err(f"unknown G code {g_name(code)}", w.col,
                                hint=None if self.fanuc else
                                "if this is a Fanuc/Haas program, try --dialect fanuc")
            if grp in groups:
                raise self._err(f"{g_name(groups[grp])} and {g_name(code)} are both in the "
                                f"{GROUP_NAMES[grp]} group: one per line", w.col)
            groups[grp] = code
        mgroups: dict[int, int] = {}
        m_events: list = []
        m_flow: list = []
        for code, w in ms:
            grp = M_GROUPS.get(code)
            if grp is None:
                if self.fanuc and code in (97, 98, 99):
                    m_flow.append((code, w))
                    continue
                if self.lenient:
                    m_events.append((code, w))
                    continue
                if 100 <= code <= 199 or code in (62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73):
                    m_events.append((code, w))
                    continue
                raise self._err(f"unknown M code M{code}", w.col,
                                hint="Haas/Fanuc machine codes are accepted with --dialect fanuc")
            if grp in mgroups and not (grp == 108 and {mgroups[grp], code} == {7, 8}):
                raise self._err(f"M{mgroups[grp]} and M{code} are both in the "
                                f"{GROUP_NAMES[grp]} group: one per line", w.col)
            if grp == 108 and grp in mgroups:
                mgroups[1080] = code
            else:
                mgroups[grp] = code
        if g65:
            self._g65(vals, wobj)
            return
        for code, w in events_g:
            out.append(Event(g_name(code), FANUC_EVENT_G.get(code, "not simulated"), line))
        # ---- 1. feed mode, F, S, T (LinuxCNC's order of execution)
        fm = groups.get(5)
        if fm is not None:
            self.feed_mode = fm
            if fm == 950:
                out.append(Event("G95", "feed per revolution: feeds converted with the "
                                        "programmed S", line))
        if "F" in vals:
            f = vals["F"]
            if self.feed_mode == 930:
                self._inverse_f = f
            else:
                new = f * self.u
                if new != self.feed:
                    self.feed = new
                    out.append(FeedRate(self._feed_out(), line))
        if "S" in vals:
            s = vals["S"]
            if s != self.speed:
                self.speed = s
                if self.spindle_dir != "off" and 107 not in mgroups:
                    out.append(Spindle(self.spindle_dir, s, line))
        if "T" in vals:
            self.tool_selected = int(vals["T"])
            if self.lathe:
                # lathe turret: T0101 indexes tool 1 (offset 01) at once, no M6
                self.tool_selected = self.tool_in_spindle = self.tool_selected // 100
                out.append(ToolChange(self.tool_selected, tuple(self.pos), line))
        # ---- 2. M6, spindle, coolant, other M codes
        if mgroups.get(106) == 6:
            self.tool_in_spindle = self.tool_selected
            out.append(ToolChange(self.tool_selected, tuple(self.pos), line))
        elif mgroups.get(106) == 61:
            self.tool_in_spindle = int(vals.get("Q", 0))
        sp = mgroups.get(107)
        if sp is not None:
            self.spindle_dir = {3: "cw", 4: "ccw", 5: "off"}[sp]
            out.append(Spindle(self.spindle_dir, self.speed, line))
        cl = mgroups.get(108)
        if cl is not None:
            for code in (cl, mgroups.get(1080)):
                if code == 7:
                    self.mist = True
                elif code == 8:
                    self.flood = True
                elif code == 9:
                    self.mist = self.flood = False
            out.append(Coolant(self.mist, self.flood, line))
        for code, w in m_events:
            out.append(Event(f"M{code}", "machine-specific M code (no motion)", line))
        if 109 in mgroups:
            out.append(Event(f"M{mgroups[109]}", "override switches", line))
        # ---- 3. dwell, plane, units, comp, tool length, work system, path, distance, retract
        g0 = groups.get(0)
        if g0 == 40:
            out.append(Dwell(self._dwell_seconds(vals, wobj), tuple(self.pos), line))
        pl = groups.get(2)
        if pl is not None:
            if pl not in PLANE_OF:
                raise self._err(f"{g_name(pl)} (UVW planes) is not supported")
            self.plane = PLANE_OF[pl]
        un = groups.get(6)
        if un is not None:
            self.inch = un == 200
            self.u = 25.4 if self.inch else 1.0
        cc = groups.get(7)
        if cc is not None:
            self._cutter_comp(cc, vals)
        tl = groups.get(8)
        if tl is not None:
            self._tool_length(tl, vals)
        ws = groups.get(12)
        if ws is not None:
            self.system = WORK_SYSTEMS[ws / 10]
            self._update_offsets()
        pc = groups.get(13)
        if pc is not None:
            detail = "exact path" if pc == 610 else "exact stop" if pc == 611 else " ".join(
                f"{k}{vals[k]:g}" for k in ("P", "Q") if k in vals) or "blending"
            out.append(Event(g_name(pc), detail, line))
        dm = groups.get(3)
        if dm is not None:
            self.absolute = dm == 900
        am = groups.get(4)
        if am is not None:
            self.arc_absolute = am == 901
        rm = groups.get(10)
        if rm is not None and self.lathe:
            self.feed_mode = 940 if rm == 980 else 950
        elif rm is not None:
            self.retract_to_r = rm == 990
        lm = groups.get(15)
        if lm is not None:
            self.diameter_mode = lm == 70
        if 14 in groups:
            out.append(Event(g_name(groups[14]), "spindle speed mode", line))
        # ---- 4. non-modal codes that use axis words, then motion
        has_axes = not _AXIS_SET.isdisjoint(vals) or ("@" in vals or "^" in vals)
        if self.fanuc and ("U" in vals or "W" in vals or "V" in vals) and not events_g:
            has_axes = True
        g53 = False
        if g0 is not None and g0 != 40:
            if g0 == 530:
                g53 = True
            else:
                if has_axes and 1 in groups and groups[1] != 800:
                    raise self._err(f"{g_name(g0)} and {g_name(groups[1])} both use the axis "
                                    "words of this line")
                self._non_modal(g0, vals)
                has_axes = False
        motion = groups.get(1)
        if 9 in groups:           # Fanuc G80 beside G0/G1: cancel the cycle, then move
            if motion is None:
                motion = 800
            elif self.motion in CYCLES:
                self.motion = None
        if motion is not None:
            if motion == 800:
                self.motion = None
                self.cycle_il = None
                if has_axes:
                    raise self._err("axis words with G80 (no motion mode to use them)")
            else:
                prev = self.motion
                self.motion = motion
                if motion not in CYCLES:
                    self.cycle_il = None
                if not events_g:
                    self._move(motion, vals, wobj, g53, prev)
        elif (has_axes or self.motion in (20, 30) and not _ijk_free(vals, self.plane)) \
                and not events_g:
            # (LinuxCNC 2.9 also repeats a modal arc for in-plane centre offsets alone, `J1`;
            # a modal cycle needs axis words)
            if self.motion is None:
                raise self._err("axis words without a motion mode (no G0/G1/G2/G3 yet)",
                                hint="LinuxCNC: 'Cannot use axis values without a g code that "
                                     "uses them'")
            self._move(self.motion, vals, wobj, g53, self.motion)
        elif g53:
            pass
        # ---- 5. stops and program end, subprogram flow
        stop = mgroups.get(104)
        for code, w in m_flow:
            self._fanuc_flow(code, vals)
        if stop is not None:
            if stop in (0, 1, 60):
                out.append(Event(f"M{stop}", {0: "program stop", 1: "optional stop",
                                              60: "pallet change pause"}[stop], line))
            else:
                self._program_end(f"M{stop}")

    # ------------------------------------------------------------------------------ helpers
    def _feed_out(self) -> float:
        if self.feed_mode == 950:
            return self.feed * self.speed
        return self.feed

    def _update_offsets(self) -> None:
        w = self.work[self.system]
        g92, tlo = self.g92, self.tlo
        self.off = [w[i] + g92[i] + tlo[i] for i in range(6)]

    def _eval(self, expr, col: int = 0) -> float:
        from gcode.expressions import evaluate
        try:
            return float(evaluate(expr, self._get_param, exists=self._exists))
        except GCodeError as exc:
            if exc.line:
                raise
            raise self._err(exc.message, col) from None
        except (ZeroDivisionError, OverflowError, ValueError) as exc:
            raise self._err(f"cannot evaluate expression: {exc}", col) from None

    def _exists(self, name) -> bool:
        name = str(name).lower()
        return name in self.named

    def _param_number(self, ref, col: int = 0) -> "int | str":
        if isinstance(ref, str):
            return ref
        if isinstance(ref, Num):
            v = ref.value
        elif isinstance(ref, float | int):
            v = float(ref)
        else:
            v = self._eval(ref, col)
        n = round(v)
        if abs(v - n) > 1e-4 or n < 0:
            raise self._err(f"parameter number #{v:g} is not a whole number", col)
        return n

    def _get_param(self, ref) -> float:
        if isinstance(ref, str):
            key = ref.lower()
            if key in self.named:
                return self.named[key]
            sysval = self._named_system(key)
            if sysval is not None:
                return sysval
            raise GCodeError(f"named parameter #<{ref}> is not defined")
        if not isinstance(ref, int):
            ref = self._param_number(ref)
        if ref in self.params:
            return self.params[ref]
        return self._system_param(ref)

    def _named_system(self, key: str) -> "float | None":
        axes = {"_x": 0, "_y": 1, "_z": 2, "_a": 3, "_b": 4, "_c": 5}
        if key in axes:
            i = axes[key]
            return (self.pos[i] - self.off[i]) / (self.u if i < 3 else 1.0)
        if key == "_value":
            return 0.0
        return None

    def _system_param(self, n: int) -> float:
        u = self.u
        if 5161 <= n <= 5166:
            i = n - 5161
            return self.g28[i] / (u if i < 3 else 1.0)
        if 5181 <= n <= 5186:
            i = n - 5181
            return self.g30[i] / (u if i < 3 else 1.0)
        if 5211 <= n <= 5216:
            i = n - 5211
            return self.g92[i] / (u if i < 3 else 1.0)
        if n == 5220:
            return float(self.system)
        if 5221 <= n <= 5400 and (n - 5221) % 20 < 6:
            system = (n - 5221) // 20 + 1
            i = (n - 5221) % 20
            if system <= 9:
                return self.work[system][i] / (u if i < 3 else 1.0)
        if n == 5400:
            return float(self.tool_in_spindle or 0)
        if 5420 <= n <= 5425:
            i = n - 5420
            return (self.pos[i] - self.off[i]) / (u if i < 3 else 1.0)
        if self.fanuc:
            if 5001 <= n <= 5006 or 5041 <= n <= 5046:   # block end / current, work coords
                i = (n - 5001) % 40
                return (self.pos[i] - self.off[i]) / (u if i < 3 else 1.0)
            if 5021 <= n <= 5026:                      # machine coordinates
                i = n - 5021
                return self.pos[i] / (u if i < 3 else 1.0)
            if n == 4001:
                return float(self.motion or 0) / 10
            if n == 4003:
                return 90.0 if self.absolute else 91.0
            if n == 4006:
                return 20.0 if self.inch else 21.0
            if n == 4014:
                return 53.0 + self.system
            if n == 4109:
                return self.feed / u
            if n == 4120:
                return float(self.tool_in_spindle or 0)
        return 0.0

    def _assign(self, assignments) -> None:
        # LinuxCNC: all right-hand sides are evaluated before any parameter is set
        values = [(self._param_number(a.target.ref, a.col), self._eval(a.value, a.col), a.col)
                  for a in assignments]
        for key, value, col in values:
            self._set_param(key, value, col)

    def _set_param(self, key, value: float, col: int = 0) -> None:
        if isinstance(key, str):
            self.named[key.lower()] = value
            return
        if self.fanuc and key == 3000:
            raise self._err(f"program alarm #3000 = {value:g}", col)
        if key == 0 and self.fanuc:
            raise self._err("#0 (vacant) cannot be assigned", col)
        if key > 5602 and not self.fanuc:
            raise self._err(f"parameter #{key} out of range (1..5602)", col)
        self.params[key] = value

    # ------------------------------------------------------------------------------ motion
    def _target(self, vals: dict, g53: bool = False) -> list:
        t = self.pos[:]
        u = self.u
        off = self.off
        absolute = self.absolute
        if g53:
            if not absolute:
                raise self._err("G53 cannot be used in incremental distance mode (G91)")
            for letter, v in vals.items():
                i = AXIS_INDEX.get(letter)
                if i is not None:
                    t[i] = v * u if i < 3 else v
            return t
        for letter, v in vals.items():
            i = AXIS_INDEX.get(letter)
            if i is None:
                continue
            if i < 3:
                v *= u
                if i == 0 and self.diameter_mode:
                    v /= 2.0
            t[i] = v + off[i] if absolute else t[i] + v
        if self.fanuc:
            for letter, i in (("U", 0), ("V", 1), ("W", 2)):
                if letter in vals:
                    t[i] += vals[letter] * u
        if "@" in vals or "^" in vals:
            if absolute:
                px, py = self.pos[0] - off[0], self.pos[1] - off[1]
                rad = vals["@"] * u if "@" in vals else math.hypot(px, py)
                ang = vals["^"] if "^" in vals else math.degrees(math.atan2(py, px))
                t[0] = rad * math.cos(math.radians(ang)) + off[0]
                t[1] = rad * math.sin(math.radians(ang)) + off[1]
            else:
                rad = vals.get("@", 0.0) * u
                ang = math.radians(vals.get("^", 0.0))
                t[0] = self.pos[0] + rad * math.cos(ang)
                t[1] = self.pos[1] + rad * math.sin(ang)
        return t

    def _move(self, motion: int, vals: dict, wobj: dict, g53: bool, prev) -> None:
        line = self.line
        if motion == 0:
            end = self._target(vals, g53)
            self.out.append(Rapid(tuple(self.pos), tuple(end), line, "g53" if g53 else "g0"))
            self.pos = end
            return
        if motion in CYCLES:
            self._cycle(motion, vals, wobj, prev)
            return
        if g53 and motion != 10:
            raise self._err("G53 can only be used with G0 or G1")
        feed, inverse = self._move_feed(vals) if motion != 331 else (0.0, False)
        if motion == 10:
            end = self._target(vals, g53)
            if inverse:
                feed = math.dist(self.pos[:3], end[:3]) * feed or \
                    math.dist(self.pos[3:], end[3:]) * feed
            self.out.append(Feed(tuple(self.pos), tuple(end), feed, line, "g1", inverse))
            self.pos = end
        elif motion in (20, 30):
            self._arc(motion == 20, vals, feed, inverse)
        elif motion in (50, 51):
            self._spline(motion, vals, feed, inverse)
        elif motion == 331:
            self._rigid_tap(vals)
        else:
            raise self._err(f"{g_name(motion)} motion is not supported")

    def _move_feed(self, vals: dict) -> tuple[float, bool]:
        if self.feed_mode == 930:
            if "F" not in vals:
                raise self._err("inverse time feed (G93) needs an F word on every feed move")
            return vals["F"], True
        feed = self._feed_out()
        if feed <= 0.0:
            if not self.lenient:
                raise self._err("cannot do a feed move with zero feed rate (no F word yet)",
                                hint="LinuxCNC refuses this; other controllers may use a "
                                     "default (try --dialect grbl or fanuc)")
            if not self.warned_missing_feed:
                self.warned_missing_feed = True
                self.out.append(Event("F", "feed move with no feed rate programmed; using "
                                      f"{self.settings.missing_feed_mm_min:g} mm/min", self.line))
            feed = self.settings.missing_feed_mm_min
        return feed, False

    def _arc(self, clockwise: bool, vals: dict, feed: float, inverse: bool) -> None:
        plane = self.plane
        a, b = PLANE_AXES[plane]
        c = PLANE_NORMAL[plane]
        start = self.pos
        end = self._target(vals)
        la, lb, lc = ARC_OFFSET_LETTERS[plane]
        turns = 1
        if "P" in vals:
            p = vals["P"]
            turns = round(p)
            if abs(p - turns) > 1e-6 or turns < 1:
                raise self._err(f"arc P (number of turns) must be a whole number >= 1 (P{p:g})")
        if lc in vals and vals[lc] != 0.0:
            if not self.lenient:
                raise self._err(f"{lc} word given for an arc in the {plane.upper()} plane")
            self.out.append(Event(lc, f"{lc} word ignored on an arc in the {plane.upper()} plane",
                                  self.line))
        try:
            if "R" in vals:
                if la in vals or lb in vals:
                    raise self._err("arc with both R and I/J/K words")
                center = arcs.center_r((start[a], start[b]), (end[a], end[b]), vals["R"] * self.u,
                                       clockwise, inch=self.inch)
            else:
                if la not in vals and lb not in vals:
                    raise self._err(f"arc needs {la}/{lb} centre offsets or R in the "
                                    f"{plane.upper()} plane")
                ia = vals.get(la, 0.0) * self.u
                ib = vals.get(lb, 0.0) * self.u
                if self.arc_absolute:
                    ca = (ia + self.off[a]) if la in vals else start[a]
                    cb = (ib + self.off[b]) if lb in vals else start[b]
                else:
                    ca, cb = start[a] + ia, start[b] + ib
                center = arcs.center_ijk((start[a], start[b]), (end[a], end[b]), (ca, cb),
                                         inch=self.inch)
        except arcs.ArcError as exc:
            raise self._err(str(exc)) from None
        cpose = list(start)
        cpose[a], cpose[b] = center
        arc = new_arc(tuple(start), tuple(end), tuple(cpose), plane, clockwise, turns, feed,
                      self.line, inverse)
        if inverse:
            length = arcs.arc_length_mm((start[a], start[b]), center, arc.sweep_rad,
                                        end[c] - start[c])
            arc = Arc(arc.start, arc.end, arc.center, plane, clockwise, turns, length * feed,
                      self.line, True)
        self.out.append(arc)
        self.pos = end

    def _rigid_tap(self, vals: dict) -> None:
        """G33.1 rigid tapping (LinuxCNC RIGID_TAP): feed along Z to the bottom at pitch K x
        spindle speed, reverse, and feed back out to the start (origin ``"g33.1"``)."""
        if "K" not in vals:
            raise self._err("G33.1 needs K (thread pitch)")
        start = self.pos[:]
        bottom = self._target(vals)
        feed = vals["K"] * self.u * self.speed
        if feed <= 0.0:
            raise self._err("G33.1 needs the spindle speed S and a positive pitch K")
        self.out.append(Feed(tuple(start), tuple(bottom), feed, self.line, "g33.1"))
        if self.spindle_dir != "off":
            self.out.append(Spindle("ccw" if self.spindle_dir == "cw" else "cw", self.speed,
                                    self.line))
        self.out.append(Feed(tuple(bottom), tuple(start), feed, self.line, "g33.1"))
        if self.spindle_dir != "off":
            self.out.append(Spindle(self.spindle_dir, self.speed, self.line))

    def _spline(self, motion: int, vals: dict, feed: float, inverse: bool) -> None:
        """G5 (cubic) / G5.1 (quadratic) splines in XY, as chords (origin ``"g5"``/``"g5.1"``):
        the motion contract has no spline segment, and LinuxCNC itself prints only NURBS_FEED."""
        if self.plane != "xy":
            raise self._err(f"{g_name(motion)} splines need the XY plane (G17)")
        start = self.pos[:]
        end = self._target(vals)
        u = self.u
        if motion == 51:
            if "I" not in vals and "J" not in vals:
                raise self._err("G5.1 needs I and/or J (control point offset)")
            c1 = (start[0] + vals.get("I", 0.0) * u, start[1] + vals.get("J", 0.0) * u)

            def point(t):
                s = 1 - t
                return (s * s * start[0] + 2 * s * t * c1[0] + t * t * end[0],
                        s * s * start[1] + 2 * s * t * c1[1] + t * t * end[1])
        else:
            if not ("P" in vals and "Q" in vals):
                raise self._err("G5 needs P and Q (second control point offset)")
            c1 = (start[0] + vals.get("I", 0.0) * u, start[1] + vals.get("J", 0.0) * u)
            c2 = (end[0] + vals["P"] * u, end[1] + vals["Q"] * u)

            def point(t):
                s = 1 - t
                return (s ** 3 * start[0] + 3 * s * s * t * c1[0] + 3 * s * t * t * c2[0]
                        + t ** 3 * end[0],
                        s ** 3 * start[1] + 3 * s * s * t * c1[1] + 3 * s * t * t * c2[1]
                        + t ** 3 * end[1])
        pieces = 8
        origin = g_name(motion).lower()
        prev = start
        for k in range(1, pieces + 1):
            t = k / pieces
            if k == pieces:
                nxt = end[:]
            else:
                x, y = point(t)
                nxt = start[:]
                nxt[0], nxt[1] = x, y
                for i in range(2, 6):
                    nxt[i] = start[i] + (end[i] - start[i]) * t
            self.out.append(Feed(tuple(prev), tuple(nxt), feed, self.line, origin, inverse))
            prev = nxt
        self.pos = end

    def _cycle(self, code: int, vals: dict, wobj: dict, prev) -> None:
        a, b = PLANE_AXES[self.plane]
        c = PLANE_NORMAL[self.plane]
        letters = AXIS_LETTERS
        la, lb, lc = letters[a], letters[b], letters[c]
        u = self.u
        first = prev != code
        if lc in vals:
            self.cycle_z = vals[lc] * u
        elif first:
            raise self._err(f"{lc} value unspecified in {g_name(code)} canned cycle "
                            f"({self.plane.upper()} plane)")
        if "R" in vals:
            self.cycle_r = vals["R"] * u
        elif self.cycle_r is None or first and not self.lenient:
            if self.cycle_r is None:
                raise self._err(f"R clearance plane unspecified in {g_name(code)} canned cycle")
        if code in (820, 860, 890, 840):
            if "P" in vals:
                self.cycle_p = self._seconds(vals["P"], wobj.get("P"))
            elif first and code != 840:
                raise self._err(f"dwell time P missing with {g_name(code)}")
            elif first:
                self.cycle_p = 0.0
        if code in (730, 830):
            if "Q" in vals:
                self.cycle_q = vals["Q"] * u
            elif first:
                raise self._err(f"Q (peck depth) missing with {g_name(code)}")
        repeats = vals.get("L", vals.get("K", 1.0) if self.fanuc else 1.0)
        if repeats != int(repeats):
            raise self._err("canned cycle repeat count L must be a whole number")
        feed, inverse = self._move_feed(vals)
        if self.diameter_mode and "X" in vals:
            raise self._err("canned cycles in lathe diameter mode (G7) are not supported")
        call = cycles.CycleCall(
            code, vals[la] * u if la in vals else None, vals[lb] * u if lb in vals else None,
            self.cycle_z, self.cycle_r, int(repeats), self.cycle_q, self.cycle_p,
            vals["@"] * u if "@" in vals else None, vals.get("^"))
        if self.cycle_il is None:
            self.cycle_il = self.pos[c]
        try:
            cycles.expand(call, self.pos, self.off, (a, b, c), self.absolute, self.retract_to_r,
                          feed, (self.spindle_dir, self.speed), self.line, self.out, inverse,
                          self.cycle_il)
        except cycles.CycleError as exc:
            raise self._err(str(exc)) from None

    # ---------------------------------------------------------------------- non-modal codes
    def _dwell_seconds(self, vals: dict, wobj: dict) -> float:
        if self.fanuc and "X" in vals:
            return vals["X"]
        if self.fanuc and "U" in vals:
            return vals["U"]
        if "P" not in vals:
            raise self._err("G4 dwell needs a P word (time)")
        return self._seconds(vals["P"], wobj.get("P"))

    def _seconds(self, p: float, word) -> float:
        if self.fanuc and self.settings.fanuc_dwell_ms and word is not None:
            text = word.text or ""
            if "." not in text and word.value.__class__ is float:
                return p / 1000.0
        if p < 0:
            raise self._err("negative dwell time")
        return p

    def _non_modal(self, code: int, vals: dict) -> None:
        u = self.u
        line = self.line
        if code == 100:
            self._g10(vals)
        elif code in (280, 300):
            stored = self.g28 if code == 280 else self.g30
            origin = "g28" if code == 280 else "g30"
            named = [AXIS_INDEX[k] for k in AXIS_LETTERS if k in vals]
            mid = self._target(vals)
            self.out.append(Rapid(tuple(self.pos), tuple(mid), line, origin))
            end = mid[:]
            for i in (named or range(6)):
                end[i] = stored[i]
            self.out.append(Rapid(tuple(mid), tuple(end), line, origin))
            self.pos = end
        elif code in (281, 301):
            target = self.g28 if code == 281 else self.g30
            target[:] = self.pos
        elif code == 920:
            if not any(k in vals for k in AXIS_LETTERS):
                raise self._err("G92 needs at least one axis word")
            for letter, v in vals.items():
                i = AXIS_INDEX.get(letter)
                if i is None:
                    continue
                v = v * u if i < 3 else v
                self.g92[i] = self.pos[i] - self.work[self.system][i] - self.tlo[i] - v
            self.g92_saved = self.g92[:]
            self._update_offsets()
        elif code in (921, 922):
            self.g92 = [0.0] * 6
            if code == 921:
                self.g92_saved = [0.0] * 6
            self._update_offsets()
        elif code == 923:
            self.g92 = self.g92_saved[:]
            self._update_offsets()
        elif code == 520:
            raise self._err("G52 (local coordinate system) is not supported")
        else:
            raise self._err(f"{g_name(code)} is not supported")

    def _g10(self, vals: dict) -> None:
        u = self.u
        ell = vals.get("L")
        if ell is None:
            raise self._err("G10 needs an L word (L1, L2, L10, L20)")
        p = vals.get("P", 0.0)
        if ell in (2, 20):
            system = int(p) if p else self.system
            if not 1 <= system <= 9:
                raise self._err(f"G10 L{ell:g} P{p:g}: work system number must be 0..9")
            if vals.get("R", 0.0):
                raise self._err("G10 L2 R (coordinate system rotation) is not supported")
            offs = self.work[system]
            for letter, v in vals.items():
                i = AXIS_INDEX.get(letter)
                if i is None:
                    continue
                v = v * u if i < 3 else v
                if ell == 2:
                    offs[i] = v
                else:
                    offs[i] = self.pos[i] - self.g92[i] - self.tlo[i] - v
            self._update_offsets()
        elif ell in (1, 10, 11):
            tool = int(p)
            old = self.settings.tool(tool)
            z = vals.get("Z", old.z_offset_mm / u) * u
            x = vals.get("X", old.x_offset_mm / u) * u
            d = vals["R"] * 2 * u if "R" in vals else old.diameter_mm
            self.settings.tools[tool] = Tool(tool, z, x, d)
        else:
            raise self._err(f"G10 L{ell:g} is not supported")

    def _tool_length(self, code: int, vals: dict) -> None:
        if code == 490:
            self.tlo = [0.0] * 6
        elif code == 430:
            h = int(vals["H"]) if "H" in vals else self.tool_in_spindle
            if h is None:
                h = 0
            tool = self.settings.tool(h)
            self.tlo = [tool.x_offset_mm, 0.0, tool.z_offset_mm, 0.0, 0.0, 0.0]
        elif code in (431, 432):
            base = self.tlo[:] if code == 432 else [0.0] * 6
            for letter, i in (("X", 0), ("Y", 1), ("Z", 2), ("I", 0), ("K", 2)):
                if letter in vals:
                    base[i] += vals[letter] * self.u
            self.tlo = base
            for k in AXIS_LETTERS:
                vals.pop(k, None)
        self._update_offsets()

    def _cutter_comp(self, code: int, vals: dict) -> None:
        self.cutter_comp = code
        if code == 400:
            return
        d = vals.get("D")
        number = int(d) if d is not None else self.tool_in_spindle
        radius = self.settings.tool(number or 0).diameter_mm / 2 if number is not None else 0.0
        if code in (411, 421):
            radius = (d or 0.0) * self.u / 2
        if radius and self.settings.cutter_radius_warning:
            self.out.append(Event(g_name(code), f"cutter radius compensation of {radius:g} mm "
                                  "is not applied (path is the programmed one)", self.line))

    def _program_end(self, code: str) -> None:
        self.out.append(ProgramEnd(code, tuple(self.pos), self.line))
        raise _Stop()

    # ------------------------------------------------------------------- LinuxCNC O-words
    def _label(self, ow) -> str:
        lab = ow.label
        if isinstance(lab, int):
            return str(lab)
        if isinstance(lab, float):
            return str(int(lab))
        if isinstance(lab, str):
            return lab.lower().strip("<>").replace(" ", "")
        return str(int(self._eval(lab, ow.col)))

    def _oword(self, ow) -> None:
        kw = ow.keyword
        label = self._label(ow)
        line = self.line
        ctl = self.controls
        if kw == "sub":
            end = self._scan(lambda b: b.oword is not None and b.oword.keyword == "endsub"
                             and self._label(b.oword) == label, f"o{label} endsub")
            self.next_line = end + 1
        elif kw == "call":
            args = [self._eval(a, ow.col) for a in ow.args]
            self._call_oword(label, args)
        elif kw in ("endsub", "return"):
            if not self.frames or self.frames[-1].kind != "oword":
                raise self._err(f"o{label} {kw} outside a subroutine call")
            value = ow.args[0] if ow.args else ow.condition
            if value is not None:
                self.named["_value"] = self._eval(value, ow.col)
            self._return()
        elif kw == "if":
            taken = bool(self._eval(ow.condition, ow.col))
            ctl.append(Control("if", label, line, taken=taken))
            if not taken:
                self._skip_branch(label)
        elif kw in ("elseif", "else"):
            top = self._top("if", label, kw)
            if top.taken:
                self.next_line = self._scan(self._is(label, ("endif",)), f"o{label} endif")
            elif kw == "else" or self._eval(ow.condition, ow.col):
                top.taken = True
            else:
                self._skip_branch(label)
        elif kw == "endif":
            self._top("if", label, kw)
            ctl.pop()
        elif kw == "do":
            if ctl and ctl[-1].kind == "do" and ctl[-1].line == line:
                return
            ctl.append(Control("do", label, line))
        elif kw == "while":
            if ctl and ctl[-1].kind == "do" and ctl[-1].label == label:
                top = ctl[-1]
                if self._eval(ow.condition, ow.col):
                    self._count(top)
                    self.next_line = top.line + 1
                else:
                    ctl.pop()
                return
            if ctl and ctl[-1].kind == "while" and ctl[-1].line == line:
                top = ctl[-1]
                self._count(top)
            else:
                top = Control("while", label, line)
                ctl.append(top)
            if not self._eval(ow.condition, ow.col):
                ctl.pop()
                self.next_line = self._scan(self._is(label, ("endwhile",)),
                                            f"o{label} endwhile") + 1
        elif kw == "endwhile":
            top = self._top("while", label, kw)
            self.next_line = top.line
        elif kw == "repeat":
            n = int(round(self._eval(ow.condition, ow.col))) if ow.condition is not None else 0
            if n <= 0:
                self.next_line = self._scan(self._is(label, ("endrepeat",)),
                                            f"o{label} endrepeat") + 1
            else:
                ctl.append(Control("repeat", label, line, count=n))
        elif kw == "endrepeat":
            top = self._top("repeat", label, kw)
            top.count -= 1
            self._count(top, limit_only=True)
            if top.count > 0:
                self.next_line = top.line + 1
            else:
                ctl.pop()
        elif kw in ("break", "continue"):
            while ctl and not (ctl[-1].label == label and ctl[-1].kind in
                               ("while", "do", "repeat")):
                ctl.pop()
            if not ctl:
                raise self._err(f"o{label} {kw} outside a loop with that label")
            top = ctl[-1]
            ends = {"while": "endwhile", "repeat": "endrepeat", "do": "while"}[top.kind]
            if kw == "break":
                ctl.pop()
                self.next_line = self._scan(self._is(label, (ends,)), f"o{label} {ends}") + 1
            elif top.kind == "while":
                self.next_line = top.line
            else:
                self.next_line = self._scan(self._is(label, (ends,)), f"o{label} {ends}")
        else:
            raise self._err(f"o-word keyword {kw!r} is not supported")

    def _is(self, label: str, keywords: tuple):
        def match(b: Block) -> bool:
            ow = b.oword
            return ow is not None and ow.keyword in keywords and self._label(ow) == label
        return match

    def _top(self, kind: str, label: str, kw: str) -> Control:
        ctl = self.controls
        if not ctl or ctl[-1].kind != kind or ctl[-1].label != label:
            raise self._err(f"o{label} {kw} without a matching o{label} {kind}")
        return ctl[-1]

    def _count(self, ctrl: Control, limit_only: bool = False) -> None:
        ctrl.count += 0 if limit_only else 1
        if not limit_only and ctrl.count > self.settings.loop_limit:
            raise GCodeError(
                f"loop o{ctrl.label} {ctrl.kind} ran more than {self.settings.loop_limit} "
                "iterations: stopped as a runaway loop (Settings.loop_limit)",
                file=self.reader.source.name, line=ctrl.line,
                source_line=self._line_text(ctrl.line))
        if limit_only and ctrl.count > self.settings.loop_limit:
            raise GCodeError(f"repeat of more than {self.settings.loop_limit} iterations",
                             file=self.reader.source.name, line=ctrl.line)

    def _line_text(self, line: int) -> "str | None":
        getter = getattr(self.reader.source, "line_text", None)
        try:
            return getter(line) if getter else None
        except Exception:  # noqa: BLE001 - only for the message
            return None

    def _skip_branch(self, label: str) -> None:
        end = self._scan(self._is(label, ("elseif", "else", "endif")), f"o{label} endif")
        blk = self.reader.block(end)
        ow = blk.oword
        if ow.keyword == "endif":
            self.controls.pop()
            self.next_line = end + 1
        elif ow.keyword == "else":
            self.controls[-1].taken = True
            self.next_line = end + 1
        else:
            self.next_line = end   # evaluate the elseif

    def _scan(self, match, what: str) -> int:
        """The line of the next block (after the current line) for which ``match`` holds."""
        n = self.line + 1
        reader = self.reader
        while True:
            blk = reader.block(n)
            if blk is None:
                raise self._err(f"no {what} found for this line before the end of the file")
            if blk.__class__ is Block and match(blk):
                return n
            n += 1

    def _call_oword(self, label: str, args: list) -> None:
        reader = self.reader
        start = reader.sub_line(label)
        if start is None:
            reader = self._external_sub(label)
            start = reader.sub_line(label)
            if start is None:
                raise self._err(f"subroutine file for o<{label}> does not define o<{label}> sub")
        saved = {n: self.params[n] for n in range(1, 31) if n in self.params}
        saved_named = {k: v for k, v in self.named.items() if not k.startswith("_")}
        self._push(Frame(self.reader, self.line + 1, self.line, saved, saved_named, label,
                         kind="oword"))
        for n in range(1, 31):
            self.params.pop(n, None)
        for n, v in enumerate(args[:30], 1):
            self.params[n] = v
        self.named = {k: v for k, v in self.named.items() if k.startswith("_")}
        self.reader = reader
        self.next_line = start + 1

    def _external_sub(self, label: str) -> LineReader:
        from gcode.source import Source
        if self.folder is None or not label or any(ch in label for ch in "/\\") or ".." in label:
            raise self._err(f"unknown subroutine o<{label}> (not defined in this file)")
        for name in (f"{label}.ngc", f"{label}.nc"):
            path = self.folder / name
            if path.is_file():
                return LineReader(Source.from_path(path), self.parse, self.dialect)
        raise self._err(f"unknown subroutine o<{label}>: not in this file nor {label}.ngc in "
                        f"{self.folder}")

    def _push(self, frame: Frame) -> None:
        if len(self.frames) >= self.settings.call_depth_limit:
            raise self._err(f"subprogram calls nested deeper than "
                            f"{self.settings.call_depth_limit} (runaway recursion?)")
        frame.controls = self.controls
        self.frames.append(frame)
        self.controls = []

    def _return(self, goto_n: "int | None" = None) -> None:
        frame = self.frames[-1]
        if frame.repeats_left > 0:
            frame.repeats_left -= 1
            self.controls = []
            self.next_line = frame.start_line
            return
        self.frames.pop()
        if frame.kind in ("oword", "g65"):
            for n in range(1, 34 if frame.kind == "g65" else 31):
                self.params.pop(n, None)
            self.params.update(frame.saved_locals)
        if frame.kind == "oword":
            self.named = {k: v for k, v in self.named.items() if k.startswith("_")}
            self.named.update(frame.saved_named)
        self.controls = frame.controls
        self.reader = frame.reader
        self.next_line = frame.return_line
        if goto_n is not None:
            self.next_line = self._n_line(goto_n, frame.call_line)

    # ------------------------------------------------------------------- Fanuc macro B
    def _macro(self, m) -> None:
        kind = m.kind
        ctl = self.controls
        if kind == "if_goto":
            if self._eval(m.condition, m.col):
                self._goto(int(round(self._eval(m.target, m.col))))
        elif kind == "goto":
            self._goto(int(round(self._eval(m.target, m.col))))
        elif kind == "if_then":
            if self._eval(m.condition, m.col) and m.then is not None:
                self._assign([m.then])
        elif kind in ("while", "do"):
            if ctl and ctl[-1].kind == "fanuc_while" and ctl[-1].line == self.line:
                self._count(ctl[-1])
            else:
                ctl.append(Control("fanuc_while", m.loop_id, self.line))
            if kind == "while" and not self._eval(m.condition, m.col):
                ctl.pop()
                self.next_line = self._scan(
                    lambda b: b.macro is not None and b.macro.kind == "end"
                    and b.macro.loop_id == m.loop_id, f"END{m.loop_id}") + 1
        elif kind == "end":
            if not ctl or ctl[-1].kind != "fanuc_while" or ctl[-1].label != m.loop_id:
                raise self._err(f"END{m.loop_id} without a matching DO{m.loop_id}")
            self.next_line = ctl[-1].line
        else:
            raise self._err(f"macro statement {kind!r} is not supported")

    def _n_line(self, n: int, after: int) -> int:
        lines = self.reader.n_lines(n)
        if not lines:
            raise self._err(f"no block N{n} to jump to")
        for ln in lines:
            if ln > after:
                return ln
        return lines[0]

    def _goto(self, n: int) -> None:
        target = self._n_line(n, self.line)
        if target <= self.line:
            count = self.goto_counts.get(target, 0) + 1
            self.goto_counts[target] = count
            if count > self.settings.loop_limit:
                raise self._err(f"GOTO N{n} jumped back more than {self.settings.loop_limit} "
                                "times: stopped as a runaway loop (Settings.loop_limit)")
        self.controls = [c for c in self.controls if c.line < target]
        self.next_line = target

    def _fanuc_flow(self, code: int, vals: dict) -> None:
        if code == 99:
            if not self.frames:
                self._program_end("M99")
            p = vals.get("P")
            self._return(int(p) if p is not None else None)
            return
        p = vals.get("P")
        if p is None:
            raise self._err(f"M{code} needs a P word (program or sequence number)")
        repeats = int(vals.get("L", vals.get("K", 1)))
        number = int(p)
        if code == 98 and "L" not in vals and number > 9999:
            repeats, number = number // 10000, number % 10000
        if repeats < 1:
            return
        if code == 97:
            start = self._n_line(number, self.line)
        else:
            start = self.reader.program_line(number)
            if start is None:
                raise self._err(f"M98: program O{number} not found in this file", word="M98")
            start += 1
        frame = Frame(self.reader, self.next_line, self.line, {}, {}, None,
                      repeats_left=repeats - 1, start_line=start, kind=f"m{code}")
        self._push(frame)
        self.next_line = start

    def _g65(self, vals: dict, wobj: dict) -> None:
        p = vals.get("P")
        if p is None:
            raise self._err("G65 needs a P word (macro program number)")
        start = self.reader.program_line(int(p))
        if start is None:
            raise self._err(f"G65: program O{int(p)} not found in this file", word="G65")
        repeats = int(vals.get("L", 1))
        saved = {n: self.params[n] for n in range(1, 34) if n in self.params}
        self._push(Frame(self.reader, self.next_line, self.line, saved, {}, None,
                         repeats_left=repeats - 1, start_line=start + 1, kind="g65"))
        for n in range(1, 34):
            self.params.pop(n, None)
        for letter, n in G65_ARGS.items():
            if letter in vals and letter not in ("L", "P"):
                self.params[n] = vals[letter]
        self.next_line = start + 1


__all__ = ["interpret", "read_motion", "Interpreter", "Settings", "ORIGIN", "Binary", "Unary",
           "Param"]
