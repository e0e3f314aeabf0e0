"""The comment-only lines of a program: the operation names CAM systems write (``(Adaptive1)``),
which ``energy.diff`` splits operations at and ``energy.stock`` names its removal by."""

from __future__ import annotations

import re
from typing import Iterable

_COMMENT_ONLY = re.compile(r"^\s*(?:\([^)]*\)\s*|;.*)+$")


def comment_lines(lines: Iterable[tuple[int, str, bytes]]) -> "tuple[list[int], list[str]]":
    """Line numbers and texts of the comment-only lines of a source (operation names)."""
    numbers, texts = [], []
    for line_no, text, _ in lines:
        if text.strip() and _COMMENT_ONLY.match(text):
            numbers.append(line_no)
            texts.append(re.sub(r"^[\s(;]+|[\s)]+$", "", text.strip()))
    return numbers, texts
