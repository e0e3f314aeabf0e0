"""Bad input never crashes the interpreter: a seeded mutator over real corpus lines.

Each case is a short program made of corpus lines (from all dialects) with characters deleted,
duplicated, swapped or replaced by random bytes; it is interpreted under every dialect with
``errors="collect"``. The only acceptable outcomes are segments and, at the end, a
``GCodeError``/``GCodeErrors`` -- never another exception.
"""

from __future__ import annotations

import random

import pytest

from gcode import Settings, Source
from tests.conftest import corpus_files
from tests.fuzzing import outcome

CASES = 3000
LINES_PER_CASE = 6


def _corpus_lines(limit_per_file: int = 400) -> list[str]:
    lines: list[str] = []
    for path in corpus_files():
        src = Source.from_path(path)
        for k, (_n, text, _raw) in enumerate(src.lines()):
            if k >= limit_per_file:
                break
            if text.strip():
                lines.append(text)
    return lines


def _mutate(rng: random.Random, text: str) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 3)):
        op = rng.random()
        if not chars:
            chars = [chr(rng.randint(32, 126))]
            continue
        i = rng.randrange(len(chars))
        if op < 0.3:
            del chars[i]
        elif op < 0.5:
            chars.insert(i, chars[i])
        elif op < 0.7 and len(chars) > 1:
            j = rng.randrange(len(chars))
            chars[i], chars[j] = chars[j], chars[i]
        else:
            chars[i] = chr(rng.choice([rng.randint(32, 126), rng.randint(0, 255)]))
    return "".join(chars)


def test_mutated_corpus_programs_only_raise_gcode_errors():
    lines = _corpus_lines()
    if not lines:
        pytest.skip("corpus absent")
    rng = random.Random(20261214)
    settings = Settings(loop_limit=200, call_depth_limit=8)
    outcomes = {"ok": 0, "error": 0}
    for case in range(CASES):
        picked = [rng.choice(lines) for _ in range(LINES_PER_CASE)]
        text = "\n".join(_mutate(rng, t) if rng.random() < 0.5 else t for t in picked)
        dialect = ("linuxcnc", "fanuc", "grbl", "auto")[case % 4]
        outcomes[outcome(text, f"case{case}", dialect, settings)] += 1
    assert outcomes["ok"] >= 10 and outcomes["error"] > 1000
