"""Motion: the apply functions of G0/G1, arcs, splines, rigid tapping and canned cycles.

Every path of the interpreter (the hot loop of ``gcode.line_shapes`` and the general block
execution of ``gcode.block``) makes its moves here.
"""

from __future__ import annotations

import math

import dataclasses

from gcode import arcs, cycles, frames, grbl_rules, probe, splines, threading
from gcode.modal import (CYCLES, G0, G1, G2, G3, G5, G5_1, G5_2, G5_3, G33, G33_1, G40, G73, G76,
                         G82, G83, G84, G86, G89, G93, G7X, g_name)
from gcode.motion import PLANE_AXES, PLANE_NORMAL, Arc, Event, Feed, Rapid, Spindle
from gcode.segment_build import new_arc, new_feed, new_rapid
from gcode.state import ARC_OFFSET_LETTERS, AXIS_LETTERS, AXIS_SET


#: Target words of a line that names no axis.
NO_WORDS = (None,) * 6
#: Offsets that change nothing, for G53 machine coordinates: ``v + -0.0 == v`` for every v
#: (``-0.0`` included, which ``+ 0.0`` would turn into ``0.0``).
MACHINE_FRAME = (-0.0,) * 6


def linear_move(motion, start: tuple, words, feed_mm_min: float, line: int, u: float, off,
                absolute: bool) -> "Rapid | Feed | list":
    """The G0/G1 move of a line from ``start`` (its ``.end`` is the new position): the apply
    function the hot loop, the hot block path and the general path share. With ``motion`` None,
    only where the words take the machine (a list, mm / deg): the one definition of units,
    G90/G91 and offsets, for every motion (``Motion._target``).

    ``words`` are the X Y Z A B C words in program units (a number or its text, None for an axis
    the line does not name); ``u`` mm per program unit (linear axes only, rotary axes are in
    degrees); ``off`` the work + G92 + tool offsets (machine mm / deg); ``feed_mm_min`` the
    modal feed (unused for G0). (One function, not a target function and a move function: a
    call costs 1 % of a CAM program's run.)"""
    t = list(start)
    x, y, z, a, b, c = words
    if x is not None:
        v = float(x) * u
        t[0] = v + off[0] if absolute else t[0] + v
    if y is not None:
        v = float(y) * u
        t[1] = v + off[1] if absolute else t[1] + v
    if z is not None:
        v = float(z) * u
        t[2] = v + off[2] if absolute else t[2] + v
    if a is not None:
        v = float(a)
        t[3] = v + off[3] if absolute else t[3] + v
    if b is not None:
        v = float(b)
        t[4] = v + off[4] if absolute else t[4] + v
    if c is not None:
        v = float(c)
        t[5] = v + off[5] if absolute else t[5] + v
    if motion is None:
        return t
    end = tuple(t)
    if motion == G0:
        return new_rapid(start, end, line)
    return new_feed(start, end, feed_mm_min, line)


class Motion:
    """The motion methods of the interpreter (a mixin over ``MachineState``)."""

    # ------------------------------------------------------------------------------ motion
    def _target(self, vals: dict, g53: bool = False) -> list:
        """Where a block's words take the machine (:func:`linear_move`), with what only the
        general path has: G53 machine coordinates, lathe diameter X (G7), Fanuc U/V/W
        incremental words, the LinuxCNC polar words ``@`` ``^`` and a rotated coordinate
        system (G10 L2 R: the words apply in the program frame, ``gcode.frames``)."""
        u = self.u
        off = self.off
        absolute = self.absolute
        get = vals.get
        words = get("X"), get("Y"), get("Z"), get("A"), get("B"), get("C")
        if g53:
            if not absolute:
                raise self._err("G53 cannot be used in incremental distance mode (G91)")
            return linear_move(None, self.pos, words, 0.0, 0, u, MACHINE_FRAME, True)
        if self.diameter_mode and words[0] is not None:
            words = (words[0] / 2.0,) + words[1:]
        polar = "@" in vals or "^" in vals
        if self.rot:
            cur = self._program_pos()
            t = self._uvw(linear_move(None, cur, words, 0.0, 0, u, MACHINE_FRAME, absolute),
                          vals)
            if polar:
                t[0], t[1] = self._polar(vals, cur[0], cur[1])
            return self._machine_pos(t)
        t = self._uvw(linear_move(None, self.pos, words, 0.0, 0, u, off, absolute), vals)
        if polar:
            if absolute:
                x, y = self._polar(vals, self.pos[0] - off[0], self.pos[1] - off[1])
                t[0], t[1] = x + off[0], y + off[1]
            else:
                t[0], t[1] = self._polar(vals, self.pos[0], self.pos[1])
        return t

    def _uvw(self, t: list, vals: dict) -> list:
        """``t`` with the Fanuc incremental U/V/W words added (other dialects: as it is); U is
        a diameter increment in diameter mode, as X is a diameter."""
        if self.fanuc:
            for letter, i in (("U", 0), ("V", 1), ("W", 2)):
                if letter in vals:
                    t[i] += vals[letter] * self.u / (2.0 if i == 0 and self.diameter_mode
                                                     else 1.0)
        return t

    def _polar(self, vals: dict, px: float, py: float) -> "tuple[float, float]":
        """The X/Y of polar words ``@`` (radius) ``^`` (angle, deg) from ``(px, py)``: about the
        origin of that frame in G90, from the point in G91."""
        u = self.u
        if self.absolute:
            rad = vals["@"] * u if "@" in vals else math.hypot(px, py)
            ang = vals["^"] if "^" in vals else math.degrees(math.atan2(py, px))
            return rad * math.cos(math.radians(ang)), rad * math.sin(math.radians(ang))
        rad = vals.get("@", 0.0) * u
        ang = math.radians(vals.get("^", 0.0))
        return px + rad * math.cos(ang), py + rad * math.sin(ang)

    def _move(self, motion: int, vals: dict, wobj: dict, g53: bool, prev) -> None:
        line = self.line
        if motion == G5_2 or motion == G5_3 or self.nurbs is not None:
            if motion == G5_2:
                self._nurbs_point(vals)
                return
            if motion == G5_3:
                self._nurbs_end(vals)
                return
            self.out.append(Event("G5.2", "NURBS block without G5.3: its control points make no "
                                          "move (as in LinuxCNC)", line))
            self.nurbs = None
        if motion == G0:
            end = self._target(vals, g53)
            self.out.append(new_rapid(tuple(self.pos), tuple(end), line, "g53" if g53 else "g0"))
            self.pos = end
            return
        if motion in CYCLES:
            self._cycle(motion, vals, wobj, prev)
            return
        if motion in probe.PROBE_CODES:
            self._probe(motion, vals)
            return
        if motion == G33 or motion == G76:
            self._spindle_synced(motion, vals)
            return
        if motion in G7X:
            self._linuxcnc_g7x(motion, vals)
            return
        if g53 and motion != G1:
            raise self._err("G53 can only be used with G0 or G1")
        feed, inverse = self._move_feed(vals) if motion != G33_1 else (0.0, False)
        if motion == G1:
            end = self._target(vals, g53)
            if inverse:
                feed = math.dist(self.pos[:3], end[:3]) * feed or \
                    math.dist(self.pos[3:], end[3:]) * feed
            seg = new_feed(tuple(self.pos), tuple(end), feed, line, "g1", inverse)
            self.out.append(seg if self.css_k is None else self._css(seg))
            self.pos = end
        elif motion == G2 or motion == G3:
            self._arc(motion == G2, vals, feed, inverse)
        elif motion == G5 or motion == G5_1:
            self._spline(motion, vals, feed, inverse)
        elif motion == G33_1:
            self._rigid_tap(vals)
        else:
            raise self._err(f"{g_name(motion)} motion is not supported")

    def _spindle_synced(self, code: int, vals: dict) -> None:
        """G33 (a feed advancing K per spindle revolution) and LinuxCNC's G76 threading cycle
        (``gcode.threading``): feeds at (mm per revolution) x S, origin ``"g33"``/``"g76"``, and
        the cycle's traverses as rapids of origin ``"cycle"``."""
        name = g_name(code)
        if self.spindle_dir == "off":
            raise self._err(f"spindle not turning in {name} (M3 or M4 first)")
        if self.cutter_comp != G40:
            raise self._err(f"cannot use {name} with cutter radius compensation on")
        u = self.u
        end = self._target(vals)
        if code == G33:
            if "K" not in vals:
                raise self._err("G33 needs K (distance per spindle revolution)")
            self.out.append(Feed(tuple(self.pos), tuple(end), vals["K"] * u * self.speed,
                                 self.line, "g33"))
            self.pos = end
            return
        if any(end[i] != self.pos[i] for i in range(3, 6)):
            raise self._err("cannot move rotary axes with G76")
        half = 2.0 if self.diameter_mode else 1.0
        words = {k: vals[k] * u / (half if k in "IJK" else 1.0) for k in "PIJKE" if k in vals}
        words.update({k: vals[k] for k in "QHRL" if k in vals})
        cur = self._program_pos()
        try:
            moves = threading.g76_moves(cur[0], cur[2], self._program_pos(end)[2], words)
        except threading.ThreadingError as exc:
            raise self._err(str(exc)) from None
        start = tuple(self.pos)
        for kind, x, z, sync in moves:
            p = cur[:]
            p[0], p[2] = x, z
            nxt = tuple(self._machine_pos(p))
            self.out.append(Rapid(start, nxt, self.line, "cycle") if kind == "rapid" else
                            Feed(start, nxt, sync * self.speed, self.line, "g76"))
            start = nxt
        self.out.append(Rapid(start, tuple(end), self.line, "cycle"))
        self.pos = end


    def _probe(self, code: int, vals: dict) -> None:
        """G38.2-G38.5 (``gcode.probe``): the feed to the end point, rs274's back-off, the probe
        parameters."""
        start = tuple(self.pos)
        end = tuple(self._target(vals))
        try:
            probe.check(code, start, end,
                        has_axes=not AXIS_SET.isdisjoint(vals) or "@" in vals or "^" in vals,
                        feed_mm_min=self.feed, feed_mode=self.feed_mode,
                        cutter_comp=self.cutter_comp)
        except probe.ProbeError as exc:
            raise self._err(str(exc)) from None
        if not self.probed:
            self.probed = True
            self.out.append(Event("G38", "probe moves run to their end points (no part model: "
                                         "the probe never trips), so their time is an upper "
                                         "bound", self.line))
        segs = probe.moves(code, start, end, self.feed, self.line)
        self.out.extend(segs)
        self.pos = list(segs[-1].end)
        prog = self._program_pos(end)
        self.params = {**self.params, **probe.parameters(
            [prog[i] / (self.u if i < 3 else 1.0) for i in range(6)])}


    def _move_feed(self, vals: dict) -> tuple[float, bool]:
        if self.feed_mode == G93:
            if "F" not in vals:
                raise self._err("inverse time feed (G93) needs an F word on every feed move")
            return vals["F"], True
        feed = self._feed_out()
        if feed <= 0.0:
            if not (self.lenient and self.settings.missing_feed_mm_min > 0.0):
                # every dialect, as the audit: LinuxCNC, grbl and Fanuc all refuse such a move
                # (grbl and fanuc run it only with a substitute feed the caller sets)
                what = (f"{grbl_rules.tag(22)}: feed rate not set" if self.grbl
                        else "cannot do a feed move with zero feed rate")
                raise self._err(f"{what} (no F word yet)",
                                hint="program an F word on or before this line (mm/min; "
                                     "in/min under G20): LinuxCNC, grbl (error:22) and Fanuc "
                                     "(alarm PS0011) refuse a feed move without one")
            if not self.warned_missing_feed:
                self.warned_missing_feed = True
                self.out.append(Event("F", "feed move with no feed rate programmed; using "
                                      f"{self.settings.missing_feed_mm_min:g} mm/min", self.line))
            feed = self.settings.missing_feed_mm_min
        return feed, False

    def _arc(self, clockwise: bool, vals: dict, feed: float, inverse: bool) -> None:
        plane = self.plane
        a, b = PLANE_AXES[plane]
        c = PLANE_NORMAL[plane]
        start = self.pos
        end = self._target(vals)
        la, lb, lc = ARC_OFFSET_LETTERS[plane]
        if self.rot and plane != "xy":
            raise self._err(f"arcs in the {plane.upper()} plane of a rotated coordinate system "
                            "(G10 L2 R) are not supported: the arc would leave its plane")
        if self.grbl:
            grbl_rules.check_arc_axes(vals, plane, self._err)
        turns = 1
        if "P" in vals:
            p = vals["P"]
            turns = round(p)
            if abs(p - turns) > 1e-6 or turns < 1:
                raise self._err(f"arc P (number of turns) must be a whole number >= 1 (P{p:g})")
        if lc in vals:
            if not self.lenient:
                # rs274 refuses the word whatever its value, K0 too (FreeCAD's posts write it)
                hint = (f" (rs274 refuses {lc}0 too; --dialect grbl or fanuc reads it)"
                        if vals[lc] == 0.0 else "")
                raise self._err(f"{lc} word given for an arc in the {plane.upper()} plane"
                                + hint)
            if vals[lc] != 0.0:
                self.out.append(Event(lc, f"{lc} word ignored on an arc in the "
                                          f"{plane.upper()} plane", self.line))
        try:
            if "R" in vals:
                if la in vals or lb in vals:
                    raise self._err("arc with both R and I/J/K words" + (
                        f" ({grbl_rules.tag(36)}: grbl takes {la}/{lb} only without R)"
                        if self.grbl else ""))
                center = arcs.center_r((start[a], start[b]), (end[a], end[b]), vals["R"] * self.u,
                                       clockwise, inch=self.inch)
            else:
                if la not in vals and lb not in vals:
                    raise self._err(f"arc needs {la}/{lb} centre offsets or R in the "
                                    f"{plane.upper()} plane"
                                    + (f" ({grbl_rules.tag(35)})" if self.grbl else ""))
                ia = vals.get(la, 0.0) * self.u
                ib = vals.get(lb, 0.0) * self.u
                if self.rot:
                    # (plane is XY: checked above) the offsets are a program-frame vector
                    if self.arc_absolute:
                        prog = self._program_pos()
                        cm = self._machine_pos([ia if la in vals else prog[a],
                                                ib if lb in vals else prog[b]] + prog[2:])
                        ia, ib = cm[a] - start[a], cm[b] - start[b]
                    else:
                        ia, ib = frames.rotate_xy(ia, ib, self.rot)
                    ca, cb = start[a] + ia, start[b] + ib
                elif self.arc_absolute:
                    ca = (ia + self.off[a]) if la in vals else start[a]
                    cb = (ib + self.off[b]) if lb in vals else start[b]
                else:
                    ca, cb = start[a] + ia, start[b] + ib
                center = arcs.center_ijk((start[a], start[b]), (end[a], end[b]), (ca, cb),
                                         inch=self.inch)
        except arcs.ArcError as exc:
            raise self._err(grbl_rules.arc_message(str(exc)) if self.grbl else str(exc)) from None
        cpose = list(start)
        cpose[a], cpose[b] = center
        arc = new_arc(tuple(start), tuple(end), tuple(cpose), plane, clockwise, turns, feed,
                      self.line, inverse)
        if inverse:
            length = arcs.arc_length_mm((start[a], start[b]), center, arc.sweep_rad,
                                        end[c] - start[c])
            arc = Arc(arc.start, arc.end, arc.center, plane, clockwise, turns, length * feed,
                      self.line, True)
        self.out.append(arc if self.css_k is None else self._css(arc))
        self.pos = end

    def _rigid_tap(self, vals: dict) -> None:
        """G33.1 rigid tapping (LinuxCNC RIGID_TAP): feed along Z to the bottom at pitch K x
        spindle speed, reverse, and feed back out to the start (origin ``"g33.1"``)."""
        if "K" not in vals:
            raise self._err("G33.1 needs K (thread pitch)")
        start = self.pos[:]
        bottom = self._target(vals)
        feed = vals["K"] * self.u * self.speed
        if feed <= 0.0:
            raise self._err("G33.1 needs the spindle speed S and a positive pitch K")
        self.out.append(Feed(tuple(start), tuple(bottom), feed, self.line, "g33.1"))
        if self.spindle_dir != "off":
            self.out.append(Spindle("ccw" if self.spindle_dir == "cw" else "cw", self.speed,
                                    self.line))
        self.out.append(Feed(tuple(bottom), tuple(start), feed, self.line, "g33.1"))
        if self.spindle_dir != "off":
            self.out.append(Spindle(self.spindle_dir, self.speed, self.line))

    def _spline(self, motion: int, vals: dict, feed: float, inverse: bool) -> None:
        """G5 (cubic) / G5.1 (quadratic) splines in XY, as the biarcs LinuxCNC runs
        (``gcode.splines``): arcs and lines of the block's line, with rs274's checks. A G5
        without I and J starts in the direction the previous G5 ended (``-P``, ``-Q``)."""
        name = g_name(motion)
        if self.plane != "xy":
            raise self._err("Splines must be in the XY plane", hint=f"{name} in G17 only")
        if any(k in vals for k in ("Z", "A", "B", "C")):
            raise self._err("Splines may not have motion in Z, A, B, or C")
        start = self.pos
        end = self._target(vals)
        u = self.u
        if motion == G5_1:
            if "I" not in vals or "J" not in vals:
                raise self._err("Must specify both I and J with G5.1")
            offsets = [(vals["I"], vals["J"])]
        else:
            if ("I" in vals) != ("J" in vals):
                raise self._err("Must specify both I and J, or neither")
            if "P" not in vals or "Q" not in vals:
                raise self._err("Must specify both P and Q with G5")
            first = (vals["I"], vals["J"]) if "I" in vals else self.spline_ij
            offsets = [first, (vals["P"], vals["Q"])]
        # control-point offsets are program-frame vectors (G10 L2 R turns them with the frame)
        turned = [frames.rotate_xy(i * u, j * u, self.rot) if self.rot else (i * u, j * u)
                  for i, j in offsets]
        ctrl = [(start[0], start[1]), (start[0] + turned[0][0], start[1] + turned[0][1])]
        if motion != G5_1:
            ctrl.append((end[0] + turned[1][0], end[1] + turned[1][1]))
        ctrl.append((end[0], end[1]))
        self._emit_curve(motion, ctrl, feed, inverse)
        if motion != G5_1:
            self.spline_ij = (-vals["P"], -vals["Q"])
        self.pos = end

    def _emit_curve(self, motion: int, ctrl: list, feed: float, inverse: bool,
                    weights: "list | None" = None, order: "int | None" = None) -> None:
        """The biarcs of a G5 / G5.1 / G5.2 curve (``gcode.splines``) from the current position,
        at the current height: arcs, and lines (origin ``"g5"`` ...) where a piece is straight."""
        name = g_name(motion).lower()
        segs = []
        prev = tuple(self.pos)
        for piece in splines.spline_pieces(ctrl, weights, order):
            nxt = list(prev)
            nxt[0], nxt[1] = piece[1]
            nxt = tuple(nxt)
            if piece[0] == "arc" and math.dist(prev[:2], piece[1]) > 1e-9:
                # (a shorter one would read as a full circle: LinuxCNC's TP drops it)
                centre = list(prev)
                centre[0], centre[1] = piece[2]
                segs.append(new_arc(prev, nxt, tuple(centre), "xy", piece[3], 1, feed,
                                    self.line, inverse))
            elif nxt != prev:
                segs.append(Feed(prev, nxt, feed, self.line, name, inverse))
            prev = nxt
        if inverse:
            # G93: the whole curve in 1/F minutes, every piece at the same path speed
            length = sum(arcs.arc_length_mm(s.start[:2], s.center[:2], s.sweep_rad, 0.0)
                         if s.__class__ is Arc else math.dist(s.start, s.end) for s in segs)
            segs = [dataclasses.replace(s, feed_mm_min=length * feed) for s in segs]
        self.out.extend(segs)

    def _nurbs_point(self, vals: dict) -> None:
        """A G5.2 block: the first one starts the curve at the current position (its ``L`` the
        order, default 3; ``P`` without X Y that point's weight), every one with X Y adds a
        control point of weight ``P``. As in LinuxCNC, each point is read from the position the
        curve started at (also in G91) and nothing moves until G5.3."""
        if self.plane != "xy":
            raise self._err("Splines must be in the XY plane", hint="G5.2 in G17 only")
        has_xy = "X" in vals or "Y" in vals
        if self.nurbs is None:
            order = vals.get("L", 3.0)
            if order != int(order) or order < 2:
                raise self._err(f"NURBS order L must be a whole number >= 2 (L{order:g})")
            w0 = 1.0 if has_xy else vals.get("P", 1.0)
            if vals.get("P", 1.0) <= 0.0:
                # (rs274 takes it here; a weight <= 0 can put the curve at infinity)
                raise self._err("Must specify positive weight P for every Control Point")
            self.nurbs = (int(order), ((self.pos[0], self.pos[1], w0),), tuple(self.pos))
            if not has_xy:
                return
        elif "P" not in vals or vals["P"] <= 0.0:
            raise self._err("Must specify positive weight P for every Control Point")
        if not has_xy:
            return
        order, points, start = self.nurbs
        saved = self.pos
        self.pos = list(start)
        try:
            target = self._target(vals)
        finally:
            self.pos = saved
        self.nurbs = (order, points + ((target[0], target[1], vals.get("P", 1.0)),), start)

    def _nurbs_end(self, vals: dict) -> None:
        """G5.3: the G5.2 curve as the biarcs LinuxCNC runs, ending at its last control point."""
        if self.nurbs is None:
            raise self._err("Cannot use G5.3 without G5.2 first")
        order, points, start = self.nurbs
        if len(points) < order:
            raise self._err("You must specify a number of control points at least equal to "
                            f"the order L = {order}")
        feed, inverse = self._move_feed(vals)
        end = list(start)
        end[0], end[1] = points[-1][0], points[-1][1]
        self._emit_curve(G5_2, [(x, y) for x, y, _w in points], feed, inverse,
                         weights=[w for _x, _y, w in points], order=order)
        self.nurbs = None
        self.motion = None          # (LinuxCNC: axis words after G5.3 need a new motion code)
        self.pos = end

    def _cycle(self, code: int, vals: dict, wobj: dict, prev) -> None:
        """One canned-cycle block: the cycle's sticky words are checked and expanded first and
        kept only when the moves have been made (a cycle that raises changes nothing but the
        events it queued, which the caller drops)."""
        a, b = PLANE_AXES[self.plane]
        c = PLANE_NORMAL[self.plane]
        letters = AXIS_LETTERS
        la, lb, lc = letters[a], letters[b], letters[c]
        u = self.u
        first = prev != code
        z, r, p, q = self.cycle_z, self.cycle_r, self.cycle_p, self.cycle_q
        if lc in vals:
            z = vals[lc] * u
        elif first:
            raise self._err(f"{lc} value unspecified in {g_name(code)} canned cycle "
                            f"({self.plane.upper()} plane)")
        if "R" in vals:
            r = vals["R"] * u
        elif r is None or first and not self.lenient:
            if r is None:
                raise self._err(f"R clearance plane unspecified in {g_name(code)} canned cycle")
        if code in (G82, G86, G89, G84):
            if "P" in vals:
                p = self._seconds(vals["P"], wobj.get("P"))
            elif first and code != G84:
                raise self._err(f"dwell time P missing with {g_name(code)}")
            elif first:
                p = 0.0
        if code in (G73, G83):
            if "Q" in vals:
                q = vals["Q"] * u
            elif first:
                raise self._err(f"Q (peck depth) missing with {g_name(code)}")
        repeats = vals.get("L", vals.get("K", 1.0) if self.fanuc else 1.0)
        if repeats != int(repeats):
            raise self._err("canned cycle repeat count L must be a whole number")
        feed, inverse = self._move_feed(vals)
        if self.diameter_mode and "X" in vals:
            raise self._err("canned cycles in lathe diameter mode (G7) are not supported")
        call = cycles.CycleCall(
            code, vals[la] * u if la in vals else None, vals[lb] * u if lb in vals else None,
            z, r, int(repeats), q, p, vals["@"] * u if "@" in vals else None, vals.get("^"))
        if self.rot:
            call = self._cycle_rotated(call)
        il = self.cycle_il
        if il is None:
            il = self.pos[c]
        pos = self.pos[:]               # (expand moves it)
        try:
            # (as a MoveRun only where nothing reads the moves back: no compensation, no
            # lathe profile capture)
            end = cycles.expand(call, pos, self.off, (a, b, c), self.absolute,
                                self.retract_to_r, feed, (self.spindle_dir, self.speed),
                                self.line, self.out, inverse, il,
                                self.move_runs and self.comp is None and self.capture is None)
        except cycles.CycleError as exc:
            raise self._err(str(exc)) from None
        self.pos = pos
        self.pos_t = end        # (the last move's end: the next move starts at the same tuple)
        self.cycle_z, self.cycle_r, self.cycle_p, self.cycle_q, self.cycle_il = z, r, p, q, il

    def _cycle_rotated(self, call: "cycles.CycleCall") -> "cycles.CycleCall":
        """A cycle call in a rotated coordinate system (G17 G90, Cartesian words only): the hole
        position taken to the machine (``gcode.frames``) and given back as words that
        ``cycles.expand`` offsets by translation only."""
        if self.plane != "xy" or not self.absolute or call.polar_radius is not None \
                or call.polar_angle_deg is not None:
            raise self._err("canned cycles in a rotated coordinate system (G10 L2 R) are "
                            "supported in G17 G90 with X/Y words only")
        prog = self._program_pos()
        hole = self._machine_pos([prog[0] if call.a_word is None else call.a_word,
                                  prog[1] if call.b_word is None else call.b_word] + prog[2:])
        return dataclasses.replace(call, a_word=hole[0] - self.off[0],
                                   b_word=hole[1] - self.off[1])


