"""LinuxCNC's G76 threading cycle, pass by pass (``convert_threading_cycle`` in its
interp_convert.cc), as pure functions of the block's words and the start point.

Coordinates are program-frame mm in the XZ plane (``x`` a radius: the caller halves diameters);
the result is a list of moves ``(kind, x, z, sync_mm_per_rev)`` where ``kind`` is ``"rapid"`` or
``"feed"`` and a feed advances ``sync_mm_per_rev`` along its path per spindle revolution (the
caller multiplies by S for a feed rate). Each pass: back out to the safe X at the pass's Z
offset, in to depth (or down the entry taper), along (the exit taper), out; then a traverse to the
block's end point.

Words (already in mm, I J K already halved in diameter mode): ``P`` pitch, ``I`` thread peak
offset from the start X (negative: external thread), ``J`` first cut depth, ``K`` full thread
depth, ``Q`` compound slide angle (deg), ``H`` spring passes, ``R`` depth degression, ``E`` taper
length along Z, ``L`` taper ends (1 entry, 2 exit, 3 both).
"""

from __future__ import annotations

import math


class ThreadingError(ValueError):
    """G76 words rs274 refuses."""


def g76_moves(start_x: float, start_z: float, end_z: float, words: dict) -> list[tuple]:
    """The moves of one G76 block from ``(start_x, start_z)`` to the cycle's final Z ``end_z``
    (before the closing traverse to the block's end point, which the caller adds)."""
    for letter in "PIJK":
        if letter not in words:
            raise ThreadingError(f"G76 needs {letter}")
    i, j, k = words["I"], words["J"], words["K"]
    if i == 0:
        raise ThreadingError("in G76, I must not be 0")
    if j <= 0:
        raise ThreadingError("in G76, J must be greater than 0")
    if k <= j:
        raise ThreadingError("in G76, K must be greater than J")
    pitch = words["P"]
    if pitch <= 0:
        raise ThreadingError("in G76, P (pitch) must be greater than 0")
    boring = i > 0
    safe_x = start_x
    full_dia_depth = abs(i)
    cut_increment = abs(j)
    full_threadheight = abs(k)
    end_depth = abs(k) + abs(i)
    angle = words.get("Q", 0.0)
    if angle == -1:
        angle = 0.0
    angle = math.radians(angle)
    if end_z > start_z:
        angle = -angle
    spring = int(words.get("H", 0))
    degression = words.get("R", 1.0)
    if degression < 1.0:
        degression = 1.0
    taper = max(words.get("E", 0.0), 0.0)
    taper_pitch = pitch * math.hypot(taper, full_threadheight) / taper if taper > 0 else pitch
    if end_z > start_z:
        taper = -taper
    flags = max(int(words.get("L", 0)), 0)
    entry, exit_ = flags & 1, flags & 2
    target_z = end_z + full_threadheight * math.tan(angle)

    def x_at(d: float) -> float:
        return safe_x + d if boring else safe_x - d

    moves: list[tuple] = []

    def one_pass(depth: float) -> None:
        zoff = (depth - full_dia_depth) * math.tan(angle)
        back = x_at(depth - end_depth)
        moves.append(("rapid", back, start_z - zoff, 0.0))
        if taper and entry:
            moves.append(("feed", x_at(depth - full_threadheight), start_z - zoff, taper_pitch))
            moves.append(("feed", x_at(depth), start_z - zoff - taper, taper_pitch))
        else:
            moves.append(("rapid", x_at(depth), start_z - zoff, 0.0))
        if taper and exit_:
            moves.append(("feed", x_at(depth), target_z - zoff + taper, pitch))
            moves.append(("feed", x_at(depth - full_threadheight), target_z - zoff, taper_pitch))
        else:
            moves.append(("feed", x_at(depth), target_z - zoff, pitch))
        moves.append(("rapid", back, target_z - zoff, 0.0))

    depth = abs(i) + abs(j)
    n = 1
    while depth < end_depth:
        one_pass(depth)
        n += 1
        depth = full_dia_depth + cut_increment * n ** (1.0 / degression)
    for _ in range(spring + 1):
        one_pass(end_depth)
    return moves
