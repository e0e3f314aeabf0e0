"""Program navigation for subprograms, loops and jumps, without holding the program in memory.

A straight program is read once, in order, from the source's line iterator. Control flow (O-word
``call``/``while``/``repeat``, Fanuc ``M98``/``M97``/``G65``/``GOTO``/``WHILE``) needs to go back
or forward: :class:`LineReader` then re-reads lines by number through ``Source.line_text`` (which
keeps only line offsets) and caches the parsed blocks of re-read lines in a bounded cache, so loop
and subprogram bodies are parsed once. Label indexes (``N`` numbers, ``O`` program numbers, O-word
``sub`` labels) are built lazily with one regular-expression pass over the raw bytes, only for
programs that jump.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from gcode.blocks import Block
from gcode.errors import GCodeError

#: Parsed blocks kept for re-read lines (loop and subprogram bodies).
BLOCK_CACHE_SIZE = 8192

_N_LABEL = re.compile(rb"(?im)^[ \t]*(?:/[ \t]*)?N[ \t]*(\d+)")
_O_NUMBER = re.compile(rb"(?im)^[ \t]*(?:N[ \t]*\d+[ \t]*)?[O:][ \t]*(\d+)(?![ \t]*(?:sub|call|if|"
                       rb"while|do|repeat|end|else|return|break|continue))")
_O_SUB = re.compile(rb"(?im)^[ \t]*(?:/[ \t]*)?(?:N[ \t]*\d+[ \t]*)?o[ \t]*(<[^>\r\n]*>|\d+)[ \t]*sub\b")


class LineReader:
    """Blocks of one source by line number: sequential reads stream, jumps re-read."""

    def __init__(self, source, parse, dialect: str):
        self.source = source
        self._parse = parse
        self.dialect = dialect
        # (line_no, text, ...) items; a Source hands out just (line_no, text)
        texts = getattr(source, "numbered_texts", None)
        self._lines = texts() if texts is not None else source.lines()
        self._pos = 0            # last line number taken from the iterator
        self._cache: dict[int, Block] = {}
        self._line_offsets: "list[int] | None" = None
        self._n_index: "dict[int, list[int]] | None" = None
        self._o_index: "dict[int, int] | None" = None
        self._sub_index: "dict[str, int] | None" = None
        self.exhausted = False

    # -- reading ---------------------------------------------------------------------------------
    def block(self, line_no: int) -> "Block | GCodeError | None":
        """The parsed block of ``line_no`` (a GCodeError for a bad line, None past the end)."""
        if line_no == self._pos + 1:
            return self._next()
        if line_no > self._pos:
            while self._pos < line_no - 1:
                if next(self._lines, None) is None:
                    self.exhausted = True
                    return None
                self._pos += 1
            return self._next()
        cached = self._cache.get(line_no)
        if cached is not None:
            return cached
        text = self._line_text(line_no)
        if text is None:
            return None
        result = self._parse_text(text, line_no)
        if len(self._cache) >= BLOCK_CACHE_SIZE:
            self._cache.clear()
        self._cache[line_no] = result
        return result

    def _next(self) -> "Block | GCodeError | None":
        item = next(self._lines, None)
        if item is None:
            self.exhausted = True
            return None
        self._pos = item[0]
        return self._parse_text(item[1], item[0])

    def _parse_text(self, text: str, line_no: int) -> "Block | GCodeError":
        try:
            return self._parse(text, line_no, file=self.source.name, dialect=self.dialect)
        except GCodeError as exc:
            return exc

    def _line_text(self, line_no: int) -> "str | None":
        getter = getattr(self.source, "line_text", None)
        if getter is None:
            return None
        try:
            return getter(line_no)
        except (IndexError, KeyError, ValueError):
            return None

    # -- label indexes -----------------------------------------------------------------------------
    def _line_of_offset(self, offset: int) -> int:
        if self._line_offsets is None:
            raw = self.source.raw
            starts = [0]
            for m in re.finditer(rb"\r\n|\r|\n", raw):
                starts.append(m.end())
            self._line_offsets = starts
        import bisect
        return bisect.bisect_right(self._line_offsets, offset)

    def n_lines(self, n: int) -> list[int]:
        """Line numbers of the blocks labelled ``N<n>`` (for GOTO and M97)."""
        if self._n_index is None:
            index: dict[int, list[int]] = {}
            for m in _N_LABEL.finditer(self.source.raw):
                index.setdefault(int(m.group(1)), []).append(self._line_of_offset(m.start()))
            self._n_index = index
        return self._n_index.get(n, [])

    def program_line(self, number: int) -> "int | None":
        """Line number of the ``O<number>`` program-number line (for M98 / G65)."""
        if self._o_index is None:
            index: dict[int, int] = {}
            for m in _O_NUMBER.finditer(self.source.raw):
                index.setdefault(int(m.group(1)), self._line_of_offset(m.start()))
            self._o_index = index
        return self._o_index.get(number)

    def sub_line(self, label: str) -> "int | None":
        """Line number of ``o<label> sub`` (label lower case, ``<name>`` without brackets)."""
        if self._sub_index is None:
            index: dict[str, int] = {}
            for m in _O_SUB.finditer(self.source.raw):
                key = m.group(1).decode("latin-1").lower().strip("<>").replace(" ", "")
                if key.isdigit():
                    key = str(int(key))
                index.setdefault(key, self._line_of_offset(m.start()))
            self._sub_index = index
        return self._sub_index.get(label)


@dataclass(slots=True)
class Frame:
    """One active subprogram call: where to come back to and the caller's local parameters."""
    reader: LineReader
    return_line: int
    call_line: int
    saved_locals: dict
    saved_named: dict
    label: "str | None" = None          # O-word sub label (LinuxCNC) or None (Fanuc)
    repeats_left: int = 0               # M98 L / P-prefix repeat count still to run
    start_line: int = 0                 # first line of the body (for repeats)
    kind: str = "oword"                 # "oword", "m98", "m97", "g65", "g70"
    controls: list = field(default_factory=list)
    end_line: int = 0                   # G70: the last line of the finishing shape


@dataclass(slots=True)
class Control:
    """An open O-word block, Fanuc WHILE loop or backward GOTO: ``kind`` is
    if/while/do/repeat/fanuc_while/goto."""
    kind: str
    label: object
    line: int
    count: int = 0          # iterations so far (loop guard) / repeats left for ``repeat``
    taken: bool = False     # an if/elseif branch already ran
    last_state: object = None   # the state at the previous pass of the head (gcode.runaway)
