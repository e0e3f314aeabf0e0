"""Errors the planner raises for a user's mistake (a bad machine file, an impossible request)."""

from __future__ import annotations


class MachineError(ValueError):
    """A machine description that cannot be used. ``field`` names the TOML key
    (``axes.z.motor.R_ohm``), ``source`` the file or preset it came from."""

    def __init__(self, message: str, *, field: str = "", source: str = ""):
        super().__init__(message)
        self.message = message
        self.field = field
        self.source = source

    def __str__(self) -> str:
        where = self.source or "machine"
        if self.field:
            return f"{where}: {self.field}: {self.message}"
        return f"{where}: {self.message}"


class PlanRejected(Exception):
    """A rapid that cannot be replanned: a safety check failed, or no solver found a move.
    ``reason`` says why in words a user can read; ``planner.replan`` keeps the conventional G00."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason
