"""Program coordinates <-> machine coordinates, with LinuxCNC's order of offsets and rotation.

LinuxCNC (``rotate_and_offset_pos`` in its emccanon.cc) takes a program point ``p`` (mm / deg) to
the machine as ``R(p + g92) + g5x + tool``: the G92/G52 offset first, then the XY rotation of the
active coordinate system (``G10 L2/L20 R``, degrees counter-clockwise about Z, about the system's
origin), then the work offset and the tool length offset. Without rotation this is the plain sum
``p + g92 + g5x + tool`` the interpreter's fast paths use.

``g92``, ``work`` and ``tool`` are 6-element sequences (X Y Z A B C); rotation touches X and Y only.
"""

from __future__ import annotations

import math


def rotate_xy(x: float, y: float, deg: float) -> tuple[float, float]:
    """``(x, y)`` turned ``deg`` degrees counter-clockwise about the origin."""
    if not deg:
        return x, y
    t = math.radians(deg)
    c, s = math.cos(t), math.sin(t)
    return x * c - y * s, x * s + y * c


def to_machine(prog, g92, work, tool, rot_deg: float) -> list[float]:
    """The machine point of program point ``prog`` (mm / deg)."""
    p = [prog[i] + g92[i] for i in range(6)]
    p[0], p[1] = rotate_xy(p[0], p[1], rot_deg)
    return [p[i] + work[i] + tool[i] for i in range(6)]


def to_program(machine, g92, work, tool, rot_deg: float) -> list[float]:
    """The program point (mm / deg) at machine point ``machine``: :func:`to_machine` undone."""
    p = [machine[i] - work[i] - tool[i] for i in range(6)]
    p[0], p[1] = rotate_xy(p[0], p[1], -rot_deg)
    return [p[i] - g92[i] for i in range(6)]
