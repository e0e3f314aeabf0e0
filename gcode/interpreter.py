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
K0 on a G17 arc           error, as rs274 (with a hint)         accepted (FreeCAD writes it)
canned cycle default      G99 (rs274's power-on state)          G98 (Fanuc's power-on state)
axis words, no G yet      error                                 G0 (fanuc/grbl power-on G00)
integer without ``.``     whole units                           fanuc: least increments if
                                                                ``Settings.fanuc_least_incr..``
a word no code uses       error, as rs274 (``word_use``:        fanuc: accepted (E, G65 letters);
                          ``G0 X1e7`` is an unused E word)      grbl: grbl 1.1's error:36 and its
                                                                other block rules (``grbl_rules``)
a move before G20/G21     mm, a ``units`` warning event (the    fanuc: the same (its setting
                          machine's units; rs274: mm)           decides); grbl: mm (power-on G21)
========================  ===================================  ===================================

Control flow: LinuxCNC O-words (sub/call/return/if/elseif/else/while/do/repeat/break/continue) and
Fanuc Custom Macro B (IF..GOTO, IF..THEN, GOTO, WHILE..DO/END, M98/M99, M97, G65) run under the
runaway guards of ``runaway`` (a block bound, loops without progress, call depth); subprogram
files come from ``subprogram_files``. Only the blocks of re-read lines are cached (see ``control``).

Also: canned cycles G73 G81-G86 G89 in any plane (``cycles``), G33.1 rigid tapping (two feeds),
G5/G5.1 splines and G5.2/G5.3 NURBS (as the biarcs LinuxCNC runs, ``splines``), LinuxCNC polar words ``@``/``^``,
G7/G8 diameter mode, Fanuc/Haas lathe programs (X as a diameter, G98/G99 as feed per
minute/revolution, the G71-G75 lathe cycles expanded by ``lathe_cycles`` / ``lathe_block``), G96
constant surface speed (``surface_speed``), LinuxCNC G70-G72 (``linuxcnc_g7x``), G38.2-G38.5 probing (``probe``: a feed to the end point, the probe never trips),
G52 local offsets and G10 L2 R coordinate rotation (``frames``; under a rotation arcs in G17 and
canned cycles in G17 G90 only), G10 L1/L10/L11 tool table writes, G33 and G76 threading
(``threading``; Fanuc/Haas G76: ``fanuc_threading``), Fanuc G70 finishing.
U V W axis words (LinuxCNC dialects) are read and not applied: each such line is a ``"UVW"``
event, which the audit's not-simulated warning counts.

Layout: ``gcode.state`` holds the machine state and the parameters, ``gcode.line_shapes`` the hot
loop, ``gcode.block`` the execution of one parsed block, ``gcode.moves`` the moves (one apply
function per motion kind, shared by every path), ``gcode.control`` the control flow; this module
joins them and runs the loop.

Speed: most CAM lines never reach the parser. :meth:`Interpreter._plain_lines` reads the next
lines of the main program straight from the text while they are literal words: it recognises the
commonest shapes (a G0/G1 move, an arc, a canned-cycle hole) by one regular-expression match
each, other plain lines word by word (:func:`plain_words`'s reading), with the state in locals,
and hands each line's motion, target words and feed to the apply functions of ``gcode.moves``
(``linear_move``, ``Motion._arc``, ``Motion._cycle``). The parser itself (lark) is imported only
when a line needs the grammar. Tests prove the hot paths equal to the parser + general path
(:meth:`Interpreter._execute`, which handles everything else) on every corpus program.

A block that raises changes nothing (grbl's order, ``grbl/gcode.c``): its codes are sorted into
modal groups and the block is checked as a whole before anything runs, and the machine state is
saved before each block and put back, with the block's events dropped, when a check that needs
the move itself (an arc's geometry, a cycle's words) fails while it runs.
"""

from __future__ import annotations

import dataclasses
import os
from itertools import islice
from typing import Iterator

from gcode import dialects
from gcode.block import BlockExecution
from gcode.blocks import Binary, Block, Param, Unary
from gcode.control import ControlFlow
from gcode.lathe_block import LatheExecution
from gcode.errors import GCodeError, GCodeErrors
from gcode.runaway import RunawayError, budget_message
from gcode.line_shapes import (ARC_SHAPE, COMMENT_LINE, CYCLE_SHAPE, PLAIN_SHAPE, HotPath,
                               plain_words)
from gcode.motion import ORIGIN, Event, ProgramEnd, Segment
from gcode.moves import Motion
from gcode.settings import Settings
from gcode.state import MachineState, ProgramStop

# the line shapes under the names the tests know
_PLAIN_SHAPE, _ARC_SHAPE, _CYCLE_SHAPE, _COMMENT_LINE = (PLAIN_SHAPE, ARC_SHAPE, CYCLE_SHAPE,
                                                         COMMENT_LINE)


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
              errors: str = "raise", move_runs: bool = False) -> Iterator[Segment]:
    """Stream the canonical motion of a program (a ``gcode.Source`` or a path).

    The first segment is ``Event("dialect", "<name> (<why>)", 0)`` so a caller can show which
    dialect was used. ``errors="collect"`` keeps going after a bad line where that is sound and
    raises one :class:`GCodeErrors` with all of them at the end; ``"raise"`` stops at the first.
    ``move_runs``: the moves of a drilling cycle's block come as one ``gcode.motion.MoveRun``
    (its ``segments()`` are the segments otherwise streamed): for a consumer that formats them
    at once.
    """
    if errors not in ("raise", "collect"):
        raise ValueError("errors must be 'raise' or 'collect'")
    src = _source_of(source)
    if settings is None:
        settings = Settings()
    else:       # a run writes its tool table (G10 L1): never into the caller's settings
        settings = dataclasses.replace(settings, tools=dict(settings.tools),
                                       work_offsets=dict(settings.work_offsets))
    if dialect == "auto":
        chosen, reason = dialects.detect(src.raw, dialects.normalise(settings.auto_dialect))
    else:
        chosen, reason = dialects.normalise(dialect), "chosen"
    interpreter = Interpreter(src, chosen, settings, errors == "collect", reason)
    interpreter.move_runs = move_runs
    return interpreter.run()


def read_motion(path, **kw) -> list[Segment]:
    """All segments of a program as a list (convenience for small programs and notebooks)."""
    return list(interpret(path, **kw))



class Interpreter(HotPath, BlockExecution, LatheExecution, Motion, ControlFlow, MachineState):
    """The machine state while one program runs, and the loop that runs it. Use :func:`interpret`.

    The parts: ``gcode.state`` (state, parameters), ``gcode.line_shapes`` (the hot loop),
    ``gcode.block`` (one parsed block), ``gcode.moves`` (the moves), ``gcode.control`` (O-words,
    macros, subprograms)."""

    #: False sends every line through the parser and the general path (tests compare the two)
    hot_path = True

    # ------------------------------------------------------------------------------- main loop
    def run(self) -> Iterator[Segment]:
        yield Event("dialect", f"{self.dialect} ({self.reason})", 0)
        if self.lathe:
            yield Event("lathe", "Fanuc/Haas lathe program: X is a diameter, G98/G99 = feed per "
                                 "minute/revolution, lathe cycles G70-G76 expanded", 0)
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
                    p0 = main._pos
                    item = yield from self._plain_lines(
                        islice(lines, max(self.settings.max_blocks - self.executed, 0)))
                    self.executed += main._pos - p0 - (item is not None)
                    if item is None and self.executed >= self.settings.max_blocks:
                        item = next(lines, None)          # the bound, or the end of the file?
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
                if self.comp is not None:
                    try:
                        self._program_end_comp()
                    except GCodeError as exc:
                        self._record(exc)
                out.append(ProgramEnd("EOF", tuple(self.pos), self.line))
                ended = True
            else:
                self.next_line = n + 1
                if blk.__class__ is not Block:          # a parse error
                    self._record(blk)
                    continue
                self.line = n
                self.executed += 1
                saved = self._save()
                try:
                    if self.executed > self.settings.max_blocks:
                        raise RunawayError(budget_message(self.settings.max_blocks,
                                                          self.last_loop),
                                           file=reader.source.name, line=n, source_line=blk.text)
                    if not fast(blk):
                        self.pos_t = None
                        self._execute(blk)
                        self.pos_t = None          # (the general path keeps pos only)
                    frames = self.frames
                    if frames and frames[-1].end_line:
                        self._profile_step(n, reader)   # a G70 shape / G71-G73 profile
                except ProgramStop:
                    ended = True
                except GCodeError as exc:
                    self._rollback(saved)      # a block that raises changes nothing
                    if isinstance(exc, RunawayError):
                        ended = True               # (fatal under errors="collect" too)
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


__all__ = ["interpret", "read_motion", "Interpreter", "Settings", "ORIGIN", "Binary", "Unary",
           "Param", "plain_words"]
