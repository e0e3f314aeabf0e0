"""The fast path of the parser: one compiled regular expression for the common CAM line.

Most lines of a CAM program are literal words and comments (``N120 G1 X10.5 Y-3. F800 (finish)``).
For those, lark (``gcode/grammar.lark``) is the specification but far too slow for million-line
files, so :func:`parse_fast` reads them with a regular-expression scanner. It handles only:

* leading block delete ``/`` and an integer ``N`` number at the start,
* words ``<letter other than N/O> [spaces] [+|-]<digits with optional point>`` (``G01``, ``X .5``
  is *not* one: a space inside the number is left to the grammar),
* ``( ... )`` comments without nesting and ``; ...`` comments,
* spaces and tabs between those items,
* a ``%`` tape mark alone on its line (trailing spaces and tabs allowed).

For anything else (parameters, expressions, O-words, ``%``, ``$``, Fanuc macros, odd spacing, any
error) it returns ``None`` and the caller uses the grammar. ``tests/test_parser_equivalence.py``
checks that whenever this returns a block, the grammar returns an equal one -- on every line of the
corpus and on fuzzed lines. It never raises: deciding what is an error is the grammar's job.
"""

from __future__ import annotations

import re

from gcode.blocks import Block, Comment, Word

# start of line: optional block delete, optional integer N number
_HEAD = re.compile(r"[ \t]*(/)?[ \t]*(?:[Nn][ \t]*([0-9]+))?", re.ASCII)

# one item per match: groups (spaces, letter, number, "(comment)", ";comment", bad character).
# findall never skips a character that matters: anything that is not an item is caught by the last
# group (and sends the line to the grammar); only trailing spaces and tabs go unmatched.
# N is matched like a word letter here and accepted only as the first item.
_ITEMS = re.compile(
    r"([ \t]*)(?:([A-NP-Za-np-z])([ \t]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))"
    r"|(\([^()]*\))"
    r"|(;.*))"
    r"|([^ \t])",
    re.ASCII)

_UPPER = {c: c.upper() for c in "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"}
_HEAD_FIRST = frozenset("/ \t")


def parse_fast(text: str, line_no: int = 1) -> Block | None:
    """The block of a simple line, or ``None`` when the line needs the full grammar."""
    if text[:1] == "%" and not text[1:].strip(" \t"):
        # a tape mark alone (the first and last line of many programs)
        return Block(line_no, text, False, None, [], [], [], None, None, None, True, None)
    block_delete = False
    n = None
    pos = 0
    if text[:1] in _HEAD_FIRST:
        head = _HEAD.match(text)
        pos = head.end()
        block_delete = head.group(1) is not None
        n_text = head.group(2)
        if n_text is not None:
            n = float(n_text)
    words: list[Word] = []
    comments: list[Comment] = []
    upper = _UPPER
    for spaces, letter, number, paren, semi, bad in _ITEMS.findall(text, pos):
        if bad:
            return None
        pos += len(spaces)
        if letter:
            end = pos + 1 + len(number)
            letter = upper[letter]
            if letter == "N":
                # a line number: only first, only a plain integer (else the grammar decides)
                if words or comments or n is not None or not number.strip(" \t").isdigit():
                    return None
                n = float(number)
            else:
                words.append(Word(letter, float(number), pos + 1, text[pos:end]))
            pos = end
        elif paren:
            comments.append(Comment(paren[1:-1], pos + 1, "("))
            pos += len(paren)
        else:
            comments.append(Comment(semi[1:], pos + 1, ";"))
            pos += len(semi)
    return Block(line_no, text, block_delete, n, words, [], comments, None, None, None, False,
                 None)
