"""The interpreter's machine state: position, frames, modal state, parameters, error reporting.

:class:`MachineState` holds what a running program changes (machine mm / deg; G codes as integer
tenths, see ``gcode.modal``) and the parameter table (``#n``, ``#<name>``, the system parameters
LinuxCNC and Fanuc programs read). The other parts of the interpreter (``line_shapes``, ``block``,
``moves``, ``control``) are mixins over it; ``gcode.interpreter.Interpreter`` joins them.
"""

from __future__ import annotations

from pathlib import Path

from gcode import dialects, fanuc_threading, frames, subprogram_files
from gcode.blocks import Block, Num
from gcode.control import Control, Frame, LineReader
from gcode.errors import GCodeError
from gcode.lexer import parse_fast
from gcode.modal import G0, G40, G94, G95
from gcode.settings import Settings

AXIS_LETTERS = ("X", "Y", "Z", "A", "B", "C")
AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2, "A": 3, "B": 4, "C": 5}
AXIS_SET = frozenset(AXIS_LETTERS)
#: In-plane centre-offset letters per plane, in PLANE_AXES order.
ARC_OFFSET_LETTERS = {"xy": ("I", "J", "K"), "zx": ("K", "I", "J"), "yz": ("J", "K", "I")}


def parse_block(text: str, line_no: int = 1, *, file: str = "<string>",
                dialect: str = "linuxcnc") -> Block:
    """``gcode.parser.parse_line`` for a known dialect, importing the parser (and lark, and
    building the grammar: a tenth of a second) only when a line first needs the grammar."""
    block = parse_fast(text, line_no)
    if block is not None:
        return block
    from gcode.parser import parse_line_grammar
    return parse_line_grammar(text, line_no, file=file, dialect=dialect)


#: What a block can change: the ``MachineState`` attributes :meth:`MachineState._save` copies.
#: Control flow (subprogram frames, loops, the next line) is not in it, nor the tool table G10 L1
#: writes (``Settings.tools``).
MODAL_STATE = ("pos", "pos_t", "fast_state", "system", "work", "g92", "g92_saved", "tlo", "off",
               "g28", "g30", "u", "inch", "absolute", "arc_absolute", "plane", "motion", "feed",
               "feed_mode", "retract_to_r", "diameter_mode", "cycle_r", "cycle_z", "cycle_p",
               "cycle_q", "cycle_il", "spindle_dir", "speed", "mist", "flood", "tool_selected",
               "tool_in_spindle", "cutter_comp", "comp", "warned_missing_feed", "params",
               "named", "rotations", "rot", "probed", "thread_setup", "spline_ij", "nurbs",
               "lathe_setup", "css_k", "css_clamp", "units_pending")
#: What the apply functions a hot-loop line is handed to can change besides the position, motion
#: and feed (``HotPath._hot_call`` copies them, ``MachineState._rollback_move`` puts them back).
MOVE_STATE = ("retract_to_r", "cycle_il", "warned_missing_feed")


class ProgramStop(Exception):
    """Program end reached (M2/M30/M99 in the main program)."""


class MachineState:
    """The machine state while one program runs."""

    def __init__(self, source, dialect: str, settings: Settings, collect: bool,
                 reason: str = ""):
        self.dialect = dialect
        self.reason = reason
        self.fanuc = dialect == "fanuc"
        self.grbl = dialect == "grbl"
        #: the names grbl 1.1 lacks that a warning has named (``gcode.grbl_rules``)
        self.grbl_warned: set[str] = set()
        self.lenient = dialect != "linuxcnc"
        self.settings = settings
        self.collect = collect
        self.errors: list[GCodeError] = []
        self.parse = parse_block
        self.reader = LineReader(source, self.parse, dialect)
        self.main_reader = self.reader
        self.folders = subprogram_files.search_folders(source.name, settings.subroutine_path)
        self.sub_readers: dict[Path, LineReader] = {}
        self.out: list = []
        # position and frames (machine mm / deg)
        self.pos = [0.0] * 6
        self.system = 1
        self.work = {n: list(settings.work_offset(n)) for n in range(1, 10)}
        self.g92 = [0.0] * 6
        self.g92_saved = [0.0] * 6
        self.tlo = [0.0] * 6
        self.off = [0.0] * 6
        self.rotations = {n: 0.0 for n in range(1, 10)}   # G10 L2/L20 R, deg, per system
        self.rot = 0.0                                     # the active system's
        self._update_offsets()
        self.g28 = list(settings.g28_position)
        self.g30 = list(settings.g30_position)
        # modal state
        self.u = 1.0
        self.inch = False
        #: no G20/G21 yet and no move, in a dialect whose control has no power-on units a
        #: program can rely on (``dialects.units_warning``): the first move warns. While it is
        #: set the hot path is off, so only the general path (a program's header) checks it.
        self.units_pending = dialects.DEFAULT_UNITS.get(dialect) is None
        self.absolute = True
        self.arc_absolute = False
        self.plane = "xy"
        self.motion: "int | None" = G0 if self.lenient else None
        self.feed = 0.0
        self.feed_mode = G94
        self.retract_to_r = not self.fanuc
        self.diameter_mode = False
        self.cycle_r: "float | None" = None
        self.cycle_z: "float | None" = None
        self.cycle_p = 0.0
        self.cycle_q = 0.0
        self.cycle_il: "float | None" = None   # height before the first of a run of cycles
        self.spindle_dir = "off"
        self.speed = 0.0
        self.mist = self.flood = False
        self.tool_selected: "int | None" = None
        self.tool_in_spindle: "int | None" = None
        self.cutter_comp = G40
        self.comp = None            # gcode.cutter_comp.CompPath while compensation is on
        self.warned_missing_feed = False
        self.probed = False
        self.thread_setup = fanuc_threading.ThreadSetup()   # Fanuc G76 first block
        self.spline_ij = (0.0, 0.0)   # a G5's I J when it has none: the last G5's -P -Q
        self.nurbs = None             # an open G5.2 block: (order, ((x, y, w), ...), start pose)
        self.lathe_setup: dict = {}            # Fanuc G71-G75 first blocks, by code
        self.capture = None                    # gcode.lathe_block.ProfileCapture while running
        self.move_runs = False                 # canned-cycle moves as gcode.motion.MoveRun
        self.css_k: "float | None" = None      # G96: rpm x radius (mm), gcode.surface_speed
        self.css_clamp: "float | None" = None  # G50 S / G96 D, rpm
        self.css_reported: "float | None" = None   # the rpm of the last G96 Spindle segment
        # parameters
        self.params: dict[int, float] = {}
        self.named: dict[str, float] = {}
        self.frames: list[Frame] = []
        self.controls: list[Control] = []
        self.goto_loops: dict[int, Control] = {}
        self.executed = 0                      # blocks run so far (Settings.max_blocks)
        self.last_loop: "Control | None" = None   # the loop whose head was passed last
        self.next_line = 1
        self.line = 0
        self.block: "Block | None" = None
        self.text: "str | None" = None
        self.least_increment = settings.fanuc_least_increment if self.fanuc else None
        self.lathe = self.fanuc and dialects.is_fanuc_lathe(source.raw)
        if self.lathe:
            self.diameter_mode = True
            self.plane = "zx"               # a lathe control's power-on G18
        self._refresh_fast_state()

    def _refresh_fast_state(self) -> None:
        # the hot path assumes units-per-minute feeds, radius X and no coordinate rotation; it
        # keeps the position also as a tuple (pos_t), which the general path does not maintain
        # (and no cutter compensation or open G5.2 block: they need every move in the general
        # path)
        self.fast_state = (self.feed_mode == G94 and not self.diameter_mode
                           and self.least_increment is None and not self.rot
                           and self.comp is None and self.nurbs is None
                           and self.capture is None and self.css_k is None
                           and not self.units_pending)
        self.pos_t = None

    def _save(self) -> tuple:
        """A copy of the machine state (the attributes of :data:`MODAL_STATE`, in that order,
        then the number of queued events), for :meth:`_rollback` when a block raises. grbl keeps
        a block's new state apart until the block has passed every check; the same, cheaper:
        the state is changed by replacing values, never in place, so this copy is references.
        (Attribute by attribute: reading ``__dict__`` would slow every attribute access.)"""
        return (self.pos, self.pos_t, self.fast_state, self.system, self.work, self.g92,
                self.g92_saved, self.tlo, self.off, self.g28, self.g30, self.u, self.inch,
                self.absolute, self.arc_absolute, self.plane, self.motion, self.feed,
                self.feed_mode, self.retract_to_r, self.diameter_mode, self.cycle_r, self.cycle_z,
                self.cycle_p, self.cycle_q, self.cycle_il, self.spindle_dir, self.speed, self.mist,
                self.flood, self.tool_selected, self.tool_in_spindle, self.cutter_comp, self.comp,
                self.warned_missing_feed, self.params, self.named,
                self.rotations, self.rot, self.probed, self.thread_setup, self.spline_ij,
                self.nurbs, self.lathe_setup, self.css_k, self.css_clamp, self.units_pending,
                len(self.out))

    def _rollback(self, saved: tuple) -> None:
        """Back to the state of :meth:`_save`: the block that raised changes nothing and its
        events are dropped."""
        (self.pos, self.pos_t, self.fast_state, self.system, self.work, self.g92,
         self.g92_saved, self.tlo, self.off, self.g28, self.g30, self.u, self.inch,
         self.absolute, self.arc_absolute, self.plane, self.motion, self.feed,
         self.feed_mode, self.retract_to_r, self.diameter_mode, self.cycle_r, self.cycle_z,
         self.cycle_p, self.cycle_q, self.cycle_il, self.spindle_dir, self.speed, self.mist,
         self.flood, self.tool_selected, self.tool_in_spindle, self.cutter_comp, self.comp,
         self.warned_missing_feed, self.params, self.named,
         self.rotations, self.rot, self.probed, self.thread_setup, self.spline_ij,
         self.nurbs, self.lathe_setup, self.css_k, self.css_clamp, self.units_pending,
         mark) = saved
        del self.out[mark:]

    def _rollback_move(self, saved: tuple, pos: tuple, motion, feed: float) -> None:
        """Back to the state saved for a line of the hot loop (``HotPath._hot_call``: the
        attributes of :data:`MOVE_STATE`, in order, and the number of queued events; the loop
        holds the position, motion and feed) when the line raises. ``Motion._cycle`` keeps its
        sticky words only once it has made its moves, so they need no copy."""
        self.retract_to_r, self.cycle_il, self.warned_missing_feed, mark = saved
        del self.out[mark:]
        self.pos = list(pos)
        self.pos_t = None
        self.motion = motion
        self.feed = feed

    def _record(self, exc: GCodeError) -> None:
        self.errors.append(exc)
        if not self.collect:
            raise exc

    def _err(self, message: str, col: int = 0, hint: "str | None" = None,
             word: str = "") -> GCodeError:
        """The error at this line; ``word`` (e.g. ``"M98"``) puts the column on that word, and
        without a column it points at the block's first character."""
        blk = self.block
        text = blk.text if blk is not None else self.text
        if not col and text:
            at = text.upper().find(word.upper()) if word else -1
            col = at + 1 if at >= 0 else len(text) - len(text.lstrip()) + 1
        return GCodeError(message, file=self.reader.source.name, line=self.line, col=col,
                          source_line=text, hint=hint)


    # ------------------------------------------------------------------------------ helpers
    def _feed_out(self) -> float:
        if self.feed_mode == G95:
            return self.feed * (self.speed if self.css_k is None else self._rpm_now())
        return self.feed

    def _update_offsets(self) -> None:
        w = self.work[self.system]
        g92, tlo = self.g92, self.tlo
        self.off = [w[i] + g92[i] + tlo[i] for i in range(6)]
        self.rot = self.rotations[self.system]

    def _program_pos(self, pos=None) -> list:
        """The program point (mm / deg) of machine point ``pos`` (default: where the tool is),
        ``gcode.frames``."""
        return frames.to_program(self.pos if pos is None else pos, self.g92,
                                 self.work[self.system], self.tlo, self.rot)

    def _machine_pos(self, prog) -> list:
        return frames.to_machine(prog, self.g92, self.work[self.system], self.tlo, self.rot)

    def _eval(self, expr, col: int = 0) -> float:
        from gcode.expressions import evaluate
        try:
            return float(evaluate(expr, self._get_param, exists=self._exists))
        except GCodeError as exc:
            if exc.line:
                raise
            raise self._err(exc.message, col) from None
        except (ZeroDivisionError, OverflowError, ValueError) as exc:
            raise self._err(f"cannot evaluate expression: {exc}", col) from None

    def _exists(self, name) -> bool:
        name = str(name).lower()
        return name in self.named

    def _param_number(self, ref, col: int = 0) -> "int | str":
        if isinstance(ref, str):
            return ref
        if isinstance(ref, Num):
            v = ref.value
        elif isinstance(ref, float | int):
            v = float(ref)
        else:
            v = self._eval(ref, col)
        n = round(v)
        if abs(v - n) > 1e-4 or n < 0:
            raise self._err(f"parameter number #{v:g} is not a whole number", col)
        return n

    def _get_param(self, ref) -> float:
        if isinstance(ref, str):
            key = ref.lower()
            if key in self.named:
                return self.named[key]
            sysval = self._named_system(key)
            if sysval is not None:
                return sysval
            raise GCodeError(f"named parameter #<{ref}> is not defined")
        if not isinstance(ref, int):
            ref = self._param_number(ref)
        if ref in self.params:
            return self.params[ref]
        return self._system_param(ref)

    def _named_system(self, key: str) -> "float | None":
        axes = {"_x": 0, "_y": 1, "_z": 2, "_a": 3, "_b": 4, "_c": 5}
        if key in axes:
            i = axes[key]
            return self._program_pos()[i] / (self.u if i < 3 else 1.0)
        if key == "_value":
            return 0.0
        return None

    def _system_param(self, n: int) -> float:
        u = self.u
        if 5161 <= n <= 5166:
            i = n - 5161
            return self.g28[i] / (u if i < 3 else 1.0)
        if 5181 <= n <= 5186:
            i = n - 5181
            return self.g30[i] / (u if i < 3 else 1.0)
        if 5211 <= n <= 5216:
            i = n - 5211
            return self.g92[i] / (u if i < 3 else 1.0)
        if n == 5220:
            return float(self.system)
        if 5221 <= n <= 5400 and (n - 5221) % 20 < 6:
            system = (n - 5221) // 20 + 1
            i = (n - 5221) % 20
            if system <= 9:
                return self.work[system][i] / (u if i < 3 else 1.0)
        if 5230 <= n <= 5390 and (n - 5230) % 20 == 0:
            return self.rotations[(n - 5230) // 20 + 1]
        if n == 5400:
            return float(self.tool_in_spindle or 0)
        if 5420 <= n <= 5425:
            i = n - 5420
            return self._program_pos()[i] / (u if i < 3 else 1.0)
        if self.fanuc:
            if 5001 <= n <= 5006 or 5041 <= n <= 5046:   # block end / current, work coords
                i = (n - 5001) % 40
                return self._program_pos()[i] / (u if i < 3 else 1.0)
            if 5021 <= n <= 5026:                      # machine coordinates
                i = n - 5021
                return self.pos[i] / (u if i < 3 else 1.0)
            if n == 4001:
                return float(self.motion or 0) / 10
            if n == 4003:
                return 90.0 if self.absolute else 91.0
            if n == 4006:
                return 20.0 if self.inch else 21.0
            if n == 4014:
                return 53.0 + self.system
            if n == 4109:
                return self.feed / u
            if n == 4120:
                return float(self.tool_in_spindle or 0)
        return 0.0

    def _assign(self, assignments) -> None:
        # LinuxCNC: all right-hand sides are evaluated before any parameter is set
        values = [(self._param_number(a.target.ref, a.col), self._eval(a.value, a.col), a.col)
                  for a in assignments]
        # new tables, not changed in place: MachineState._save keeps the old ones
        self.params = dict(self.params)
        self.named = dict(self.named)
        for key, value, col in values:
            self._set_param(key, value, col)

    def _set_param(self, key, value: float, col: int = 0) -> None:
        if isinstance(key, str):
            self.named[key.lower()] = value
            return
        if self.fanuc and key == 3000:
            raise self._err(f"program alarm #3000 = {value:g}", col)
        if key == 0 and self.fanuc:
            raise self._err("#0 (vacant) cannot be assigned", col)
        if key > 5602 and not self.fanuc:
            raise self._err(f"parameter #{key} out of range (1..5602)", col)
        self.params[key] = value

