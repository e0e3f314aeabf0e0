"""How the outputs count a program: segments and moves, one definition for the JSON, the HTML report
and ``offcut diff`` (no pandas: ``offcut diff --no-energy`` imports it)."""

from __future__ import annotations

#: What every output calls a "move": the segments that move the tool. Everything else the
#: interpreter yields (dwells, tool and spindle changes, events) is a segment but not a move.
MOVE_KINDS = ("rapid", "feed", "arc")


def segment_counts(kinds) -> "dict[str, int]":
    """Counts of a program's canonical segments by kind (``kinds``: one per segment), with
    ``"segments"`` (all of them, events included) and ``"moves"`` (:data:`MOVE_KINDS`) — the one
    definition the JSON, the HTML report and ``offcut diff`` print."""
    counts: "dict[str, int]" = {}
    for kind in kinds:
        counts[kind] = counts.get(kind, 0) + 1
    return {"segments": sum(counts.values()), "moves": sum(counts.get(k, 0) for k in MOVE_KINDS),
            **dict(sorted(counts.items()))}
