"""Which controller a program was written for, judged from signs in its text.

``fanuc`` (also Haas): an ``O1234`` / ``:1234`` program-number line (not a LinuxCNC ``o100 sub``),
``M98``/``M99``/``M97``, ``G65``, Custom Macro B (``#100=`` style variables with ``IF [..] GOTO``,
``WHILE [..] DO1``, ``END1``, ``GOTO``), Haas-only M codes (``M31``...). ``grbl``: ``$`` lines, a
header comment that names grbl (FreeCAD's ``(Post Processor: grbl_post)``, Fusion's and other
posts' "grbl" headers), or laser-style power words (``S`` on G1/G2/G3 lines after M3/M4, grbl's
laser mode). Otherwise ``linuxcnc``, or the dialect of the machine's controller. The reason returned names the sign found. Only the first :data:`SCAN_BYTES` bytes are looked at, so detection is
cheap on huge files; the signs of a Fanuc program are in its header anyway.
"""

from __future__ import annotations

import re

DIALECTS = ("linuxcnc", "fanuc", "grbl")
ALIASES = {"haas": "fanuc", "fanuc": "fanuc", "linuxcnc": "linuxcnc", "grbl": "grbl",
           "rs274ngc": "linuxcnc", "ngc": "linuxcnc"}
SCAN_BYTES = 256 * 1024

_COMMENTS = re.compile(rb"\([^()\r\n]*\)|;[^\r\n]*")
_FANUC_SIGNS = [
    # \r?$: a CRLF file's line ends in \r, which (?m)$ does not take for the end
    (re.compile(rb"(?im)^[ \t]*(?:N\d+[ \t]*)?[O:][ \t]*\d+[ \t]*(?:\(.*)?\r?$"), "program number line"),
    (re.compile(rb"(?i)(?<![A-Z#\d.])M[ \t]*0*(98|99|97)(?![\d.])"), "M98/M99/M97 subprogram"),
    (re.compile(rb"(?i)(?<![A-Z#\d.])G[ \t]*65(?![\d.])"), "G65 macro call"),
    (re.compile(rb"(?i)\bIF[ \t]*\[.*\][ \t]*(GOTO|THEN)"), "IF [..] GOTO/THEN"),
    (re.compile(rb"(?i)\bWHILE[ \t]*\[.*\][ \t]*DO[ \t]*\d"), "WHILE [..] DO"),
    (re.compile(rb"(?im)^[ \t]*(?:N\d+[ \t]*)?(?:GOTO|END[ \t]*\d)"), "GOTO / END"),
    (re.compile(rb"(?i)(?<![A-Z#\d.])M[ \t]*0*(29|31|33)(?![\d.])"), "Haas M29/M31/M33"),
]
_GRBL_SIGN = re.compile(rb"(?m)^[ \t]*\$")
#: A comment in the first lines that names grbl (post processors write it in their header).
_GRBL_HEADER = re.compile(rb"(?i)[(;]([^()\r\n]*\bgrbl(?![a-z])[^()\r\n]*)")
HEADER_LINES = 40
#: Laser power on motion lines: ``G1 X.. S..`` (grbl's laser mode changes S on the fly).
_LASER_MOVE = re.compile(
    rb"(?im)^[ \t]*(?:N\d+[ \t]*)?G[ \t]*0*[123](?![\d.])[^\r\nS]*S[ \t]*[\d.]")
#: Bytes looked at for the laser sign (laser programs put S on most motion lines).
LASER_SCAN_BYTES = 64 * 1024
_SPINDLE_ON = re.compile(rb"(?i)(?<![A-Z#\d.])M[ \t]*0*[34](?![\d.])")


#: The units a dialect's control reads a program in before its first G20/G21, when that is fixed
#: (grbl powers on in G21 whatever its settings: ``$13`` changes only its reports). ``linuxcnc``
#: and ``fanuc`` have none a program can rely on: LinuxCNC starts in the machine's units (the
#: INI's ``[TRAJ] LINEAR_UNITS``, or a G20/G21 in its ``RS274NGC_STARTUP_CODE``; ``rs274``
#: without an INI file reads mm), a Fanuc/Haas control in the units its setting says (Fanuc
#: parameter 0000#2 INI, Haas setting 9). The interpreter reads mm either way and warns
#: (:func:`units_warning`).
DEFAULT_UNITS = {"grbl": "mm"}


def units_warning(dialect: str, line: int) -> str:
    """The warning for a program that moves (at ``line``) before any G20/G21 in ``dialect``."""
    control = ("LinuxCNC starts in the machine's units (the INI's [TRAJ] LINEAR_UNITS or its "
               "RS274NGC_STARTUP_CODE; rs274 without an INI reads mm)" if dialect == "linuxcnc"
               else "a Fanuc/Haas control reads it in the units of its setting (Haas setting 9, "
               "Fanuc parameter 0000#2 INI)")
    return (f"line {line} moves before any G20/G21: read as mm, but {control}; if it is an inch "
            "program every length and feed here is 25.4 times too small (put G20 or G21 in "
            "its header)")


def normalise(dialect: str) -> str:
    try:
        return ALIASES[dialect.lower()]
    except KeyError:
        raise ValueError(f"unknown dialect {dialect!r} (choose from "
                         f"{', '.join(sorted(ALIASES))})") from None


def detect(raw: bytes, default: str = "linuxcnc") -> tuple[str, str]:
    """``(dialect, reason)`` for a program's bytes; ``default`` when it shows no sign (the
    dialect of the machine's controller, ``Settings.auto_dialect``)."""
    head = _COMMENTS.sub(b" ", raw[:SCAN_BYTES])
    for pattern, reason in _FANUC_SIGNS:
        m = pattern.search(head)
        if m:
            if reason == "program number line" and re.search(
                    rb"(?i)\b(sub|call|if|while|do|repeat|endsub|return)\b", m.group(0)):
                continue
            return "fanuc", reason
    if _GRBL_SIGN.search(head):
        return "grbl", "$ command lines"
    end = 0
    for _ in range(HEADER_LINES):
        end = raw.find(b"\n", end, SCAN_BYTES) + 1
        if not end:
            end = SCAN_BYTES
            break
    m = _GRBL_HEADER.search(raw, 0, end)
    if m:
        return "grbl", "header comment names grbl: " + m.group(1).decode("latin-1").strip()
    laser = head[:LASER_SCAN_BYTES]
    if _SPINDLE_ON.search(laser) and len(_LASER_MOVE.findall(laser)) >= 3:
        return "grbl", "laser power S words on G1/G2/G3 lines (grbl laser mode)"
    if default != "linuxcnc":
        return default, f"no Fanuc/Haas or grbl signs; the machine's controller is {default}"
    return "linuxcnc", "no Fanuc/Haas or grbl signs"


_LATHE_SIGNS = re.compile(rb"(?i)(?<![A-Z#\d.])G[ \t]*(96|50[ \t]*S|7[0-6][ \t]*P)|(?<![A-Z#\d.])T[ \t]*\d{4}(?![\d.])")


def is_fanuc_lathe(raw: bytes) -> bool:
    """A Fanuc/Haas *lathe* program (G96 constant surface speed, G50 S clamp, G70-G76 P/Q lathe
    cycles, four-digit T words such as T0101): X is then a diameter and G98/G99 mean feed per
    minute / per revolution."""
    return _LATHE_SIGNS.search(_COMMENTS.sub(b" ", raw[:SCAN_BYTES])) is not None
