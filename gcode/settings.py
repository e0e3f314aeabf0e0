"""What the interpreter needs to know that is not in the program: work offsets, the tool table,
dialect options and safety limits.

Everything here is in **mm** (and degrees for rotary axes) whatever the program's units, so one
settings object serves inch and metric programs alike.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from gcode.errors import GCodeError
from gcode.runaway import DEFAULT_MAX_BLOCKS
from gcode.motion import ORIGIN, Pose

#: Work coordinate systems by number (1 = G54 ... 6 = G59, 7 = G59.1, 8 = G59.2, 9 = G59.3),
#: the numbering LinuxCNC uses for ``G10 L2 P..`` and parameter ``#5220``.
#: the top spindle speed (rpm) when neither the machine file nor ``--max-spindle-rpm`` gives one
DEFAULT_MAX_SPINDLE_RPM = 6000.0
WORK_SYSTEMS = {54.0: 1, 55.0: 2, 56.0: 3, 57.0: 4, 58.0: 5, 59.0: 6, 59.1: 7, 59.2: 8, 59.3: 9}


@dataclass(slots=True, frozen=True)
class Tool:
    """One tool table entry: length offsets (mm) along X/Z and the cutter diameter (mm)."""
    number: int
    z_offset_mm: float = 0.0
    x_offset_mm: float = 0.0
    diameter_mm: float = 0.0


@dataclass(slots=True)
class Settings:
    """Controller configuration for one run of the interpreter.

    ``work_offsets`` maps a work system number (1 = G54 ... 9 = G59.3) to its offset pose (mm/deg);
    missing ones are zero. ``tools`` maps a tool number to its :class:`Tool` (a missing tool has
    zero length). Dialect options:

    * ``fanuc_dwell_ms``: under ``fanuc``, a G04 ``P`` written without a decimal point is in
      milliseconds (Fanuc/Haas); ``X`` and a ``P`` with a decimal point are seconds.
    * ``fanuc_least_increment``: when set, under ``fanuc`` a dimension word (X Y Z I J K R Q U V
      W) written without a decimal point counts least input increments, Fanuc's classic input
      format: with ``0.001`` (mm programs; ``0.0001`` for inch ones) ``X100`` is 0.1. ``None``
      (the default, as on Haas and in most posts' output) reads ``X100`` as 100.
    * ``missing_feed_mm_min``: what a G1/G2/G3 gets when no F was ever programmed. LinuxCNC,
      grbl (error:22) and Fanuc (alarm PS0011) refuse such a move, and so does every dialect
      while this is 0 (the default); set, ``fanuc`` and ``grbl`` run it at this feed with a
      warning event.

    ``lathe_retract_mm`` is what a Fanuc/Haas lathe cycle retracts when the program gives no
    retract word (Fanuc parameters 5133/5139, Haas settings 22/73; 1 mm here).
    ``max_spindle_rpm`` is the machine's top spindle speed, the cap of G96 constant surface speed
    (a program's own clamp, ``G50 S`` / ``G96 D``, caps it further); ``None`` (not given: the
    audit takes the machine file's, else :data:`DEFAULT_MAX_SPINDLE_RPM`).

    ``auto_dialect`` is what ``dialect="auto"`` reads a program as when its text shows no
    Fanuc/Haas or grbl sign (``gcode.dialects.detect``): ``"linuxcnc"``, or the dialect of the
    machine's controller (the audit sets ``"grbl"`` for a machine whose ``[controller] kind`` is
    ``"grbl"``); a sign in the program wins.

    ``block_delete`` is the controller's block-delete switch: when on, lines starting with ``/``
    are skipped; off by default (so they run), as in LinuxCNC's ``rs274``.

    ``max_blocks`` bounds the blocks executed in one run (a loop or subprogram body counts at each
    pass; ``--max-blocks``), ``loop_limit`` (off by default) the iterations of any one loop
    (O-word while/do/repeat, Fanuc WHILE, a backwards GOTO) and ``call_depth_limit`` the nesting of
    subprogram calls; a loop that comes back to its head in the same state is stopped at once
    (``gcode.runaway``). Subprograms that are not in the program's file (``o<name> call``,
    ``M98 P..``, ``G65 P..``) are read from the program's own folder, then from the folders of
    ``subroutine_path`` in order, and from nowhere else (``gcode.subprogram_files``).
    """
    work_offsets: dict[int, Pose] = field(default_factory=dict)
    tools: dict[int, Tool] = field(default_factory=dict)
    fanuc_dwell_ms: bool = True
    fanuc_least_increment: "float | None" = None
    missing_feed_mm_min: float = 0.0
    max_blocks: int = DEFAULT_MAX_BLOCKS
    loop_limit: "int | None" = None
    call_depth_limit: int = 64
    subroutine_path: "tuple[Path, ...]" = ()
    g28_position: Pose = ORIGIN
    g30_position: Pose = ORIGIN
    block_delete: bool = False
    lathe_retract_mm: float = 1.0
    max_spindle_rpm: "float | None" = None
    auto_dialect: str = "linuxcnc"

    @property
    def spindle_rpm_cap(self) -> float:
        """The top spindle speed in effect (rpm)."""
        return DEFAULT_MAX_SPINDLE_RPM if self.max_spindle_rpm is None else self.max_spindle_rpm

    def work_offset(self, system: int) -> Pose:
        return self.work_offsets.get(system, ORIGIN)

    def tool(self, number: int) -> Tool:
        return self.tools.get(number) or Tool(number)

    @classmethod
    def with_tool_table(cls, path: "str | Path", **kw) -> "Settings":
        return cls(tools=load_tool_table(path), **kw)


_TBL_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def load_tool_table(path: "str | Path", *, units_mm_per_unit: float = 1.0) -> dict[int, Tool]:
    """Read a LinuxCNC ``.tbl`` tool table (``T1 P1 D0.5 Z-1.2 ;comment``).

    LinuxCNC tables are in the machine's units; ``units_mm_per_unit`` converts (25.4 for an inch
    machine). A malformed line raises :class:`GCodeError` with its position.
    """
    path = Path(path)
    tools: dict[int, Tool] = {}
    text = path.read_text(encoding="utf-8", errors="replace")
    for line_no, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        values: dict[str, float] = {}
        pos = 0
        for m in _TBL_WORD.finditer(line):
            if line[pos:m.start()].strip():
                break
            values[m.group(1).upper()] = float(m.group(2))
            pos = m.end()
        if line[pos:].strip() or "T" not in values:
            raise GCodeError("bad tool table line (expected 'T<n> P<n> Z<len> D<dia>')",
                             file=str(path), line=line_no, col=pos + 1, source_line=raw)
        number = int(values["T"])
        tools[number] = Tool(number, z_offset_mm=values.get("Z", 0.0) * units_mm_per_unit,
                             x_offset_mm=values.get("X", 0.0) * units_mm_per_unit,
                             diameter_mm=values.get("D", 0.0) * units_mm_per_unit)
    return tools
