"""Modal groups: which G and M codes exclude each other within one block.

G codes are handled as integer *tenths* (``G1`` -> 10, ``G59.1`` -> 591, ``G90.1`` -> 901) so that
no float comparison is ever needed. The groups are LinuxCNC's (and RS274/NGC's); a block with two
codes of the same group is an error, except M7 with M8 (LinuxCNC allows both coolants at once).
"""

from __future__ import annotations

#: G code (tenths) -> modal group. Group 0 is the non-modal group; group 1 motion.
G_GROUPS: dict[int, int] = {}
for _codes, _group in (
        ((40, 100, 280, 281, 300, 301, 530, 920, 921, 922, 923, 520), 0),
        ((0, 10, 20, 30, 50, 51, 52, 330, 331, 800, 730, 740, 760, 810, 820, 830, 840, 850, 860, 870,
          880, 890, 382, 383, 384, 385), 1),
        ((170, 180, 190, 171, 181, 191), 2),
        ((900, 910), 3),
        ((901, 911), 4),
        ((930, 940, 950), 5),
        ((200, 210), 6),
        ((400, 410, 420, 411, 421), 7),
        ((430, 431, 432, 490), 8),
        ((980, 990), 10),
        ((540, 550, 560, 570, 580, 590, 591, 592, 593), 12),
        ((610, 611, 640), 13),
        ((960, 970), 14),
        ((70, 80), 15),
        ((150, 160), 16)):
    for _c in _codes:
        G_GROUPS[_c] = _group

GROUP_NAMES = {0: "non-modal", 1: "motion", 2: "plane", 3: "distance mode", 4: "arc distance mode",
               5: "feed rate mode", 6: "units", 7: "cutter compensation", 8: "tool length offset",
               10: "canned cycle return", 12: "coordinate system", 13: "path control",
               9: "canned cycle", 14: "spindle speed mode", 15: "lathe diameter mode", 16: "polar coordinates",
               104: "stopping", 106: "tool change", 107: "spindle", 108: "coolant",
               109: "override switches"}

#: M code -> modal group (offset by 100 so G and M groups share one number space).
M_GROUPS: dict[int, int] = {}
for _codes, _group in (((0, 1, 2, 30, 60), 104), ((6, 61), 106), ((3, 4, 5), 107),
                       ((7, 8, 9), 108), ((48, 49, 50, 51, 52, 53), 109)):
    for _c in _codes:
        M_GROUPS[_c] = _group

#: Canned drilling cycles (tenths) the interpreter expands into moves.
CYCLES = frozenset((730, 810, 820, 830, 840, 850, 860, 890))

#: Fanuc/Haas G codes with no LinuxCNC equivalent that are accepted as events under ``fanuc``
#: (motion they would make, e.g. lathe roughing cycles, is *not* simulated; the event says so).
FANUC_EVENT_G: dict[int, str] = {
    500: "spindle speed clamp / coordinate setting (G50), not simulated",
    700: "G70 finishing cycle (runs the finishing shape)",
    710: "lathe roughing cycle G71 not expanded (no motion simulated)",
    720: "lathe facing cycle G72 not expanded (no motion simulated)",
    750: "lathe grooving cycle G75 not expanded (no motion simulated)",
    760: "G76 threading cycle (expanded: gcode.fanuc_threading)",
    740: "lathe peck drilling / tapping cycle G74 not expanded (no motion simulated)",
    1870: "Haas smoothness setting G187", 1030: "Haas block look-ahead limit G103",
    680: "coordinate rotation G68 not applied", 690: "coordinate rotation cancel G69",
    510: "scaling G51 not applied", 1000: "mirror image cancel G100", 1010: "mirror image G101",
    80: "G08 high-speed look-ahead", 50: "G05 high-speed machining mode",
    51: "G05.1 AI contour control",
}

#: Haas/Fanuc M codes with no motion that are accepted as events under ``fanuc``.
FANUC_EVENT_M = frozenset((10, 11, 12, 13, 16, 19, 21, 22, 23, 29, 31, 33, 34, 35, 36, 39, 41, 42,
                           50, 51, 52, 53, 59, 62, 63, 64, 65, 69, 75, 76, 77, 78, 79, 82, 83, 84,
                           86, 88, 89, 95, 96, 109, 110, 130, 131, 133, 134, 135, 138, 139, 143,
                           144, 145, 146, 147, 148, 149, 150, 155))


#: G80 (cancel motion), in tenths.
G80 = 800


def add_g_code(groups: dict[int, int], group: int, code: int) -> "int | None":
    """Put ``code`` (tenths) of modal ``group`` into a block's ``groups``; the code already there
    when the two conflict (the caller's error), else None.

    One code per group, with LinuxCNC's exception (``read_g`` in its interp_read.cc): G80 beside
    another code of its group is ignored, whichever comes first, so the Fanuc-style safe-start
    line ``G00 G17 G21 G40 G49 G80 G90`` is a G0 block, while ``G0 G1`` or ``G0 G80 G1`` stay
    errors."""
    have = groups.get(group)
    if have is None or have == G80:
        groups[group] = code
        return None
    if code == G80:
        return None
    return have


def g_name(code10: int) -> str:
    """``G59.1`` for 591, ``G1`` for 10."""
    whole, tenth = divmod(code10, 10)
    return f"G{whole}" if tenth == 0 else f"G{whole}.{tenth}"
