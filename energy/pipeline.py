"""The program pipeline: parse -> replan -> simulate the original and the replanned program -> account.

``audit(path, machine)`` streams a program through ``gcode.interpret`` and ``planner.replan`` and
simulates every segment twice, in program order, each version carrying its machine state (controller
and plant) from one segment to the next: ``"original"`` follows the conventional trajectories (how
the machine moves the program today), ``"replanned"`` the OT/OE plans where a rapid was replanned
and the conventional trajectories elsewhere. The same controller with the same gains moves both.
Where an axis follows the same reference in both versions from agreeing states (a replanned
rapid's transient has died out, or there was none), it is simulated once and the result accounted
to both; an axis that stands through a long segment gets the stand-still's closed form
(:class:`SimulationOptions`: both shortcuts, the full simulation their oracle).

A plan is kept only when its simulated total energy (axis + stand-by + spindle over its duration)
is lower than the G00's (:func:`plan_loss_j`); otherwise the rapid keeps its G00 with the reason
code ``no_saving``, in every output (the audit's figures, the annotations, ``optimize``).

Streaming: segments are simulated in small batches (one kernel call per axis and version for up to
``BATCH_SAMPLES`` samples) and their arrays dropped once accounted, except for the ``keep_top``
replanned rapids with the largest axis-energy saving, which are kept (copied) with both simulated
versions for the report's plots. ``on_segment(version, planned, t0_s, sims)`` sees every simulated
segment in program order (original then replanned for each; the MCAP log uses it) — its arrays are
views into the batch's buffers: copy what you keep. A segment longer than
``planner.trajectory.PIECE_STEPS`` steps (a long feed or arc) is built and simulated in pieces,
the drives' state carried (memory does not grow with its duration): ``on_segment`` sees its pieces
first, each as ``on_segment(version, planned, t0_s, piece_sims, piece=True)`` (times from the
segment's start, cumulative energy from it), then the segment's own call, whose arrays hold
``energy.simulate.KEEP_SAMPLES`` of its samples and whose figures are those of all of them.
``progress(done, total)`` drives a progress
bar: segments read of the program's segments (counted by the check of the whole program that
runs first, :func:`energy.validate.check_program`), or lines when ``path_or_source`` is already
motion.

``AuditResult.summary`` (``energy.accounts.summarize``) holds: ``cycle_time_s``, ``axis_energy_j``,
``axis_energy_noregen_j``, ``standby_energy_j``, ``spindle_energy_j``, ``spindle_time_s``,
``total_energy_j``, ``total_kwh`` — each ``{"original": .., "replanned": ..}`` —, ``savings_pct``
(of the total energy), ``axis_savings_pct``, ``time_savings_pct``, ``rapids``, ``replanned_rapids``,
``not_replanned`` ({reason code: count}), ``not_replanned_groups`` (per code: count, readable text
with the range of the values, hint; ``energy.accounts.ReasonGroups.table``), ``energy_by_category_j`` ({rapids (G00s),
rapid_feeds (G1s taken as rapids: --fast-feed, air cuts), feeds, arcs, dwell,
tool_change, standby, spindle: {original, replanned}}), ``by_tool`` ({tool: {time_s, energy_j,
axis_energy_j: {original, replanned}}}; tool 0 = none; ``energy_j`` includes stand-by and spindle),
``fast_feed`` (only when ``--fast-feed`` G1s were replanned: ``replanned``, ``time_saved_s``,
``standby_spindle_saved_j``, ``axis_energy_saved_j``), ``machine``, ``file``, ``dialect``, ``segments`` (every canonical segment, events included),
``moves`` (rapids, feeds and arcs), ``segment_counts`` (both and per kind:
``energy.segment_counts.segment_counts``), ``samples_simulated``, ``not_simulated`` (the
constructs not simulated, per code: ``code``, ``what``, ``lines``), ``not_simulated_lines_pct``
(their share of the program's lines), ``warnings`` (readable lines about all that).
"""

from __future__ import annotations

import heapq
import itertools
import os
import re
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from energy.accounts import (VERSIONS, AccountsBuilder, ReasonGroups, SegmentTableBuilder,
                             StringColumn, axis_account, segment_saving_j, summarize)
from energy.columns import ColumnStore
from energy.lathe_signs import LatheSigns, mill_warning
from energy.not_simulated import NotSimulatedTally, warning_text
from energy.segment_counts import segment_counts
from energy.travel import BeyondReach, TravelCheck
from energy.simulate import (ControllerOptions, CurrentNoise, SimulatedAxis, draws_noise,
                             simulate_axis_batch, simulate_runs_in_pieces, standing_trajectory,
                             states_agree)
from gcode.errors import GCodeError
from gcode import grbl_rules
from planner.errors import MachineError
from planner.inverse_dynamics import standing_still
from planner.machine_file import presets_with_axis
from planner.machine import Axis, Machine
from planner.plan import PlannedSegment
from planner import trajectory
from planner.trajectory import StandingTrajectory, WindowedTrajectory, WindowSource

OnSegment = Callable[[str, PlannedSegment, float, "dict[str, SimulatedAxis]"], None]
Progress = Callable[[int, int], None]


@dataclass(frozen=True, slots=True)
class SimulationOptions:
    """How the drives are simulated. ``plant``: the true machine (same axis names) when it differs
    from the one the controller is tuned and the program planned for (see :func:`scaled_plant`);
    ``noise``: current measurement noise; ``controller``: controller options.

    Two shortcuts, on by default, each off for the full simulation they are tested against
    (``tests/test_simulate_shortcuts.py``): ``share_versions`` — an axis whose references over a
    batch (or a long segment's piece) are the same in both versions and whose states at its start
    agree to round-off (``energy.simulate.states_agree``: a replanned rapid's transient has died
    out) is simulated once and the result accounted to both, the figures of simulating it twice
    to round-off (the same bits where the states are); ``standing_closed_form`` — an axis that
    stands through a long segment (``energy.simulate.standing_of``) gets the stand-still's closed
    form once settled, its figures the sampled ones to round-off (1e-11 relative);
    ``cruise_closed_form`` — an axis that cruises through a long stretch of a segment (constant
    speed, current and voltage: ``energy.simulate.cruise_of``) is simulated until the loop has
    settled on the cruise and the settled step repeated for the rest, and an axis that stands
    through a run of short segments likewise, their figures the sampled ones to round-off (PMSM
    axes only: a DC drive's sample costs less than the shortcut). None acts with current noise
    (each version draws its own)."""
    plant: "Machine | None" = None
    noise: "CurrentNoise | None" = None
    controller: "ControllerOptions | None" = None
    share_versions: bool = True
    standing_closed_form: bool = True
    cruise_closed_form: bool = True


@dataclass(slots=True)
class SegmentRecord:
    """A light record of one segment of the program (kept for every segment)."""
    index: int
    line: int
    kind: str
    tool: "int | None"
    rapid_class: "str | None"
    eligible: bool
    reason: str
    roles: "dict[str, str]"
    duration_original_s: float
    duration_replanned_s: float
    energy_original_j: float = 0.0       # axis input energy, J
    energy_replanned_j: float = 0.0
    replanned: bool = False
    reason_code: str = ""                # planner.errors.Reason of a rapid kept as G00
    spindle_on: bool = False             # the spindle turns through this segment

    @property
    def saving_j(self) -> float:
        """The axis energy saved (J)."""
        return self.energy_original_j - self.energy_replanned_j

    def total_saving_j(self, machine: Machine) -> float:
        """The total energy saved (J): axis + stand-by + spindle over each version's time, the
        figure a plan is kept and ranked by (:func:`energy.accounts.segment_saving_j`)."""
        return segment_saving_j(
            machine, {"original": self.duration_original_s, "replanned": self.duration_replanned_s},
            {"original": self.energy_original_j, "replanned": self.energy_replanned_j},
            self.spindle_on)


class SegmentRecords(Sequence):
    """The :class:`SegmentRecord` of every segment, held column by column in compact arrays (a
    150k-line program has 150k of them: some 300 bytes each as objects, ~60 here); a record is
    made when it is read."""

    _FLOATS = ("duration_original_s", "duration_replanned_s", "energy_original_j",
               "energy_replanned_j")

    def __init__(self) -> None:
        self._ints = {k: array("q") for k in ("index", "line", "tool")}
        self._bools = {k: array("b") for k in ("eligible", "replanned", "spindle_on")}
        self._floats = {k: array("d") for k in self._FLOATS}
        self._texts = {k: StringColumn() for k in ("kind", "rapid_class", "reason", "reason_code")}
        self._roles: "dict[int, dict[str, str]]" = {}     # row -> roles, replanned rapids only

    def append(self, rec: SegmentRecord) -> None:
        row = len(self)
        self._ints["index"].append(rec.index)
        self._ints["line"].append(rec.line)
        self._ints["tool"].append(-1 if rec.tool is None else int(rec.tool))
        self._bools["eligible"].append(bool(rec.eligible))
        self._bools["replanned"].append(bool(rec.replanned))
        self._bools["spindle_on"].append(bool(rec.spindle_on))
        for k in self._FLOATS:
            self._floats[k].append(getattr(rec, k))
        for k, column in self._texts.items():
            column.append(getattr(rec, k))
        if rec.roles:
            self._roles[row] = rec.roles

    def __len__(self) -> int:
        return len(self._ints["index"])

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[j] for j in range(*k.indices(len(self)))]
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError("segment record index out of range")
        tool = self._ints["tool"][k]
        return SegmentRecord(
            index=self._ints["index"][k], line=self._ints["line"][k],
            tool=None if tool < 0 else tool, eligible=bool(self._bools["eligible"][k]),
            replanned=bool(self._bools["replanned"][k]), roles=self._roles.get(k, _NO_ROLES),
            spindle_on=bool(self._bools["spindle_on"][k]),
            **{name: column.value(k) for name, column in self._texts.items()},
            **{name: self._floats[name][k] for name in self._FLOATS})


@dataclass(slots=True)
class AuditResult:
    """What an audit found. The per-segment tables live in temporary files
    (``energy.columns.ColumnStore``: ``table`` one row per segment and version, ``axis_rows`` one
    per segment, version and axis, or None when the audit was asked not to keep them); the pandas
    frames :attr:`segment_table` and :attr:`accounts` are made from them when first asked for."""
    path: str
    machine: Machine
    dialect: str
    segments: "SegmentRecords"            # a sequence of SegmentRecord
    summary: dict
    table: "ColumnStore"                  # energy.accounts.SEGMENT_SCHEMA
    axis_rows: "ColumnStore | None" = None    # energy.accounts.ACCOUNT_SCHEMA
    #: the replanned rapids with the largest total saving (axis + stand-by + spindle), largest first
    top_rapids: "list[tuple[PlannedSegment, dict[str, dict[str, SimulatedAxis]]]]" = \
        field(default_factory=list)
    stock: "object | None" = None       # energy.stock.StockResult when a stock was given
    _frames: dict = field(default_factory=dict, repr=False)

    @property
    def segment_table(self) -> "pd.DataFrame":
        """``energy.accounts.segment_table`` of the accounts (a pandas frame, made once)."""
        if "segments" not in self._frames:
            self._frames["segments"] = self.table.frame()
        return self._frames["segments"]

    @property
    def accounts(self) -> "pd.DataFrame":
        """The long accounts table, one row per (version, segment, axis) (``energy.accounts``)."""
        if self.axis_rows is None:
            raise ValueError("this audit did not keep its per-axis accounts (axis_accounts=False)")
        if "accounts" not in self._frames:
            from energy.accounts import COLUMNS
            self._frames["accounts"] = self.axis_rows.frame(list(COLUMNS))
        return self._frames["accounts"]


def scaled_plant(machine: Machine, *, inertia_factor: float = 1.0) -> Machine:
    """The machine with every axis's total inertia scaled by ``inertia_factor`` (the robustness
    study of thesis 6.7 uses +10%: 1.1), put on the load inertia so the motor stays the same."""
    axes = {}
    for name, ax in machine.axes.items():
        extra = (inertia_factor - 1.0) * ax.J_total_kg_m2
        axes[name] = replace(ax, load_inertia_kg_m2=ax.load_inertia_kg_m2 + extra)
    return replace(machine, axes=axes, name=f"{machine.name} (inertia ×{inertia_factor:g})")


def _hold_current_a(axis: Axis) -> float:
    m = axis.motor
    k_t = m.lambda_v_s_rad if m.kind == "dc" else 1.5 * m.pole_pairs * m.lambda_v_s_rad
    return axis.gravity_torque_n_m / k_t


def _count_lines(path: Path) -> int:
    n = 0
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            n += chunk.count(b"\n")
    return n + 1


def _replan(machine: Machine, motion, options):
    """``planner.replan`` (imported here, not at module load: the planner's solvers are heavy)."""
    from planner.replan import replan
    return replan(machine, motion, options=options)


def resolve_machine(machine) -> Machine:
    """``machine`` as a :class:`Machine` (a preset name or a TOML path is loaded)."""
    if isinstance(machine, Machine):
        return machine
    from planner import load_machine
    return load_machine(machine)


def machine_settings(settings, machine: Machine):
    """The interpreter's settings for a program run on ``machine``: its ``max_spindle_rpm`` caps
    G96 unless the settings give their own (``--max-spindle-rpm``), and a grbl controller
    (``[controller] kind = "grbl"``) makes ``--dialect auto`` read a program that shows no
    dialect's signs as grbl (``Settings.auto_dialect``)."""
    from gcode import Settings
    changes = {}
    if machine.max_spindle_rpm is not None and (settings is None
                                                or settings.max_spindle_rpm is None):
        changes["max_spindle_rpm"] = machine.max_spindle_rpm
    if machine.controller.kind == "grbl":
        changes["auto_dialect"] = "grbl"
    if not changes:
        return settings
    return replace(settings or Settings(), **changes)


def _motion_of(path_or_source, dialect: str, settings=None):
    """The motion stream and a label for the file (``settings``: ``gcode.Settings`` or None)."""
    if isinstance(path_or_source, (str, os.PathLike)):
        from gcode import interpret
        return interpret(path_or_source, dialect=dialect, settings=settings), str(path_or_source)
    if hasattr(path_or_source, "lines"):           # a gcode Source
        from gcode import interpret
        return interpret(path_or_source, dialect=dialect, settings=settings), str(
            getattr(path_or_source, "path", "<source>"))
    return iter(path_or_source), "<motion>"        # already canonical segments


class _DialectTap:
    """Passes the motion through, noting the interpreter's dialect choice (an ``Event`` with code
    ``"dialect"`` and detail ``"<name> (<why>)"``), the constructs it did not simulate
    (:mod:`energy.not_simulated`) and its warning about a program without units (``"units"``)."""

    def __init__(self, motion: Iterable, dialect: str, travel: "TravelCheck | None" = None):
        self._motion = motion
        self.travel = travel
        self.dialect = dialect
        self.reason = ""
        self.not_simulated = NotSimulatedTally()
        self.lathe = LatheSigns()
        self.grbl_lacks: list = []   # the interpreter's "grbl" events (codes grbl 1.1 lacks)
        self.units = ""              # its "units" event: moves before any G20/G21
        self.last_line = 0
        self.last = None          # the segment handed on last (the one being planned)
        self.count = 0            # segments handed on

    def __iter__(self):
        for seg in self._motion:
            self.last = seg
            self.count += 1
            self.not_simulated.observe(seg)
            self.lathe.observe(seg)
            if self.travel is not None:
                self.travel.observe(seg)
            self.last_line = max(self.last_line, getattr(seg, "line", 0))
            if seg.kind == "event":
                if seg.code.lower() == "dialect":
                    name, _, why = seg.detail.partition(" (")
                    self.dialect, self.reason = name.strip(), why.rstrip(")")
                elif seg.code == "grbl":
                    self.grbl_lacks.append(seg)
                elif seg.code == "units":
                    self.units = seg.detail
            yield seg


def audit(path_or_source, machine, *, dialect: str = "auto", replan_options=None,
          on_segment: "OnSegment | None" = None, keep_top: int = 10,
          progress: "Progress | None" = None,
          simulation: "SimulationOptions | None" = None, stock=None,
          settings=None, axis_accounts: bool = True) -> AuditResult:
    """Audit a program: ``path_or_source`` is a path, a ``gcode.Source`` or an iterable of canonical
    segments; ``machine`` a :class:`Machine`, a preset name or a TOML path. ``stock``: an
    ``energy.stock.StockOptions`` to model the material removed (needs a path or a Source);
    ``settings`` the interpreter's ``gcode.Settings`` (default: its defaults);
    ``axis_accounts=False`` keeps no per-axis accounts (``AuditResult.accounts``), only the
    segment table (the commands do so: they write nothing per axis). Raises ``GCodeError`` /
    ``MachineError`` for the user's mistakes."""
    machine = resolve_machine(machine)
    settings = machine_settings(settings, machine)
    # The whole program first (seconds): its mistakes before minutes of simulation, and its
    # segment count, the unit of the progress bar's work.
    total_segments = 0
    if isinstance(path_or_source, (str, os.PathLike)) or hasattr(path_or_source, "lines"):
        from energy.validate import check_program
        checked, label = _motion_of(path_or_source, dialect, settings)
        try:
            total_segments = check_program(checked, machine)
        except MachineError as exc:
            if getattr(exc, "segment", None) is None:
                raise
            raise located_error(exc, machine, label, exc.segment, path_or_source) from None
    stock_result = None
    if stock is not None:
        from energy.stock.audit import run_stock_pass
        stock_result = run_stock_pass(path_or_source, stock, dialect=dialect,
                                      clearance_mm=getattr(replan_options, "clearance_mm", None),
                                      settings=settings, machine=machine)
        if stock.replan_air_cuts and stock_result.replannable_air:
            from planner.replan import ReplanOptions
            replan_options = replace(replan_options or ReplanOptions(),
                                     air_feeds=frozenset(stock_result.replannable_air))
    sim_opts = simulation or SimulationOptions()
    plant = sim_opts.plant or machine
    dt = machine.sample_time_s
    motion, label = _motion_of(path_or_source, dialect, settings)
    tap = _DialectTap(motion, dialect, TravelCheck(machine))
    if progress is not None and total_segments:
        shown = progress
        def progress(done_lines, total_lines):      # segments read so far, not lines
            shown(min(tap.count, total_segments), total_segments)
    total_lines = 0
    if progress is not None and isinstance(path_or_source, (str, os.PathLike)):
        total_lines = _count_lines(Path(path_or_source))

    run = _Run(machine, plant, sim_opts, on_segment, keep_top, progress, total_lines,
               axis_accounts)
    try:
        for ps in _replan(machine, tap, replan_options):
            run.add(ps)
    except MachineError as exc:
        if tap.last is None or exc.field:      # a bad machine file, not a program line
            raise
        raise located_error(exc, machine, label, tap.last, path_or_source) from None
    run.flush()

    table = run.table.finish()
    summary = summarize(None, machine, file=label, rapids=run.rapids,
                        replanned_rapids=run.replanned_rapids, not_replanned=run.not_replanned,
                        segments=table)
    summary["dialect"] = tap.dialect
    lines = total_lines or (_count_lines(Path(path_or_source))
                            if isinstance(path_or_source, (str, os.PathLike)) else tap.last_line)
    summary["not_simulated"], summary["not_simulated_lines_pct"] = tap.not_simulated.summary(lines)
    summary["warnings"] = [w for w in (tap.units, warning_text(summary["not_simulated"],
                                                    summary["not_simulated_lines_pct"])) if w]
    summary["warnings"] += tap.travel.warnings()
    summary["warnings"] += [w for w in (mill_warning(tap.lathe, machine),
                                        grbl_rules.audit_warning(tap.grbl_lacks)) if w]
    summary["dialect_reason"] = tap.reason
    counts = segment_counts(rec.kind for rec in run.records)
    summary["segments"] = counts["segments"]
    summary["moves"] = counts["moves"]
    summary["segment_counts"] = counts
    summary["samples_simulated"] = run.samples
    if not counts["moves"] and not summary["cycle_time_s"]["original"]:
        # an empty file, or one of comments only, audits to zeros: say so rather than print
        # a table of them as if the part took no energy
        summary["warnings"].append("the program has no moves (no G0, G1, G2/G3 or cycle): "
                                   "its figures are all zero; is it the file you meant?")
    if progress is not None:
        done = max(total_lines, run.last_line)
        progress(done, done)
    top_rapids = [item[2] for item in sorted(run.top, key=lambda it: (-it[0], it[1]))]
    result = AuditResult(path=label, machine=machine, dialect=tap.dialect, segments=run.records,
                         summary=summary, table=table,
                         axis_rows=run.builder.store if axis_accounts else None,
                         top_rapids=top_rapids, stock=stock_result)
    if stock_result is not None:
        from energy.stock.audit import add_cutting_energy, stock_summary
        block = stock_summary(stock_result, result.segment_table, machine, stock.material)
        add_cutting_energy(summary, block)
        summary["stock"] = block
    return result


#: A batch of segments is simulated in one kernel call per axis and version once it holds this
#: many samples or segments (Python's per-call cost is then paid once per batch, not per segment,
#: and the ~80 bytes per sample the kernel reads and writes stay in the CPU caches: ~1.6 MB).
BATCH_SAMPLES = 20_000
BATCH_SEGMENTS = 512


class _Run:
    """The state of one audit: the machine state per version and axis, the running times, the
    accounts being built, the records, the top rapids; segments are buffered in small batches."""

    def __init__(self, machine: Machine, plant: Machine, sim_opts: SimulationOptions,
                 on_segment, keep_top: int, progress, total_lines: int,
                 axis_accounts: bool = True):
        self.machine, self.plant, self.sim_opts = machine, plant, sim_opts
        self.on_segment, self.keep_top, self.progress = on_segment, keep_top, progress
        self.total_lines = total_lines
        self.dt = machine.sample_time_s
        self.builder = AccountsBuilder()        # this batch's rows, then spilled or dropped
        self.keep_axis_rows = axis_accounts
        self.table = SegmentTableBuilder()
        self.records = SegmentRecords()
        self.top: list = []                              # min-heap of (saving, tie, item)
        self._tie = itertools.count()
        self.states = {v: {name: None for name in machine.axes} for v in VERSIONS}
        self.last_mm = {v: {} for v in VERSIONS}
        self.t_now = {v: 0.0 for v in VERSIONS}
        self.spindle_on = False
        self.rapids = self.replanned_rapids = 0
        self.not_replanned = ReasonGroups()
        self.samples = 0
        self.last_line = 0
        self._batch: list[PlannedSegment] = []
        self._batch_samples = 0
        self._pieced_samples: "dict[str, int | None]" = {}    # of the long segment in hand
        # the references made for axes a segment leaves out, by (segment, axis, position, samples):
        # both versions standing at the same place get the same object (share_versions)
        self._standing: "dict[tuple, object]" = {}
        # the original version of the batch in hand, per axis: (references, state at the start,
        # simulated segments, state at the end), which the replanned version may share
        self._original: "dict[str, tuple]" = {}
        # with current noise each version draws its own (a shared state would share its generator)
        self._share = sim_opts.share_versions and not draws_noise(sim_opts.noise)
        # PMSM drives only: a DC drive's sample (~50 ns) costs less than the closed form's Python
        # per chunk of samples saves (measured: the thesis-dc audit of a 4.4 h program slower)
        self._cruise = sim_opts.cruise_closed_form and any(
            axis.motor.kind != "dc" for axis in machine.axes.values())

    def add(self, ps: PlannedSegment) -> None:
        if _is_long(ps):
            self.flush()
            self._long(ps)
            return
        self._batch.append(ps)
        self._batch_samples += max((tr.samples for tr in ps.conventional.values()), default=0)
        if self._batch_samples >= BATCH_SAMPLES or len(self._batch) >= BATCH_SEGMENTS:
            self.flush()

    @staticmethod
    def _version(ps: PlannedSegment, version: str):
        if version == "original":
            return ps.conventional, ps.duration_s
        return ps.replanned, (ps.plan.duration_s if ps.plan is not None else ps.duration_s)

    def _segment_refs(self, ps: PlannedSegment, version: str) -> "dict[str, object] | None":
        """The reference of every machine axis over ``ps`` in ``version`` (an axis its
        trajectories leave out stands where it is), None when nothing is simulated; the axes'
        end positions noted."""
        machine, dt = self.machine, self.dt
        last = self.last_mm[version]
        trajs, duration = self._version(ps, version)
        if not trajs and duration <= 0.0:
            return None
        n_samples = max((tr.samples for tr in trajs.values()), default=0)
        still = n_samples == 0          # a duration without motion: a stand-still
        if still:
            n_samples = int(round(duration / dt)) + 1
        refs = {}
        for name, axis in machine.axes.items():
            ref = trajs.get(name)
            if ref is None:
                pos = last.get(name, _start_mm(ps.segment, name))
                key = (ps.index, name, pos, n_samples, still)
                ref = self._standing.get(key)
                if ref is None:
                    long = n_samples > trajectory.PIECE_STEPS + 1
                    ref = self._standing[key] = (
                        standing_still(axis, dt, pos, n_samples - 1) if still else
                        _standing_windows(axis, pos, n_samples, dt) if long else
                        standing_trajectory(axis, pos, n_samples, dt, _hold_current_a(axis)))
            if ref.samples:
                last[name] = float(ref.window(ref.samples - 1, ref.samples - 1).position_mm[-1]
                                   if isinstance(ref, WindowedTrajectory) else ref.position_mm[-1])
            refs[name] = ref
        return refs

    def _simulate(self, batch: "list[PlannedSegment]", version: str
                  ) -> "list[dict[str, SimulatedAxis] | None]":
        """Simulate one version of the batch: per axis one kernel call over its segments."""
        machine, dt = self.machine, self.dt
        refs: dict[str, list] = {name: [] for name in machine.axes}
        simulated: list[bool] = []
        for ps in batch:
            seg_refs = self._segment_refs(ps, version)
            simulated.append(seg_refs is not None)
            for name, ref in (seg_refs or {}).items():
                refs[name].append(ref)
        per_axis = {}
        states = self.states[version]
        for name, axis in machine.axes.items():
            if not refs[name]:
                continue
            start = states[name]
            twin = self._original.get(name) if version == "replanned" else None
            if (twin is not None and self._share
                    and len(twin[0]) == len(refs[name])
                    and all(a is b for a, b in zip(twin[0], refs[name]))
                    and states_agree(twin[1], start)):
                sims, states[name] = twin[2], twin[3]
            else:
                sims, states[name] = simulate_axis_batch(
                    axis, refs[name], start, dt_s=dt, plant_axis=self.plant.axes[name],
                    noise=self.sim_opts.noise, controller=self.sim_opts.controller,
                    standing_closed_form=self.sim_opts.standing_closed_form,
                    cruise_closed_form=self._cruise and axis.motor.kind != "dc")
            if version == "original":
                self._original[name] = (refs[name], start, sims, states[name])
            per_axis[name] = iter(sims)
        return [{name: next(it) for name, it in per_axis.items()} if sim else None
                for sim in simulated]

    def flush(self) -> None:
        batch, self._batch, self._batch_samples = self._batch, [], 0
        if not batch:
            return
        before = {name: st for name, st in self.states["replanned"].items()}
        last_before = dict(self.last_mm["replanned"])
        sims = {v: self._simulate(batch, v) for v in VERSIONS}
        # a plan that does not save total energy is refused and the batch's replanned version
        # simulated again from the same state (each round only refuses: it ends)
        while self._refuse_losers(batch, sims):
            self.states["replanned"] = dict(before)
            self.last_mm["replanned"] = dict(last_before)
            sims["replanned"] = self._simulate(batch, "replanned")
        for k, ps in enumerate(batch):
            self._account(ps, {v: sims[v][k] for v in VERSIONS})
        self._original.clear()
        self._standing.clear()
        self._store_rows()

    def _store_rows(self) -> None:
        """The accounted rows into the segment table; the per-axis rows spilled or dropped."""
        self.table.add_runs(self.builder.store)
        if self.keep_axis_rows:
            self.builder.store.spill()
        else:
            self.builder.store.clear_memory()

    def _long(self, ps: PlannedSegment) -> None:
        """A segment longer than ``planner.trajectory.PIECE_STEPS`` in either version, simulated on
        its own in pieces (:func:`energy.simulate.simulate_runs_in_pieces`; ``on_segment`` sees
        each piece with ``piece=True`` before the segment's own call). A plan is decided on a
        first, silent pass of its version, so that what is streamed is the version kept (with
        ``on_segment``, the kept version is simulated again: long replanned rapids are rare)."""
        self._pieced_samples = {v: None for v in VERSIONS}
        if ps.plan is None:            # both versions follow the same references: together
            sims = self._pieces(ps, VERSIONS, stream=True)
        else:
            sims = self._pieces(ps, ("original",), stream=True)
            before = dict(self.states["replanned"])
            last_before = dict(self.last_mm["replanned"])
            trial = self._pieces(ps, ("replanned",), stream=False)["replanned"]
            loss_j = None if trial is None or sims["original"] is None else plan_loss_j(
                self.machine, self.spindle_on, {v: self._version(ps, v)[1] for v in VERSIONS},
                {"original": sum(a.input_energy_j for a in sims["original"].values()),
                 "replanned": sum(a.input_energy_j for a in trial.values())})
            if loss_j is not None:
                refuse_no_saving(ps, loss_j)
            if loss_j is not None or self.on_segment is not None:
                self.states["replanned"] = before
                self.last_mm["replanned"] = last_before
                sims.update(self._pieces(ps, ("replanned",), stream=True))
            else:
                sims["replanned"] = trial
        self._account(ps, sims, self._pieced_samples)
        self._standing.clear()
        self._store_rows()

    def _pieces(self, ps: PlannedSegment, versions: "tuple[str, ...]", *, stream: bool
                ) -> "dict[str, dict[str, SimulatedAxis] | None]":
        """``versions`` of the long segment ``ps``, {version: sims}: in pieces (together) where
        it is long, else as a batch of one."""
        out: "dict[str, dict[str, SimulatedAxis] | None]" = {}
        runs, pieced = [], []
        for version in versions:
            refs = self._segment_refs(ps, version)
            if refs is None:
                out[version] = None
                continue
            states = self.states[version]
            if max(ref.samples for ref in refs.values()) <= trajectory.PIECE_STEPS + 1:
                out[version] = {}
                for name, ref in refs.items():
                    (sim,), states[name] = simulate_axis_batch(
                        self.machine.axes[name], [ref], states[name], dt_s=self.dt,
                        plant_axis=self.plant.axes[name], noise=self.sim_opts.noise,
                        controller=self.sim_opts.controller,
                        standing_closed_form=self.sim_opts.standing_closed_form,
                        cruise_closed_form=self._cruise
                        and self.machine.axes[name].motor.kind != "dc")
                    out[version][name] = sim
                continue
            runs.append((refs, {name: states[name] for name in refs},
                         self._piece_callback(ps, version) if stream else None))
            pieced.append(version)
            self._pieced_samples[version] = sum(ref.samples for ref in refs.values())
        if runs:
            results = simulate_runs_in_pieces(
                self.machine.axes, runs, dt_s=self.dt, plants=self.plant.axes,
                noise=self.sim_opts.noise, controller=self.sim_opts.controller,
                share=self.sim_opts.share_versions,
                standing_closed_form=self.sim_opts.standing_closed_form,
                cruise_closed_form=self._cruise)
            for version, (sims, states) in zip(pieced, results):
                self.states[version].update(states)
                out[version] = sims
        return out

    def _piece_callback(self, ps: PlannedSegment, version: str):
        if self.on_segment is None:
            return None
        t0, on_segment = self.t_now[version], self.on_segment

        def on_piece(piece):
            on_segment(version, ps, t0, piece, piece=True)
        return on_piece

    def _refuse_losers(self, batch: "list[PlannedSegment]", sims: dict) -> bool:
        """Refuse (``no_saving``) every plan of the batch whose simulated total energy is not lower
        than its G00's (:func:`plan_loss_j`); True if any was refused."""
        spindle_on, refused = self.spindle_on, False
        for k, ps in enumerate(batch):
            if ps.segment.kind == "spindle":
                spindle_on = ps.segment.direction != "off"
            if ps.plan is None or sims["original"][k] is None or sims["replanned"][k] is None:
                continue
            loss_j = plan_loss_j(self.machine, spindle_on,
                                 {v: self._version(ps, v)[1] for v in VERSIONS},
                                 {v: sum(a.input_energy_j for a in sims[v][k].values())
                                  for v in VERSIONS})
            if loss_j is not None:
                refuse_no_saving(ps, loss_j)
                refused = True
        return refused

    def _account(self, ps: PlannedSegment, sims: "dict[str, dict[str, SimulatedAxis] | None]",
                 samples: "dict[str, int | None] | None" = None) -> None:
        """Account one segment (``samples``: per version the samples simulated, when the
        simulated arrays hold only some of them: a long segment)."""
        seg = ps.segment
        if seg.kind == "spindle":
            self.spindle_on = seg.direction != "off"
        is_rapid = ps.rapid_class is not None
        if is_rapid:
            self.rapids += 1
            if ps.plan is not None:
                self.replanned_rapids += 1
            else:
                self.not_replanned.add(ps.reason_code, *ps.reason_values)
        durations = {v: self._version(ps, v)[1] for v in VERSIONS}
        energies = {v: 0.0 for v in VERSIONS}
        kept = is_rapid and ps.plan is None
        reason, code = (ps.reason, ps.reason_code) if kept else ("", "")
        for version in VERSIONS:
            axis_sims = sims[version]
            if axis_sims is None:
                continue
            if samples is not None and samples[version]:
                self.samples += samples[version]
            for name, sim in axis_sims.items():
                if samples is None or not samples[version]:
                    self.samples += sim.samples
                values = axis_account(self.machine.axes[name], sim)
                energies[version] += values["input_energy_j"]
                self.builder.add(version=version, segment=ps.index, axis=name, line=seg.line,
                                 kind=seg.kind, tool=ps.tool, rapid_class=ps.rapid_class,
                                 replanned=ps.plan is not None, reason=reason,
                                 spindle_on=self.spindle_on, t0_s=self.t_now[version],
                                 values=values, reason_code=code)
            if self.on_segment is not None:
                self.on_segment(version, ps, self.t_now[version], axis_sims)
            self.t_now[version] += durations[version]
        record = SegmentRecord(
            index=ps.index, line=seg.line, kind=seg.kind, tool=ps.tool,
            rapid_class=ps.rapid_class, eligible=ps.eligible, reason=ps.reason,
            roles=dict(ps.plan.roles) if ps.plan is not None else _NO_ROLES,
            duration_original_s=durations["original"], duration_replanned_s=durations["replanned"],
            energy_original_j=energies["original"], energy_replanned_j=energies["replanned"],
            replanned=ps.plan is not None, reason_code=code, spindle_on=self.spindle_on)
        self.records.append(record)
        if self.keep_top > 0 and ps.plan is not None and all(sims[v] for v in VERSIONS):
            # ranked by the saving a plan is kept for (axis + stand-by + spindle over its time):
            # on a machine whose replanned rapids are faster, the axis energy alone can rise
            saving = record.total_saving_j(self.machine)
            if len(self.top) < self.keep_top or saving > self.top[0][0]:
                # copies: the simulated arrays are views into the batch's buffers
                kept = {v: {a: sim.copy() for a, sim in sims[v].items()} for v in VERSIONS}
                item = (saving, next(self._tie), (ps, kept))
                if len(self.top) < self.keep_top:
                    heapq.heappush(self.top, item)
                else:
                    heapq.heapreplace(self.top, item)
        if self.progress is not None and seg.line != self.last_line:
            self.last_line = seg.line
            self.progress(seg.line, max(self.total_lines, seg.line))


class ProgramMachineError(GCodeError, MachineError):
    """A machine error that a program line caused, located like a G-code error (it is both: the
    CLI prints it as a ``file:line:col`` error, ``offcut diff`` still knows it as a machine's)."""


def located_error(exc: MachineError, machine: Machine, label: str, seg, source) -> Exception:
    """A machine error that a program line caused (an axis the machine does not have, a feed it
    cannot move) at the program's ``file:line:col`` (the column of the axis word, else the
    block's start), with what the user can do about it."""
    text = None
    if isinstance(source, (str, os.PathLike)) or hasattr(source, "lines"):
        from gcode.source import Source
        try:
            src = source if hasattr(source, "lines") else Source.from_path(source)
            text = src.line_text(seg.line)
        except (OSError, IndexError, KeyError, ValueError):
            text = None
    col = len(text) - len(text.lstrip()) + 1 if text else 0
    if text and exc.axis:
        found = re.search(rf"(?<![A-Za-z#<_]){exc.axis}\s*[-+.\d#\[]", text, re.I)
        col = found.start() + 1 if found else col
    where = machine.source or machine.name
    if isinstance(exc, BeyondReach):
        return ProgramMachineError(f"{exc.message} (machine {where})", file=label, line=seg.line,
                                   col=col, source_line=text,
                                   hint="correct the position; if the machine's travel is "
                                        f"larger, set travel_mm = [low, high] in its [axes.{exc.axis}] "
                                        "table")
    if not exc.axis:
        message = re.sub(r"^line \d+: ", "", exc.message)
        return ProgramMachineError(f"{message} (machine {where})", file=label, line=seg.line, col=col,
                          source_line=text)
    return ProgramMachineError(
        f"{seg.kind} moves axis {exc.axis.upper()}, which machine {where} does not have "
        f"(axes: {', '.join(a.upper() for a in machine.axes)})", file=label, line=seg.line,
        col=col, source_line=text,
        hint=_axis_hint(exc.axis))


def _axis_hint(axis: str) -> str:
    """What to do about a machine without ``axis``: the presets that have it, by name."""
    having = presets_with_axis(axis)
    # the letter as it is said: an A, an X; a Y, a Z, a B
    named = f"{'an' if axis.upper() in 'AFHLMNRSX' else 'a'} {axis.upper()} axis"
    pick = (f"presets with {named}: {', '.join(having)} (--machine NAME; "
            "`offcut machines` lists them all)" if having
            else f"no preset has {named} (`offcut machines` lists them)")
    return (f"{pick}; or add an [axes.{axis}] table to the machine file (`base = \"PRESET\"` "
            "starts from a preset)")


def plan_loss_j(machine: Machine, spindle_on: bool, duration_s: "dict[str, float]",
                axis_energy_j: "dict[str, float]") -> "float | None":
    """The one decision whether a rapid's plan is kept: ``None`` when its simulated total energy
    (axis input + stand-by + spindle over its duration, :func:`energy.accounts.segment_total_energy_j`)
    is lower than the G00's, else the energy it would cost more (J, >= 0). A slower plan is kept
    only when it is cheaper in total. ``duration_s`` / ``axis_energy_j``: per version."""
    saving = segment_saving_j(machine, duration_s, axis_energy_j, spindle_on)
    return None if saving > 0.0 else -saving


def refuse_no_saving(ps: PlannedSegment, loss_j: float) -> None:
    """Keep ``ps``'s G00: its plan costs ``loss_j`` more total energy than the G00."""
    from planner.errors import PlanRejected, Reason
    from planner.replan import refuse
    dt_ms = (ps.plan.duration_s - ps.duration_s) * 1e3
    refuse(ps, PlanRejected(f"the plan saves no energy: {loss_j:.4g} J more than the G00 in total "
                            f"(axis, stand-by and spindle; {dt_ms:+.1f} ms)", Reason.NO_SAVING,
                            value=loss_j))


_NO_ROLES: "dict[str, str]" = {}     # shared by the records of segments that were not replanned


def _is_long(ps: PlannedSegment) -> bool:
    """A segment simulated in pieces: longer than ``planner.trajectory.PIECE_STEPS`` in either
    version (stand-stills have their own closed form)."""
    for trajs in (ps.conventional, ps.replanned):
        for tr in trajs.values():
            if tr.samples > trajectory.PIECE_STEPS + 1 and not isinstance(tr, StandingTrajectory):
                return True
    return False


def _standing_windows(axis: Axis, position_mm: float, n_samples: int, dt: float
                      ) -> WindowedTrajectory:
    """:func:`energy.simulate.standing_trajectory` of a long segment, a window at a time."""
    def evaluate(lo: int, hi: int) -> "dict[str, object]":
        tr = standing_trajectory(axis, position_mm, hi - lo + 1, dt, _hold_current_a(axis))
        tr.t_s = np.arange(lo, hi + 1, dtype=float) * dt
        return {axis.name: tr}
    return WindowedTrajectory(axis.name, n_samples - 1, dt, WindowSource(evaluate),
                              pmsm=axis.motor.kind != "dc")


def _start_mm(seg, axis_name: str) -> float:
    """Where ``axis_name`` is at the start of ``seg`` when no trajectory says so (mm/deg)."""
    from gcode.motion import AXES
    pose = getattr(seg, "start", None) or getattr(seg, "position", None)
    if pose is None:
        return 0.0
    return float(pose[AXES.index(axis_name)]) if axis_name in AXES else 0.0
