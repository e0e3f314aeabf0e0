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
    kind: str = "oword"                 # "oword", "m98", "m97", "g65"
    controls: list = field(default_factory=list)


@dataclass(slots=True)
class Control:
    """An open O-word block or Fanuc WHILE loop: ``kind`` is if/while/do/repeat/fanuc_while."""
    kind: str
    label: object
    line: int
    count: int = 0          # iterations so far (loop guard) / repeats left for ``repeat``
    taken: bool = False     # an if/elseif branch already ran


#: G65 argument letters -> local variable numbers (Fanuc argument specification I).
G65_ARGS = {"A": 1, "B": 2, "C": 3, "I": 4, "J": 5, "K": 6, "D": 7, "E": 8, "F": 9, "H": 11,
            "M": 13, "Q": 17, "R": 18, "S": 19, "T": 20, "U": 21, "V": 22, "W": 23, "X": 24,
            "Y": 25, "Z": 26}


class ControlFlow:
    """The control-flow methods of the interpreter (a mixin over ``MachineState``)."""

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

