"""Errors the planner raises for a user's mistake (a bad machine file, an impossible request), and
the reasons a rapid keeps its G00 (:class:`Reason`, :class:`PlanRejected`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class MachineError(ValueError):
    """A machine description that cannot be used. ``field`` names the TOML key
    (``axes.z.motor.R_ohm``), ``source`` the file or preset it came from, ``axis`` the axis a
    program moves that the machine lacks (the caller that knows the program line locates it)."""

    def __init__(self, message: str, *, field: str = "", source: str = "", axis: str = ""):
        super().__init__(message)
        self.message = message
        self.field = field
        self.source = source
        self.axis = axis          # the axis a program moves that the machine does not have

    def __str__(self) -> str:
        where = self.source or "machine"
        if self.field:
            return f"{where}: {self.field}: {self.message}"
        return f"{where}: {self.message}"


class UnknownMachineError(MachineError):
    """A ``--machine`` that names neither a preset nor a file: there is no file to locate the
    message at, so it is the message alone (the command line prefixes ``offcut:``)."""

    def __str__(self) -> str:
        return self.message


class Reason(str, enum.Enum):
    """Why a rapid keeps its G00: the stable code of each refusal and each "not replanned".

    The readable detail (with the move's own numbers) travels beside the code
    (:class:`PlanRejected`, ``PlannedSegment.reason``); summaries group by the code and show the range
    of the values that came with it (:func:`describe_group`)."""
    ZERO_LENGTH = "zero_length"
    SINGLE_AXIS = "single_axis"
    NO_CLEARANCE = "no_clearance"
    BELOW_CLEARANCE = "below_clearance"
    RETRACT_NOT_ALLOWED = "retract_not_allowed"
    APPROACH_NOT_ALLOWED = "approach_not_allowed"
    LATHE_RETRACT_NOT_ALLOWED = "lathe_retract_not_allowed"
    LATHE_APPROACH_NOT_ALLOWED = "lathe_approach_not_allowed"
    NOT_PLANNED = "not_planned"
    BLENDED = "blended"
    SOLVE_FAILED = "solve_failed"
    OFF_TARGET = "off_target"
    CURRENT_LIMIT = "current_limit"
    VOLTAGE_LIMIT = "voltage_limit"
    NOT_MONOTONE = "not_monotone"
    SLOWER_THAN_G00 = "slower_than_g00"
    AXIS_LIMIT = "axis_limit"
    TOO_LONG = "too_long"
    GRID_TOO_COARSE = "grid_too_coarse"
    NO_SAVING = "no_saving"
    REJECTED = "rejected"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, slots=True)
class _ReasonText:
    title: str                 # the group's heading
    values: str = ""           # how (value, limit) read: a format with {v} (value range), {l} (limit)
    hint: str = ""             # what the user can do (command-line flags)
    opt_in: bool = False       # the user can opt these rapids in


_TEXTS = {
    Reason.ZERO_LENGTH: _ReasonText("zero-length: nothing moves"),
    Reason.SINGLE_AXIS: _ReasonText("single-axis: already time-optimal"),
    Reason.NO_CLEARANCE: _ReasonText("traverse with no clearance height known", "Z = {v} mm",
                                     "set the safe height with --clearance MM", True),
    Reason.BELOW_CLEARANCE: _ReasonText("traverse below clearance", "Z = {v} mm < {l} mm clearance",
                                        "lower the safe height with --clearance MM", True),
    Reason.RETRACT_NOT_ALLOWED: _ReasonText("retract with other axes moving", "Z {v} -> {l} mm",
                                            "opt in with --allow-retract", True),
    Reason.APPROACH_NOT_ALLOWED: _ReasonText("approach with other axes moving", "Z {v} -> {l} mm",
                                             "opt in with --allow-approach", True),
    Reason.LATHE_RETRACT_NOT_ALLOWED: _ReasonText("lathe retract near the part", "X {v} -> {l} mm",
                                                  "opt in with --allow-retract", True),
    Reason.LATHE_APPROACH_NOT_ALLOWED: _ReasonText("lathe approach near the part", "X {v} -> {l} mm",
                                                   "opt in with --allow-approach", True),
    Reason.NOT_PLANNED: _ReasonText("eligible, not planned (classification only)"),
    Reason.BLENDED: _ReasonText("blended with its neighbouring G00s by the controller"),
    Reason.SOLVE_FAILED: _ReasonText("OT/OE solve failed"),
    Reason.OFF_TARGET: _ReasonText("plan does not end on target at rest"),
    Reason.CURRENT_LIMIT: _ReasonText("plan exceeds the current limit", "{v} A > {l} A"),
    Reason.VOLTAGE_LIMIT: _ReasonText("plan exceeds the voltage limit", "{v} V > {l} V"),
    Reason.NOT_MONOTONE: _ReasonText("plan leaves the box of the end points", "reverses by {v} mm"),
    Reason.SLOWER_THAN_G00: _ReasonText("plan slower than G00", "by {v} ms"),
    Reason.AXIS_LIMIT: _ReasonText("plan exceeds a configured axis speed or acceleration"),
    Reason.TOO_LONG: _ReasonText("rapid longer than a replanned rapid may take"),
    Reason.GRID_TOO_COARSE: _ReasonText("move too long for the PMSM planner's grid"),
    Reason.NO_SAVING: _ReasonText("plan saves no energy (axis + stand-by + spindle)",
                                  "{v} J more than G00"),
    Reason.REJECTED: _ReasonText("plan refused"),
}


def reason_code(code: "Reason | str") -> Reason:
    """The :class:`Reason` of a code or its string (an unknown string is ``REJECTED``)."""
    try:
        return Reason(str(code))
    except ValueError:
        return Reason.REJECTED


def is_opt_in(code: "Reason | str") -> bool:
    """Whether the user can opt the rapids of this reason in (a command-line flag)."""
    return _TEXTS[reason_code(code)].opt_in


def reason_hint(code: "Reason | str") -> str:
    return _TEXTS[reason_code(code)].hint


def _range(lo: "float | None", hi: "float | None") -> str:
    if lo is None or hi is None:
        return ""
    lo, hi = (0.0 if abs(x) < 1e-9 else x for x in (lo, hi))     # a computed 0 is -3.55e-15
    a, b = (f"{x:.3g}" if abs(x) < 0.1 else f"{x:.1f}" for x in (lo, hi))
    return a if a == b else f"{a}-{b}" if lo >= 0 else f"{a} to {b}"


def describe_group(code: "Reason | str", count: int, value: "tuple | None" = None,
                   limit: "tuple | None" = None, *, with_count: bool = True) -> str:
    """One line for ``count`` rapids kept for ``code``: its title, the range of their values
    (``value`` / ``limit``: (min, max) or None), the count and the hint, e.g. "traverse below
    clearance: Z = 2.0-5.0 mm < 10.0 mm clearance, 18 rapids (lower the safe height with
    --clearance MM)". ``with_count=False`` leaves the count out (a line that leads with it)."""
    text = _TEXTS[reason_code(code)]
    out = text.title
    v = _range(*value) if value else ""
    if text.values and v:
        out += ": " + text.values.format(v=v, l=_range(*limit) if limit else "?")
    if with_count:
        out += f", {count} rapid{'s' if count != 1 else ''}"
    if text.hint:
        out += f" ({text.hint})"
    return out


class PlanRejected(Exception):
    """A rapid's plan was refused (a safety check failed, the solver failed, it saves nothing);
    ``code`` (:class:`Reason`) says which refusal, ``reason`` the readable detail, ``value`` /
    ``limit`` the numbers it was judged by (their meaning per code: :func:`describe_group`)."""

    def __init__(self, reason: str, code: "Reason | str" = Reason.REJECTED, *,
                 value: "float | None" = None, limit: "float | None" = None):
        super().__init__(reason)
        self.reason = reason
        self.code = reason_code(code)
        self.value = value
        self.limit = limit
