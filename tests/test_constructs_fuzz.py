"""The new constructs' malformed forms never crash or hang the interpreter.

Well-formed lines of each construct (probing, G33/G76 threading, G52, G10 L1/L2/L10/L11/L20 with
R, G80 beside motion codes, loops, subprogram calls to files, M98 to files, recursion) are broken
by a seeded mutator: a word dropped, a word repeated, a value made negative, zero, huge or
fractional. Every program runs under ``errors="collect"`` with a small block bound; the only
acceptable outcomes are segments and a ``GCodeError`` -- never another exception, never a run
past the bound.
"""

from __future__ import annotations

import random
import re

from gcode import Settings
from tests.fuzzing import outcome

TEMPLATES = {
    "linuxcnc": [
        "G0 X5 Y5 Z10", "F100", "G38.2 Z-5", "G38.3 X1 Y1", "G91 G38.4 Z2", "G90 G38.5 Z1 A5",
        "G0 X#5061 Y#5062 Z[#5063 + 1]", "S500 M3", "G18 G7 G0 X20 Z5",
        "G76 P1.5 Z-20 I-1 J0.2 R2 K1.2 Q29.5 H3 E1 L2", "G8 G17", "G33 Z-5 K1",
        "G52 X1 Y2", "G91 G52 X1", "G90 G52 X0 Y0", "G10 L2 P1 X10 Y20 R30", "G10 L20 P2 X0 Y0",
        "G10 L1 P2 Z7 R3", "G10 L10 P1 Z5", "G10 L11 P3 Z5", "G43 H2", "G49",
        "G00 G17 G21 G40 G49 G80 G90", "G80 G0 X1", "G1 G80 X2 F100", "G99 G81 X5 Y0 Z-1 R1",
        "G2 X0 Y10 I-5 J0", "#1=0", "o1 while [#1 LT 3]", "#1=[#1+1]", "o1 endwhile",
        "o<hop> call [2]", "o<deep> call", "o<missing> call", "G92 X1", "G92.1", "G10 L2 P1 R0",
    ],
    "fanuc": [
        "O1000", "G21 G90 G0 X0 Y0", "M98 P1234 L2", "M98 P77", "M98 P10", "G65 P9001 X4. Y5.",
        "N10 G0 X1", "GOTO10", "#1=0", "WHILE [#1 LT 3] DO1", "#1=#1+1", "END1",
        "N1 G00 G17 G21 G40 G49 G80 G90", "G38.2 Z-5 F50", "G52 X1", "M30",
    ],
}
CASES = 400
LINES = 8


def _mutate(rng: random.Random, line: str) -> str:
    words = line.split(" ")
    op = rng.random()
    i = rng.randrange(len(words))
    if op < 0.3 and len(words) > 1:
        del words[i]
    elif op < 0.45:
        words.insert(i, words[i])
    else:
        m = re.fullmatch(r"([A-Z]+)(-?[0-9.]+)", words[i])
        if m:
            words[i] = m.group(1) + rng.choice(["-1", "0", "1e9", "0.5", "-0.5", "99999", "."])
    return " ".join(words)


def test_malformed_constructs_give_segments_or_gcode_errors(tmp_path):
    (tmp_path / "hop.ngc").write_text("o<hop> sub\nG0 X#1\no<hop> endsub\n")
    (tmp_path / "deep.ngc").write_text("o<deep> sub\no<deep> call\no<deep> endsub\n")
    (tmp_path / "O1234.nc").write_text("O1234\nG91 G0 X1.\nG90\nM99\n")
    (tmp_path / "O10.nc").write_text("O10\nM98 P10\nM99\n")
    (tmp_path / "O9001.nc").write_text("O9001\nG0 X#24 Y#25\nM99\n")
    rng = random.Random(20261217)
    settings = Settings(max_blocks=20_000, call_depth_limit=8)
    outcomes = {"ok": 0, "error": 0}
    for case in range(CASES):
        dialect = ("linuxcnc", "fanuc")[case % 2]
        lines = [rng.choice(TEMPLATES[dialect]) for _ in range(LINES)]
        lines = [_mutate(rng, t) if rng.random() < 0.5 else t for t in lines]
        prefix = "G21 G90\n" if dialect == "linuxcnc" else ""
        text = prefix + "\n".join(lines) + "\nM2\n"
        name = tmp_path / f"case{case}.{'ngc' if dialect == 'linuxcnc' else 'nc'}"
        outcomes[outcome(text, str(name), dialect, settings)] += 1
    assert outcomes["ok"] >= 20 and outcomes["error"] >= 100, outcomes
