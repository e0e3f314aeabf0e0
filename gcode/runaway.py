"""Programs that would never end: the bounds an analyser needs where a controller would loop.

Two guards, both stop the run with a :class:`RunawayError` at a position (never a hang):

* **blocks executed**: every block counts each time it runs (a loop body or a subprogram body
  once per pass); past ``Settings.max_blocks`` the run stops, naming the innermost open loop and
  how many times it went round.
* **a loop without progress**: the interpreter is deterministic, so a loop whose head is reached
  twice in a row in the same state (parameters, position, offsets and modes) can only go round for
  ever; it is stopped at its second pass instead of at the block bound.

A runaway is fatal even under ``errors="collect"``: the run cannot go on past it.
"""

from __future__ import annotations

from gcode.errors import GCodeError

#: Default bound on blocks executed in one program run (``--max-blocks``).
DEFAULT_MAX_BLOCKS = 10_000_000


class RunawayError(GCodeError):
    """A program that would not end (block bound, loop without progress, runaway recursion)."""


def loop_name(ctrl) -> str:
    """``o100 while`` / ``WHILE .. DO1`` / ``GOTO N10`` for a ``gcode.control.Control``."""
    if ctrl.kind == "fanuc_while":
        return f"WHILE .. DO{ctrl.label}"
    if ctrl.kind == "goto":
        return f"GOTO N{ctrl.label}"
    return f"o{ctrl.label} {ctrl.kind}"


def budget_message(max_blocks: int, loop) -> str:
    """The message for a run past ``max_blocks``; ``loop`` is the loop whose head was passed last
    (a ``gcode.control.Control``) or None."""
    where = "" if loop is None else (
        f", in iteration {loop.count + 1} of loop {loop_name(loop)} (line {loop.line})")
    return (f"the program ran more than {max_blocks} blocks{where}: stopped as a program that "
            "does not end (raise the bound with --max-blocks N)")


def no_progress_message(ctrl) -> str:
    n = ctrl.count + 1
    return (f"loop {loop_name(ctrl)} makes no progress: iteration {n} starts in the same state as "
            f"iteration {n - 1} (same parameters, position and modes), so it would never end")


def same_state(ctrl, state: tuple) -> bool:
    """Record ``state`` as the state at this pass of ``ctrl``'s head; True if it equals the state
    at the previous pass (the loop cannot end)."""
    previous = ctrl.last_state
    ctrl.last_state = state
    return previous is not None and previous == state
