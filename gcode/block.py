"""Executing one parsed block (the general path): words, modal groups, then the codes in order.

What the hot loop (``gcode.line_shapes``) does not take comes here: any block the parser reads.
"""

from __future__ import annotations

from gcode.blocks import Block
from gcode import dialects, fanuc_threading, frames, grbl_rules, word_use
from gcode.lathe_block import G50, LATHE_CODES, LATHE_CYCLES
from gcode.control import Frame
from gcode.modal import (ARC_DISTANCE, CANNED_CYCLE, COORD_SYSTEM, CUTTER_COMP, CYCLES,
                         CYCLE_RETURN, DISTANCE, FANUC_EVENT_G, FEED_MODE, G10, G15, G16, G17, G18,
                         G19, G2, G20, G28, G28_1, G3, G30, G30_1, G33, G33_1, G4, G40, G43,
                         G43_1, G43_2, G44, G49, G52, G53, G61, G61_1, G65, G7, G80, G90, G90_1,
                         G92, G92_1, G92_2, G92_3, G93, G94, G95, G98, G99, GROUP_NAMES, G_GROUPS,
                         LATHE_DIAMETER, MOTION, M_COOLANT, M_COOLANT_2, M_GROUPS, M_OVERRIDE,
                         M_SPINDLE, M_STOPPING, M_TOOL_CHANGE, NON_MODAL, PATH_CONTROL, PLANE,
                         SPEED_MODE, TOOL_LENGTH, UNITS, G70, G73, G76, add_g_code, g_name)
from gcode.motion import (OFFSET_EVENT, Coolant, Dwell, Event, Feed, FeedRate, ProgramEnd, Rapid,
                          Spindle, ToolChange)
from gcode.settings import WORK_SYSTEMS, Tool
from gcode.modal import G7X, UVW_NOT_SIMULATED
from gcode.state import ARC_OFFSET_LETTERS, AXIS_INDEX, AXIS_LETTERS, AXIS_SET, ProgramStop

PLANE_OF = {G17: "xy", G18: "zx", G19: "yz"}


def _ijk_free(vals: dict, plane: str) -> bool:
    """No in-plane arc centre offset (I/J in G17, K/I in G18, J/K in G19) among the words."""
    la, lb, _lc = ARC_OFFSET_LETTERS[plane]
    return la not in vals and lb not in vals




def _comp():
    """gcode.cutter_comp, imported on a program's first G41/G42 (the others never load it)."""
    from gcode import cutter_comp
    return cutter_comp


class BlockExecution:
    """The block-execution methods of the interpreter (a mixin over ``MachineState``)."""

    # --------------------------------------------------------------------------- one block
    def _execute(self, blk: Block) -> None:
        self.block = blk
        self.text = blk.text
        if blk.block_delete and self.settings.block_delete:
            return
        if blk.oword is not None:
            self._oword(blk.oword)
            return
        if blk.macro is not None:
            self._macro(blk.macro)
            return
        if blk.special is not None:
            self.out.append(Event(blk.special.split()[0] if blk.special.strip() else "$",
                                  blk.special, self.line))
            return
        for c in blk.comments:
            t = c.text.lstrip()
            if t[:4].upper() == "MSG,":
                self.out.append(Event("MSG", t[4:].strip(), self.line))
        words = blk.words
        if not words:
            if blk.assignments:
                self._assign(blk.assignments)
            return
        vals: dict[str, float] = {}
        gs: list = []
        ms: list = []
        wobj: dict = {}
        for w in words:
            v = w.value
            if v.__class__ is not float:
                v = self._eval(v, w.col)
            letter = w.letter
            if letter == "G":
                code = round(v * 10)
                if abs(v * 10 - code) > 1e-6:
                    raise self._err(f"unknown G code G{v:g}", w.col)
                gs.append((code, w))
            elif letter == "M":
                code = round(v)
                if abs(v - code) > 1e-6:
                    raise self._err(f"unknown M code M{v:g}", w.col)
                ms.append((code, w))
            else:
                if letter in vals:
                    raise self._err(f"two {letter} words on one line"
                                    + (f" ({grbl_rules.tag(25)})" if self.grbl else ""), w.col)
                if (self.least_increment is not None and letter in "XYZIJKRQUVW"
                        and w.value.__class__ is float and "." not in (w.text or ".")):
                    v *= self.least_increment
                vals[letter] = v
                wobj[letter] = w
        if blk.assignments:
            self._assign(blk.assignments)
        self._run_block(blk, vals, gs, ms, wobj)
        if self.comp is not None:
            _comp().after_block(self)
        if self.units_pending:
            self._check_units()
        self._refresh_fast_state()

    def _check_units(self) -> None:
        """Warn (an event ``units``) when this block moved the tool before any G20/G21
        (``MachineState.units_pending``); a move that goes nowhere does not count: it reads the
        same in inch and mm."""
        for seg in self.out:
            kind = seg.kind
            if (kind == "arc" or kind == "move_run"
                    or kind in ("rapid", "feed") and seg.start != seg.end):
                self.units_pending = False
                self.out.append(Event("units", dialects.units_warning(self.dialect, self.line),
                                      self.line))
                return

    def _run_block(self, blk, vals, gs, ms, wobj) -> None:
        """Execute one block's codes, grbl's way (``grbl/gcode.c``): the words have been read
        (:meth:`_execute`); sort the codes into their modal groups and check the block as a
        whole, and only then execute, in LinuxCNC's order. The checks that need the moves
        themselves (an arc's geometry, a cycle's words) run while executing: the caller keeps a
        copy of the modal state (``MachineState._save``) and puts it back if the block raises,
        so a block that raises changes nothing."""
        if self.grbl:
            self._grbl_words(vals, wobj, gs, ms)
        codes = self._sort_codes(gs, ms)
        groups, mgroups, events_g, m_events, m_flow, g65 = codes
        if g65:
            self._g65(vals, wobj)
            return
        motion, has_axes = self._check_block(groups, vals, events_g)
        self._check_values(vals, wobj)
        if not self.lenient:
            self._check_words(vals, wobj, groups, codes[1], codes[3], motion, has_axes)
        elif self.grbl:
            self._grbl_unused(vals, wobj, gs, ms, motion, has_axes)
        if not self.fanuc and ("U" in vals or "V" in vals or "W" in vals) \
                and groups.get(MOTION) not in G7X:
            # (Fanuc's U V W are incremental X Y Z, applied as such; LinuxCNC's G70-G72 take
            # U W as their allowances)
            self.out.append(Event("UVW", UVW_NOT_SIMULATED, self.line))
        self._execute_codes(vals, wobj, codes, motion, has_axes)

    def _sort_codes(self, gs: list, ms: list) -> tuple:
        """``(groups, mgroups, events_g, m_events, m_flow, g65)``: the G and M codes of a block by
        modal group (one per group), the Fanuc event codes, the M event and flow codes; raises
        for an unknown code or two codes of one group. Changes nothing."""
        groups: dict[int, int] = {}
        events_g: list = []
        g65 = False
        fanuc = self.fanuc
        for code, w in gs:
            if fanuc and (code in FANUC_EVENT_G or code == G73 and self.lathe):
                events_g.append((code, w))
                continue
            if fanuc and code == G65:
                g65 = True
                continue
            if fanuc and code == G44:
                raise self._err("G44 (negative tool length offset) is not supported", w.col)
            grp = G_GROUPS.get(code)
            if code == G80 and fanuc:
                grp = CANNED_CYCLE   # Fanuc: G80 is in the canned-cycle group, not the motion one
            if grp is None:
                if fanuc and code in (1540, 541, G15, G16, 120, 130, 1500):
                    events_g.append((code, w))
                    continue
                raise self._err(f"unknown G code {g_name(code)}", w.col,
                                hint=None if fanuc else
                                "if this is a Fanuc/Haas program, try --dialect fanuc")
            clash = add_g_code(groups, grp, code)
            if clash is not None:
                raise self._err(f"{g_name(clash)} and {g_name(code)} are both in the "
                                f"{GROUP_NAMES[grp]} group: one per line", w.col)
        mgroups: dict[int, int] = {}
        m_events: list = []
        m_flow: list = []
        for code, w in ms:
            grp = M_GROUPS.get(code)
            if grp is None:
                if fanuc and code in (97, 98, 99):
                    m_flow.append((code, w))
                    continue
                if self.lenient:
                    m_events.append((code, w))
                    continue
                if 100 <= code <= 199 or code in (19, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72,
                                                  73):
                    m_events.append((code, w))
                    continue
                raise self._err(f"unknown M code M{code}", w.col,
                                hint="Haas/Fanuc machine codes are accepted with --dialect fanuc")
            if grp in mgroups and not (grp == M_COOLANT and {mgroups[grp], code} == {7, 8}):
                raise self._err(f"M{mgroups[grp]} and M{code} are both in the "
                                f"{GROUP_NAMES[grp]} group: one per line", w.col)
            if grp == M_COOLANT and grp in mgroups:
                mgroups[M_COOLANT_2] = code
            else:
                mgroups[grp] = code
        return groups, mgroups, events_g, m_events, m_flow, g65

    def _check_block(self, groups: dict, vals: dict, events_g: list) -> tuple:
        """The checks of a block as a whole, before anything runs: ``(motion, has_axes)``, the
        motion code the block names (None: the modal one, if its axis words need it) and whether
        axis words are left for the motion once the non-modal codes have used theirs."""
        pl = groups.get(PLANE)
        if pl is not None and pl not in PLANE_OF:
            raise self._err(f"{g_name(pl)} (UVW planes) is not supported")
        if groups.get(TOOL_LENGTH) in (G43_1, G43_2):
            # the X/Y/Z (and I/K) words are the tool length offsets, no axis words
            has_axes = "@" in vals or "^" in vals
        else:
            has_axes = not AXIS_SET.isdisjoint(vals) or ("@" in vals or "^" in vals)
        if self.fanuc and ("U" in vals or "W" in vals or "V" in vals) and not events_g:
            has_axes = True
        g0 = groups.get(NON_MODAL)
        if g0 is not None and g0 != G4 and g0 != G53:
            if has_axes and MOTION in groups and groups[MOTION] != G80:
                raise self._err(f"{g_name(g0)} and {g_name(groups[MOTION])} both use the axis "
                                "words of this line")
            has_axes = False
        motion = groups.get(MOTION)
        modal = self.motion
        if CANNED_CYCLE in groups:      # Fanuc G80 beside G0/G1: cancel the cycle, then move
            if motion is None:
                motion = G80
            elif modal in CYCLES:
                modal = None
        if motion == G80:
            if has_axes:
                raise self._err("axis words with G80 (no motion mode to use them)"
                                + (f" ({grbl_rules.tag(31)})" if self.grbl else ""))
        elif motion is None and modal is None and not events_g and has_axes:
            raise self._err("axis words without a motion mode (no G0/G1/G2/G3 yet)",
                            hint="LinuxCNC: 'Cannot use axis values without a g code that "
                                 "uses them'")
        return motion, has_axes

    def _grbl_words(self, vals: dict, wobj: dict, gs: list, ms: list) -> None:
        """grbl 1.1's checks of a line's words (``gcode.grbl_rules``): error:21 and 24 raise; a
        code or letter grbl 1.1 lacks (its error:20) is a warning, once per name and program,
        and the block reads on as LinuxCNC reads it."""
        bad = grbl_rules.check_words(gs, ms)
        if bad is not None:
            raise self._err(bad[1], bad[2].col)
        names = grbl_rules.unsupported([c for c, _w in gs], [c for c, _w in ms], wobj)
        for name in names:
            if name not in self.grbl_warned:
                self.grbl_warned.add(name)
                self.out.append(Event(
                    "grbl", f"{name}: grbl 1.1 has no {name} ({grbl_rules.tag(20)}) and would "
                    "stop on this line; read as LinuxCNC reads it (grblHAL and other grbl forks "
                    "have it)", self.line))

    def _grbl_unused(self, vals: dict, wobj: dict, gs: list, ms: list, motion,
                     has_axes: bool) -> None:
        """grbl's error:36 (a value word no command uses), for a block of grbl 1.1 codes and
        letters only (a block with others has had its error:20 warning; their words are theirs),
        and its error:28 (G4 without P, G10 without L and P)."""
        g_codes = [c for c, _w in gs]
        if grbl_rules.unsupported(g_codes, [c for c, _w in ms], wobj):
            return
        for code, w in gs:
            for letter in {40: "P", 100: "LP"}.get(code, ""):
                if letter not in vals:
                    raise self._err(f"{grbl_rules.tag(28)}: {g_name(code)} needs a {letter} "
                                    "word", w.col)
        bad = grbl_rules.unused_word(vals, g_codes, self.motion if motion is None else motion,
                                     has_axes)
        if bad is not None:
            raise self._err(bad[1], wobj[bad[0]].col)

    def _check_values(self, vals: dict, wobj: dict) -> None:
        """Values no controller takes: a negative F, S or T (rs274: "Negative f word used",
        "Negative spindle speed used", "Negative tool id"); under ``linuxcnc`` also a T or H that
        is not a whole number (rs274: "Non integer value for integer")."""
        for letter, what in (("F", "feed rate"), ("S", "spindle speed"), ("T", "tool number")):
            v = vals.get(letter)
            if v is not None and v < 0.0:
                raise self._err(f"negative {letter} word ({what}): {letter}{v:g}",
                                wobj[letter].col)
        if not self.lenient:
            v = vals.get("H")
            if v is not None and v < 0.0:
                raise self._err(f"negative H word (tool number): H{v:g}", wobj["H"].col)
            for letter in "TH":
                v = vals.get(letter)
                if v is not None and v != round(v):
                    raise self._err(f"{letter}{v:g}: the {letter} word is a tool number, a "
                                    "whole number", wobj[letter].col)

    def _check_words(self, vals: dict, wobj: dict, groups: dict, mgroups: dict, m_events: list,
                     motion, has_axes: bool) -> None:
        """rs274's refusal of a word no code of the block uses (``gcode.word_use``), checked
        before anything runs; also its "F word used with a g33/g33.1"."""
        to_be = motion
        if to_be is None and (has_axes or (self.motion == G2 or self.motion == G3) and (
                "I" in vals or "J" in vals or "K" in vals)):
            to_be = self.motion
        if (to_be == G33 or to_be == G33_1) and "F" in vals:
            raise self._err(f"F word with {g_name(to_be)}: the feed of a threading move is the "
                            "pitch K times the spindle speed", wobj["F"].col)
        m_codes = set(mgroups.values())
        m_codes.update(code for code, _w in m_events)
        if 19 in m_codes:
            self._check_m19(vals, wobj, mgroups)
        bad = word_use.unused_word(vals, to_be, groups.values(), m_codes)
        if bad is not None:
            raise self._err(bad[1], wobj[bad[0]].col)

    def _check_m19(self, vals: dict, wobj: dict, mgroups: dict) -> None:
        """M19 (spindle orient, an event: no motion) as rs274 checks it: one spindle code per
        line, R an angle 0..360 deg, P a direction 0, 1 or 2."""
        if M_SPINDLE in mgroups:
            raise self._err(f"M{mgroups[M_SPINDLE]} and M19 are both in the spindle group: one "
                            "per line")
        r = vals.get("R")
        if r is not None and not 0.0 <= r <= 360.0:
            raise self._err(f"M19 R{r:g}: the orientation angle must be within 0..360 deg",
                            wobj["R"].col)
        p = vals.get("P")
        if p is not None and p not in (0.0, 1.0, 2.0):
            raise self._err(f"M19 P{p:g}: the direction must be 0, 1 or 2", wobj["P"].col)

    def _execute_codes(self, vals: dict, wobj: dict, codes: tuple, motion, has_axes: bool) -> None:
        """Execute a checked block (:meth:`_check_block`) in LinuxCNC's order."""
        groups, mgroups, events_g, m_events, m_flow, _g65 = codes
        if self.comp is not None:
            _comp().check_block(self, groups, mgroups)
        out = self.out
        line = self.line
        for code, w in events_g:
            if code != G70 and code != G76 and not (self.lathe and code in LATHE_CODES):
                out.append(Event(g_name(code), FANUC_EVENT_G.get(code, "not simulated"), line))
            # (G70, G76 and a lathe's G50 G71-G75 run below)
        # ---- 1. feed mode, F, S, T
        fm = groups.get(FEED_MODE)
        if fm is not None:
            self.feed_mode = fm
            if fm == G95:
                out.append(Event("G95", "feed per revolution: feeds converted with the "
                                        "programmed S", line))
        if "F" in vals and self.feed_mode != G93:   # (G93: F is read by each move)
            new = vals["F"] * self.u
            if new != self.feed:
                self.feed = new
                out.append(FeedRate(self._feed_out(), line))
        if "S" in vals or SPEED_MODE in groups:
            self._spindle_speed(groups, vals, mgroups, self._clamp_block(groups, events_g))
        if "T" in vals:
            self.tool_selected = int(vals["T"])
            if self.lathe:
                # lathe turret: T0101 indexes tool 1 (offset 01) at once, no M6
                self.tool_selected = self.tool_in_spindle = self.tool_selected // 100
                out.append(ToolChange(self.tool_selected, tuple(self.pos), line))
        # ---- 2. M6, spindle, coolant, other M codes
        if mgroups.get(M_TOOL_CHANGE) == 6:
            self.tool_in_spindle = self.tool_selected
            out.append(ToolChange(self.tool_selected, tuple(self.pos), line))
        elif mgroups.get(M_TOOL_CHANGE) == 61:
            self.tool_in_spindle = int(vals.get("Q", 0))
        sp = mgroups.get(M_SPINDLE)
        if sp is not None:
            self.spindle_dir = {3: "cw", 4: "ccw", 5: "off"}[sp]
            out.append(Spindle(self.spindle_dir, self._rpm_now(), line))
        cl = mgroups.get(M_COOLANT)
        if cl is not None:
            for code in (cl, mgroups.get(M_COOLANT_2)):
                if code == 7:
                    self.mist = True
                elif code == 8:
                    self.flood = True
                elif code == 9:
                    self.mist = self.flood = False
            out.append(Coolant(self.mist, self.flood, line))
        for code, w in m_events:
            out.append(Event(f"M{code}", "spindle orient (no motion; the spindle's power is "
                             "kept)" if code == 19 else "machine-specific M code (no motion)",
                             line))
        if M_OVERRIDE in mgroups:
            out.append(Event(f"M{mgroups[M_OVERRIDE]}", "override switches", line))
        # ---- 3. dwell, plane, units, comp, tool length, work system, path, distance, retract
        g0 = groups.get(NON_MODAL)
        if g0 == G4:
            out.append(Dwell(self._dwell_seconds(vals, wobj), tuple(self.pos), line))
        pl = groups.get(PLANE)
        if pl is not None:
            self.plane = PLANE_OF[pl]
        un = groups.get(UNITS)
        if un is not None:
            self.inch = un == G20
            self.u = 25.4 if self.inch else 1.0
            self.units_pending = False
        cc = groups.get(CUTTER_COMP)
        if cc is not None:
            self._cutter_comp(cc, vals)
        tl = groups.get(TOOL_LENGTH)
        if tl is not None:
            self._tool_length(tl, vals)
        ws = groups.get(COORD_SYSTEM)
        if ws is not None:
            if WORK_SYSTEMS[ws / 10] != self.system:
                self._offset_event(g_name(ws))      # (rs274: none for the system in effect)
            self.system = WORK_SYSTEMS[ws / 10]
            self._update_offsets()
        pc = groups.get(PATH_CONTROL)
        if pc is not None:
            detail = "exact path" if pc == G61 else "exact stop" if pc == G61_1 else " ".join(
                f"{k}{vals[k] * self.u:g}" for k in ("P", "Q") if k in vals) or "blending"
            out.append(Event(g_name(pc), detail, line))
        dm = groups.get(DISTANCE)
        if dm is not None:
            self.absolute = dm == G90
        am = groups.get(ARC_DISTANCE)
        if am is not None:
            self.arc_absolute = am == G90_1
        rm = groups.get(CYCLE_RETURN)
        if rm is not None and self.lathe:
            self.feed_mode = G94 if rm == G98 else G95
        elif rm is not None:
            self.retract_to_r = rm == G99
        lm = groups.get(LATHE_DIAMETER)
        if lm is not None:
            self.diameter_mode = lm == G7
        # ---- 4. non-modal codes that use axis words, then motion
        g53 = g0 == G53
        if g0 is not None and g0 != G4 and not g53:
            self._non_modal(g0, vals)
        if motion is not None:
            if motion == G80:
                self.motion = None
                self.cycle_il = None
            else:
                prev = self.motion
                if CANNED_CYCLE in groups and prev in CYCLES:
                    prev = None         # (Fanuc G80 beside G0/G1 cancelled the cycle)
                self.motion = motion
                if motion not in CYCLES:
                    self.cycle_il = None
                if not events_g:
                    (self._move if self.comp is None else self._comp_move)(motion, vals, wobj,
                                                                           g53, prev)
        elif (has_axes or (self.motion == G2 or self.motion == G3)
              and not _ijk_free(vals, self.plane)) and not events_g:
            # (LinuxCNC 2.9 also repeats a modal arc for in-plane centre offsets alone, `J1`;
            # a modal cycle needs axis words)
            (self._move if self.comp is None else self._comp_move)(self.motion, vals, wobj, g53,
                                                                   self.motion)
        for code, _w in events_g:
            if code == G76:
                self._fanuc_g76(vals, wobj)
            elif code == G70:
                self._fanuc_g70(vals)
            elif self.lathe and code in LATHE_CYCLES:
                self._fanuc_lathe_cycle(code, vals, wobj)
            elif self.lathe and code == G50 and any(k in vals for k in "XZ"):
                # Fanuc/Haas lathe G50 X Z: the current point reads as X (a diameter) Z, as G92
                self._non_modal(G92, {k: vals[k] / (2.0 if k == "X" else 1.0) for k in "XZ"
                                      if k in vals})
        # ---- 5. stops and program end, subprogram flow
        stop = mgroups.get(M_STOPPING)
        for code, w in m_flow:
            self._fanuc_flow(code, vals)
        if stop is not None:
            if stop in (0, 1, 60):
                out.append(Event(f"M{stop}", {0: "program stop", 1: "optional stop",
                                              60: "pallet change pause"}[stop], line))
            else:
                self._program_end(f"M{stop}")


    # ---------------------------------------------------------------------- non-modal codes
    def _dwell_seconds(self, vals: dict, wobj: dict) -> float:
        if self.fanuc and "X" in vals:
            return vals["X"]
        if self.fanuc and "U" in vals:
            return vals["U"]
        if "P" not in vals:
            raise self._err("G4 dwell needs a P word (time)")
        return self._seconds(vals["P"], wobj.get("P"))

    def _seconds(self, p: float, word) -> float:
        if self.fanuc and self.settings.fanuc_dwell_ms and word is not None:
            text = word.text or ""
            if "." not in text and word.value.__class__ is float:
                return p / 1000.0
        if p < 0:
            raise self._err("negative dwell time")
        return p

    def _non_modal(self, code: int, vals: dict) -> None:
        u = self.u
        line = self.line
        if code == G10:
            self._g10(vals)
        elif code in (G28, G30):
            stored = self.g28 if code == G28 else self.g30
            origin = "g28" if code == G28 else "g30"
            named = [AXIS_INDEX[k] for k in AXIS_LETTERS if k in vals]
            mid = self._target(vals)
            self.out.append(Rapid(tuple(self.pos), tuple(mid), line, origin))
            end = mid[:]
            for i in (named or range(6)):
                end[i] = stored[i]
            self.out.append(Rapid(tuple(mid), tuple(end), line, origin))
            self.pos = end
        elif code == G28_1:
            self.g28 = self.pos[:]
        elif code == G30_1:
            self.g30 = self.pos[:]
        elif code == G92:
            if self.fanuc and "S" in vals and not any(k in vals for k in AXIS_LETTERS):
                return                  # Fanuc G92 S: the spindle clamp (_spindle_speed)
            if not any(k in vals for k in AXIS_LETTERS):
                raise self._err("G92 needs at least one axis word")
            g92 = self.g92[:]          # (a new list: MachineState._save keeps the old one)
            # R(p + g92) = machine - work - tool (gcode.frames), p the words
            base = frames.to_program(self.pos, [0.0] * 6, self.work[self.system], self.tlo,
                                     self.rot)
            for letter, v in vals.items():
                i = AXIS_INDEX.get(letter)
                if i is None:
                    continue
                v = v * u if i < 3 else v
                g92[i] = base[i] - v
            self.g92 = g92
            self.g92_saved = g92[:]
            self._update_offsets()
            self._offset_event("G92")
        elif code in (G92_1, G92_2):
            self.g92 = [0.0] * 6
            if code == G92_1:
                self.g92_saved = [0.0] * 6
            self._update_offsets()
            self._offset_event(g_name(code))
        elif code == G92_3:
            self.g92 = self.g92_saved[:]
            self._update_offsets()
            self._offset_event("G92.3")
        elif code == G52:
            # LinuxCNC: G52 writes the G92 offsets themselves (the same registers), named axes
            # only, whatever the distance mode
            if not any(k in vals for k in AXIS_LETTERS):
                raise self._err("G52 needs at least one axis word")
            g92 = self.g92[:]
            for letter, v in vals.items():
                i = AXIS_INDEX.get(letter)
                if i is not None:
                    g92[i] = v * u if i < 3 else v
            self.g92 = g92
            self.g92_saved = g92[:]
            self._update_offsets()
            self._offset_event("G52")
        else:
            raise self._err(f"{g_name(code)} is not supported")

    def _g10(self, vals: dict) -> None:
        u = self.u
        ell = vals.get("L")
        if ell is None:
            raise self._err("G10 needs an L word (L1, L2, L10, L20)")
        p = vals.get("P", 0.0)
        if ell in (2, 20):
            system = int(p) if p else self.system
            if not 1 <= system <= 9:
                raise self._err(f"G10 L{ell:g} P{p:g}: work system number must be 0..9")
            offs = self.work[system][:]    # (new lists: MachineState._save keeps the old)
            if ell == 2:
                if "R" in vals:            # deg about Z (gcode.frames)
                    self.rotations = {**self.rotations, system: vals["R"]}
                for letter, v in vals.items():
                    i = AXIS_INDEX.get(letter)
                    if i is not None:
                        offs[i] = v * u if i < 3 else v
            else:
                if "R" in vals:
                    raise self._err("R (rotation) is not allowed with G10 L20: use G10 L2 R")
                # the offsets that make the current point read as the words in system P:
                # machine = R(p + g92) + work + tool (gcode.frames), p the words where given
                rot = self.rotations[system]
                prog = frames.to_program(self.pos, self.g92, offs, self.tlo, rot)
                for letter, v in vals.items():
                    i = AXIS_INDEX.get(letter)
                    if i is not None:
                        prog[i] = v * u if i < 3 else v
                placed = frames.to_machine(prog, self.g92, [0.0] * 6, self.tlo, rot)
                named = [AXIS_INDEX[k] for k in AXIS_LETTERS if k in vals]
                if 0 in named or 1 in named:
                    named = sorted(set(named) | {0, 1})   # (rotation couples X and Y)
                for i in named:
                    offs[i] = self.pos[i] - placed[i]
            self.work = {**self.work, system: offs}
            self._update_offsets()
            if system == self.system:
                self._offset_event(f"G10 L{ell:g}")
        elif ell in (1, 10, 11):
            self._g10_tool(int(ell), vals)
        else:
            raise self._err(f"G10 L{ell:g} is not supported")

    def _g10_tool(self, ell: int, vals: dict) -> None:
        """G10 L1 (tool table entry P as written), L10 (the offsets that make the current point
        read as the words in the current system), L11 (... in G59.3 without G92/G52); LinuxCNC's
        X and Z offsets and R radius."""
        if "P" not in vals:
            raise self._err(f"G10 L{ell} needs a P word (the tool number)")
        tool = round(vals["P"])
        if tool < 0 or abs(vals["P"] - tool) > 1e-4:
            raise self._err(f"G10 L{ell} P{vals['P']:g}: the tool number must be a whole "
                            "number >= 0")
        u = self.u
        old = self.settings.tool(tool)
        offset = {0: old.x_offset_mm, 2: old.z_offset_mm}
        if ell == 10:
            point = self._program_pos()
        elif ell == 11:
            point = [self.pos[i] - self.work[9][i] - self.tlo[i] for i in range(6)]
        for letter, i in (("X", 0), ("Z", 2)):
            if letter in vals:
                v = vals[letter] * u
                offset[i] = v if ell == 1 else point[i] + self.tlo[i] - v
        d = vals["R"] * 2 * u if "R" in vals else old.diameter_mm
        self.settings.tools[tool] = Tool(tool, offset[2], offset[0], d)
        # LinuxCNC's task waits for the motion before it writes the tool table (a queue stop,
        # measured with its planner), as for an offset change
        self.out.append(Event(OFFSET_EVENT, f"G10 L{ell}: tool table entry {tool} changed",
                              self.line))


    def _fanuc_g70(self, vals: dict) -> None:
        """Fanuc/Haas G70 P Q: run the finishing shape, the blocks from N<P> to N<Q> (written
        before the G70, as for the G71/G72/G73 before it), then go on after the G70 block."""
        if "P" not in vals or "Q" not in vals:
            raise self._err("G70 needs P and Q (the sequence numbers of the finishing shape's "
                            "first and last blocks)")
        first = self._n_line(int(vals["P"]), 0)
        last = self._n_line(int(vals["Q"]), first - 1)
        if not first <= last < self.line:
            raise self._err(f"G70 P{int(vals['P'])} Q{int(vals['Q'])}: the blocks N{int(vals['P'])}"
                            f" to N{int(vals['Q'])} must come before the G70, in that order")
        self._push(Frame(self.reader, self.next_line, self.line, {}, {}, None, kind="g70",
                         start_line=first, end_line=last))
        self.next_line = first


    def _fanuc_g76(self, vals: dict, wobj: dict) -> None:
        """Fanuc/Haas G76 (``gcode.fanuc_threading``): the first block of the two-block form
        sets the cycle up; a block with X/Z (U/W) cuts, from where the tool is (point A) and back
        to it: rapids of origin ``"cycle"``, thread feeds (origin ``"g76"``) at lead x S."""
        u = self.u

        def increments(letter: str) -> "float | None":
            # P k / Q dd / Q dmin: integers in least increments (Fanuc accepts no point there)
            return self._least_increments(vals, wobj, letter)

        try:
            if not any(k in vals for k in "XZUW"):
                self.thread_setup = fanuc_threading.setup_from_words(
                    vals.get("P"), increments("Q"), vals["R"] * u if "R" in vals else None,
                    self.thread_setup)
                return
            if "F" not in vals:
                raise fanuc_threading.FanucThreadingError("G76 needs F (the lead)")
            if "K" in vals and "D" in vals:                    # Haas one-block form
                height, first = vals["K"] * u, vals["D"] * u
                taper = vals.get("I", 0.0) * u
                setup = fanuc_threading.ThreadSetup(
                    tool_angle_deg=vals.get("A", 0.0))
            elif "P" in vals and "Q" in vals:                  # Fanuc second block
                height, first = increments("P"), increments("Q")
                taper = vals.get("R", 0.0) * u
                setup = self.thread_setup
            else:
                raise fanuc_threading.FanucThreadingError(
                    "G76 needs K and D (Haas) or P and Q (Fanuc) with X/Z")
            if self.spindle_dir == "off" or self.speed <= 0:
                raise fanuc_threading.FanucThreadingError("G76 needs the spindle turning (S, M3)")
            cur = self._program_pos()
            end = self._program_pos(self._target(vals))
            moves = fanuc_threading.passes(cur[0], cur[2], end[0], end[2], height, first,
                                           taper, setup)
        except fanuc_threading.FanucThreadingError as exc:
            raise self._err(str(exc)) from None
        feed = vals["F"] * u * self.speed
        start = tuple(self.pos)
        for kind, x, z in moves:
            p = cur[:]
            p[0], p[2] = x, z
            nxt = tuple(self._machine_pos(p))
            self.out.append(Feed(start, nxt, feed, self.line, "g76") if kind == "thread" else
                            Rapid(start, nxt, self.line, "cycle"))
            start = nxt
        self.pos = list(start)


    def _tool_length(self, code: int, vals: dict) -> None:
        if code == G49:
            self.tlo = [0.0] * 6
        elif code == G43:
            h = int(vals["H"]) if "H" in vals else self.tool_in_spindle
            if h is None:
                h = 0
            tool = self.settings.tool(h)
            self.tlo = [tool.x_offset_mm, 0.0, tool.z_offset_mm, 0.0, 0.0, 0.0]
        elif code in (G43_1, G43_2):
            base = self.tlo[:] if code == G43_2 else [0.0] * 6
            for letter, i in (("X", 0), ("Y", 1), ("Z", 2), ("I", 0), ("K", 2)):
                if letter in vals:
                    base[i] += vals[letter] * self.u
            self.tlo = base
            for k in AXIS_LETTERS:
                vals.pop(k, None)
        self._update_offsets()
        self._offset_event(g_name(code))

    def _offset_event(self, word: str) -> None:
        """Note a change of the offsets in effect (:data:`gcode.motion.OFFSET_EVENT`)."""
        self.out.append(Event(OFFSET_EVENT, f"{word}: offsets changed", self.line))

    def _cutter_comp(self, code: int, vals: dict) -> None:
        if code == G40 and self.comp is None:
            self.cutter_comp = G40          # (nothing to end: the module is not loaded)
            return
        _comp().set_mode(self, code, vals)

    def _comp_move(self, motion: int, vals: dict, wobj: dict, g53: bool, prev) -> None:
        _comp().move(self, motion, vals, wobj, g53, prev)

    def _program_end_comp(self) -> None:
        _comp().finish(self)

    def _program_end(self, code: str) -> None:
        if self.comp is not None:
            self._program_end_comp()
        self.out.append(ProgramEnd(code, tuple(self.pos), self.line))
        raise ProgramStop()

