"""A read NC program: its original bytes, and its lines decoded without loss.

Real files are messy: CRLF, CR or LF line ends (mixed, even), a UTF-8 byte-order mark, comments in
Latin-1 or CP1252 from European CAM posts, NUL padding from old tape/DNC tools. :class:`Source`
keeps the bytes untouched (the emitter reproduces unchanged lines byte for byte) and hands out each
line decoded on its own: UTF-8 if it is valid UTF-8, else CP1252, else Latin-1 (which never fails).
The BOM and NUL characters are dropped from the decoded text only.
"""

from __future__ import annotations

import re
from array import array
from pathlib import Path
from typing import Iterator

_BOM = b"\xef\xbb\xbf"
# a line: everything up to and including its line end (CRLF, CR or LF); the last may have none
_LINE = re.compile(rb"[^\r\n]*(?:\r\n|\r|\n)|[^\r\n]+")
_LINE_END = re.compile(rb"\r\n|\r|\n")
_CHUNK = 1 << 16  # bytes split at a time by Source.lines


def decode_line(data: bytes) -> str:
    """One line's bytes (without its line end) as text: UTF-8, else CP1252, else Latin-1."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = data.decode("cp1252")
        except UnicodeDecodeError:
            text = data.decode("latin-1")
    if "\x00" in text:
        text = text.replace("\x00", "")
    return text


def _strip_end(raw_line: bytes) -> bytes:
    if raw_line.endswith(b"\n"):
        return raw_line[:-2] if raw_line.endswith(b"\r\n") else raw_line[:-1]
    if raw_line.endswith(b"\r"):
        return raw_line[:-1]
    return raw_line


class Source:
    """An NC program read into memory as bytes; ``name`` is what error messages call it."""

    __slots__ = ("name", "raw", "_starts")

    def __init__(self, raw: bytes, name: str = "<string>"):
        self.raw = bytes(raw)
        self.name = name
        self._starts: array | None = None

    @classmethod
    def from_path(cls, path) -> "Source":
        path = Path(path)
        return cls(path.read_bytes(), str(path))

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "<bytes>") -> "Source":
        return cls(data, name)

    @classmethod
    def from_text(cls, text: str, name: str = "<string>") -> "Source":
        return cls(text.encode("utf-8"), name)

    def lines(self) -> Iterator[tuple[int, str, bytes]]:
        """``(line_no, text, raw_line)`` for every line: 1-based number, decoded text without the
        line end (no BOM, no NULs), and the exact bytes including the line end, so that the
        ``raw_line`` values joined give back :attr:`raw`."""
        for line_no, texts, chunk in self._chunks():
            yield from zip(range(line_no, line_no + len(texts)), texts, chunk.splitlines(True))

    def numbered_texts(self) -> Iterator[tuple[int, str]]:
        """``(line_no, text)`` for every line: :meth:`lines` without the raw bytes (what the
        interpreter reads; a little cheaper)."""
        for line_no, texts, _chunk in self._chunks():
            yield from zip(range(line_no, line_no + len(texts)), texts)

    def _chunks(self) -> Iterator[tuple[int, list, bytes]]:
        """(number of the first line, decoded texts, raw bytes) a chunk of lines at a time."""
        # The bytes are split a chunk at a time (bytes.splitlines knows exactly CRLF, CR and LF),
        # so the per-line work is one decode; memory stays at one chunk's lines.
        raw = self.raw
        size = len(raw)
        pos = 0
        line_no = 1
        while pos < size:
            end = self._chunk_end(pos)
            chunk = raw[pos:end]
            bodies = chunk.splitlines()
            if chunk.isascii() and b"\x00" not in chunk:
                texts = [body.decode("ascii") for body in bodies]
            else:
                texts = [decode_line(body) for body in bodies]
            if pos == 0 and bodies[0].startswith(_BOM):
                texts[0] = decode_line(bodies[0][3:])
            yield line_no, texts, chunk
            line_no += len(texts)
            pos = end

    def _chunk_end(self, pos: int) -> int:
        """Where the chunk starting at ``pos`` ends: after the last line end in the next
        ``_CHUNK`` bytes (never between CR and LF), or after the first one beyond them."""
        raw = self.raw
        limit = pos + _CHUNK
        if limit >= len(raw):
            return len(raw)
        end = max(raw.rfind(b"\n", pos, limit), raw.rfind(b"\r", pos, limit)) + 1
        if end == 0:  # one very long line
            m = _LINE_END.search(raw, limit)
            return m.end() if m else len(raw)
        if raw[end - 1] == 13 and raw[end:end + 1] == b"\n":
            end += 1
        return end

    def _line_starts(self) -> array:
        if self._starts is None:
            self._starts = array("q", (m.start() for m in _LINE.finditer(self.raw)))
        return self._starts

    def line_count(self) -> int:
        return len(self._line_starts())

    def line_text(self, line_no: int) -> str:
        """The decoded text of line ``line_no`` (1-based), for error messages; ``""`` if none."""
        starts = self._line_starts()
        if not 1 <= line_no <= len(starts):
            return ""
        start = starts[line_no - 1]
        end = starts[line_no] if line_no < len(starts) else len(self.raw)
        body = _strip_end(self.raw[start:end])
        if line_no == 1 and body.startswith(_BOM):
            body = body[3:]
        return decode_line(body)

    def __repr__(self) -> str:
        return f"Source({self.name!r}, {len(self.raw)} bytes)"
